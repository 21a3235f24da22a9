"""The ``terrasim`` simulator node (executable ``simulator``).

A thin rclpy shell around :class:`terrasim_ros.core.engine.Simulator`:

- a dedicated **physics thread** steps the engine at ``physics_rate`` (Hz),
  paced on the steady clock to ``real_time_factor`` (0 = as fast as possible),
  in one ``Simulator.step(n)`` call per publish period of
  ``n = physics_rate / publish_rate`` steps; at the start of each period it
  takes the command messages that arrived (:mod:`terrasim_ros.node_polled`),
  applies the newest command, and publishes after the period, stamped with
  simulation time (serialized once, :mod:`terrasim_ros.node_serialized`);
- services, parameters and timers run in a ``MultiThreadedExecutor``
  (services in a reentrant callback group), so the node answers while the
  physics runs, and slow work (reading a DEM, building the terrain mesh)
  happens outside the physics thread;
- recording writes everything published plus every command received to a
  rosbag2 MCAP bag (:mod:`terrasim_ros.rosbag`).

Topics, parameters and services are listed in docs/node.md.
"""
from __future__ import annotations

import dataclasses
import math
import sys
import threading
import time
from pathlib import Path
from typing import Optional

import numpy as np
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rcl_interfaces.msg import ParameterType, SetParametersResult

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.srv import LoadMap
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger

from terrasim_ros.node_commands import (STEERING, TWIST, WHEELS, Command, CommandError,
                                        CommandMux, check_array_command, check_twist,
                                        clamp_twist, twist_limits)
from terrasim_ros.node_faults import (INJECT_SERVICE, INJECTED_CAUSE, ErrorState, guarded,
                                      test_hooks_enabled)
from terrasim_ros.node_diagnostics import DiagnosticsMixin, LoopStats as _LoopStats
from terrasim_ros.node_recorder import Recorder, RecordingError
from terrasim_ros.node_services import ServicesMixin

NODE_NAME = 'terrasim'

CMD_VEL = 'cmd_vel'
WHEEL_COMMANDS = 'wheel_velocity_controller/commands'
STEERING_COMMANDS = 'steering_position_controller/commands'

#: Behind the steady-clock schedule by more than this many seconds of wall
#: time, the loop gives up catching up (it re-anchors the schedule) and
#: reports that it cannot keep up.
MAX_LAG = 1.0


from terrasim_ros.node_params import PARAMETERS, _descriptor, default_physics_rate


class SimulatorNode(ServicesMixin, DiagnosticsMixin, Node):
    """The ``terrasim`` node: see the module docstring and docs/node.md."""

    def __init__(self, *, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        from terrasim_ros import ros_messages as rm
        from terrasim_ros.core.engine import Simulator
        from terrasim_ros.core.rover import load_rover
        from terrasim_ros.core.soil import load_soil
        from terrasim_ros.core.terrain import terrain_from_spec
        self._rm = rm

        from terrasim_ros.node_params import widen_overrides, widening_pre_set_callback
        defaults = {name: default_physics_rate() if default is None else default
                    for name, default, _ in PARAMETERS}
        # Integers accepted where a double is expected (-p real_time_factor:=0).
        self._double_types = {n: ParameterType.PARAMETER_DOUBLE_ARRAY if isinstance(v, list)
                              else ParameterType.PARAMETER_DOUBLE for n, v in defaults.items()
                              if isinstance(v, float) or (isinstance(v, list) and v
                                                          and isinstance(v[0], float))}
        widen_overrides(self, self._double_types)
        self.add_pre_set_parameters_callback(widening_pre_set_callback(self._double_types))
        for name, _, kw in PARAMETERS:
            self.declare_parameter(name, defaults[name], _descriptor(**kw))
        p = self._param
        pose = self._check_pose(p('initial_pose'))
        physics_rate = float(p('physics_rate'))
        publish_rate = float(p('publish_rate'))
        if publish_rate > physics_rate:
            raise ValueError(f'parameter publish_rate ({publish_rate} Hz) exceeds '
                             f'physics_rate ({physics_rate} Hz)')

        self._model = load_rover(p('rover'))
        self._soil = load_soil(p('soil'))
        terrain = str(p('terrain'))
        if terrain.startswith('package://'):
            from terrasim_ros.paths import resolve_package_url
            terrain = str(resolve_package_url(terrain))
        self._dem = terrain_from_spec(terrain)
        self._sim = Simulator(self._model, self._soil, self._dem, dt=1.0 / physics_rate)
        self._initial_pose = pose
        if pose != (0.0, 0.0, 0.0):   # the Simulator starts set down at (0, 0, 0)
            self._sim.reset(*pose)
        from terrasim_ros import node_limits
        self._limits = node_limits
        limit_types = {n: ParameterType.PARAMETER_DOUBLE for n in node_limits.LIMIT_PARAMETERS}
        self._double_types.update(limit_types)      # integers accepted here too
        widen_overrides(self, limit_types)
        node_limits.declare_limits(self, self._sim, lambda d, **kw: _descriptor(d, **kw))

        model = self._model
        wheel_joints = [w.joint for w in model.wheels]
        steering_joints = [s.joint for s in model.steering]
        self.declare_parameter('wheel_joints', wheel_joints, _descriptor(
            'Order of the values in wheel_velocity_controller/commands (read-only; '
            'a permutation of the rover\'s wheel joints)', read_only=True,
            type_=ParameterType.PARAMETER_STRING_ARRAY))
        self.declare_parameter('steering_joints', steering_joints, _descriptor(
            'Order of the values in steering_position_controller/commands (read-only; '
            'a permutation of the rover\'s steering joints)', read_only=True,
            type_=ParameterType.PARAMETER_STRING_ARRAY))
        self._wheel_names, self._wheel_order = self._joint_order(
            'wheel_joints', wheel_joints)
        self._steer_names, self._steer_order = self._joint_order(
            'steering_joints', steering_joints)
        # Limits in message order.
        max_speed = np.array([w.max_speed for w in model.wheels], dtype=float)
        self._wheel_limits = (-max_speed[self._wheel_order], max_speed[self._wheel_order])
        lo = np.array([s.lower for s in model.steering], dtype=float)
        hi = np.array([s.upper for s in model.steering], dtype=float)
        self._steer_limits = (lo[self._steer_order], hi[self._steer_order])
        self._twist_limits = twist_limits(np.asarray(model.wheel_position_nominal)[:, :2],
                                          model.wheel_shearing_radius, max_speed)

        # Mutable settings read by the physics thread (plain attribute reads).
        self._steps_per_publish = self._steps_for(publish_rate, physics_rate)
        self._rtf = float(p('real_time_factor'))
        self._mux = CommandMux(timeout=float(p('cmd_timeout')))
        self._odom_frame = p('odom_frame')
        self._base_frame = p('base_frame')
        # The engine's reset() restarts its time at 0; the node's time goes on.
        self._time_offset = 0.0
        self._sim_time = self._time_offset + float(self._sim.time)

        # Requests from service threads to the physics thread.
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._requests = []          # list of (callable(sim), threading.Event, result list)
        self._paused = False
        self._step_periods = 0
        self._step_events = []       # one Event per ~/step call, set when its period is done
        self._fault = ErrorState()   # set by a failed step; cleared by ~/reset
        self._stop = threading.Event()

        # Recording (faults are contained in the recorder: node_recorder.py).
        self._recorder = Recorder(
            add_topics=lambda bag: self._rm.add_topics(bag, self._table),
            namespace=self.get_namespace(), log=self._log, custom_data={
                'recorded_by': 'terrasim_ros simulator node', 'rover': self._model.name,
                'terrain': str(p('terrain')), 'soil': str(p('soil'))})

        from terrasim_ros.core.link_frames import link_tree
        self._link_tree = (link_tree(model) if p('publish_link_tf') and rm.TF_AVAILABLE
                           else None)
        from terrasim_ros.core.engine import GRAVITY
        from terrasim_ros.sensor_messages import SensorSuite
        self._sensors = SensorSuite(model, imu=bool(p('imu')), wheel_odom=bool(p('wheel_odom')),
                                    gravity=GRAVITY, odom_frame=p('odom_frame'),
                                    base_frame=p('base_frame'))
        from terrasim_ros.node_serialized import StateSerializer
        self._serializer = StateSerializer(
            odom_frame=self._odom_frame, base_frame=self._base_frame,
            link_tree=self._link_tree, sensors=self._sensors, log=self._log)
        self._create_publishers()
        self._create_subscriptions(bool(p('cmd_vel_stamped')))
        self._create_services()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        self._publish_latched_description()
        if self._link_tree is not None:
            from terrasim_ros.tf_frames import static_tf_message
            self._publish_latched(rm.TF_STATIC, static_tf_message(
                self._link_tree, time_s=self._sim_time, base_frame=self._base_frame))
        self._publish_terrain(self._dem)
        if p('record'):
            self._start_recording()       # RecordingError (ValueError): cannot start

        self._stats = _LoopStats(time.monotonic(), self._sim_time)
        self._thread = threading.Thread(target=self._run, name='terrasim-physics', daemon=True)
        self._thread.start()
        self.get_logger().info(
            f'{model.name} on {p("terrain")!r} ({self._soil.name if hasattr(self._soil, "name") else p("soil")}), '
            f'physics {physics_rate:g} Hz, publish {physics_rate / self._steps_per_publish:g} Hz, '
            f'real-time factor {self._rtf:g}')

    # ------------------------------------------------------------------ parameters
    def _param(self, name):
        return self.get_parameter(name).value

    @staticmethod
    def _check_pose(value):
        from terrasim_ros.core.terrain import MAX_ABS_POSITION, MAX_ABS_YAW
        pose = [float(v) for v in (value if value is not None else [])]
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose) \
                or max(abs(pose[0]), abs(pose[1])) > MAX_ABS_POSITION \
                or abs(pose[2]) > MAX_ABS_YAW:
            raise ValueError(f'parameter initial_pose must be 3 finite numbers [x, y, yaw] with '
                             f'|x|, |y| <= {MAX_ABS_POSITION:g} m and |yaw| <= {MAX_ABS_YAW:g} '
                             f'rad, got {list(value) if value is not None else value}')
        return tuple(pose)

    def _joint_order(self, name, model_joints):
        given = list(self._param(name))
        if sorted(given) != sorted(model_joints):
            raise ValueError(
                f'parameter {name} {given} is not a permutation of the rover joints '
                f'{model_joints}')
        order = np.array([model_joints.index(j) for j in given], dtype=int)
        return tuple(given), order

    @staticmethod
    def _steps_for(publish_rate, physics_rate):
        return max(1, int(round(physics_rate / publish_rate)))

    def _on_set_parameters(self, params):
        physics_rate = float(self._param('physics_rate'))
        for prm in params:
            if prm.name in self._limits.LIMIT_PARAMETERS:
                reason = self._limits.check_limit(prm.name, prm.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
            if prm.name == 'initial_pose':
                try:
                    self._check_pose(prm.value)
                except (ValueError, TypeError) as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
            elif prm.name == 'publish_rate' and prm.value is not None \
                    and float(prm.value) > physics_rate:
                return SetParametersResult(
                    successful=False,
                    reason=f'publish_rate {prm.value} Hz exceeds physics_rate {physics_rate} Hz')
        for prm in params:      # record:=true starts the bag here, so a failure is the result
            if prm.name == 'record' and prm.value and not self._recorder.active:
                root = next((q.value for q in params if q.name == 'record_dir'),
                            self._param('record_dir'))
                try:
                    self._start_recording(root)
                except RecordingError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params):
        for prm in params:
            if prm.name == 'initial_pose':
                self._initial_pose = self._check_pose(prm.value)
            elif prm.name == 'publish_rate':
                self._steps_per_publish = self._steps_for(
                    float(prm.value), float(self._param('physics_rate')))
            elif prm.name == 'real_time_factor':
                self._rtf = float(prm.value)
                self._wake.set()
            elif prm.name == 'cmd_timeout':
                self._mux.timeout = float(prm.value)
            elif prm.name in self._limits.LIMIT_PARAMETERS:
                self._limits.apply_limits(self._sim, {prm.name: prm.value})
            elif prm.name == 'record' and not prm.value:
                self._stop_recording()

    # ------------------------------------------------------------------ ROS interfaces
    def _create_publishers(self):
        rm = self._rm
        self._table = rm.topic_table(self._model_wheel_names(),
                                     cmd_vel_stamped=bool(self._param('cmd_vel_stamped')),
                                     link_tf=bool(self._param('publish_link_tf')),
                                     extra=self._sensors.topics())
        self._pubs = {}
        # Per VOLATILE topic: is a subscription matched?  DDS drops a sample no
        # subscription is matched to, so the physics thread writes only those
        # (a DataWriter write is ~15 us per topic and tick, the handle's
        # context and a count query ~14 us more).  Kept by the publishers'
        # matched events, and recounted once a second (_refresh_heard).
        from rclpy.event_handler import PublisherEventCallbacks, UnsupportedEventTypeError
        from rclpy.qos import DurabilityPolicy
        self._heard = {}
        for spec in self._table:
            if spec.direction == 'out':
                qos = spec.rclpy_qos()
                events = None
                if qos.durability == DurabilityPolicy.VOLATILE:
                    self._heard[spec.name] = False
                    events = PublisherEventCallbacks(
                        matched=lambda info, name=spec.name: self._heard.__setitem__(
                            name, info.current_count > 0))
                try:
                    self._pubs[spec.name] = self.create_publisher(
                        spec.msg_class, spec.name, qos, event_callbacks=events)
                except UnsupportedEventTypeError:    # an RMW without matched events
                    del self._heard[spec.name]       # written every tick
                    self._pubs[spec.name] = self.create_publisher(
                        spec.msg_class, spec.name, qos)
        self._in_qos = {spec.name: spec.rclpy_qos() for spec in self._table
                        if spec.direction == 'in'}
        self._diag_pub = self._pubs[rm.DIAGNOSTICS]
        if not rm.TF_AVAILABLE:
            self.get_logger().warning(
                'tf2_msgs is not importable: /tf and /tf_static are not published (odometry '
                'and the per-wheel topics are); in the PyPI venv `make install` builds it '
                '(tools/build_interfaces.sh), on a ROS 2 install source its setup file')

    def _model_wheel_names(self):
        return [w.name for w in self._model.wheels]

    def _create_subscriptions(self, stamped: bool):
        # Taken by the physics thread at the start of each period, not by the
        # executor (node_polled.py: executor wake-ups cost ~3.5 ms each message).
        from terrasim_ros.node_polled import PolledSubscriptions
        self._commands = polled = PolledSubscriptions()
        qos = self._in_qos
        log = self._log
        if stamped:
            polled.add(self, TwistStamped, CMD_VEL, guarded(self._on_twist_stamped, log, CMD_VEL),
                       qos[CMD_VEL])
        else:
            polled.add(self, Twist, CMD_VEL, guarded(self._on_twist, log, CMD_VEL), qos[CMD_VEL])
        polled.add(self, Float64MultiArray, WHEEL_COMMANDS,
                   guarded(self._on_wheels, log, WHEEL_COMMANDS), qos[WHEEL_COMMANDS])
        polled.add(self, Float64MultiArray, STEERING_COMMANDS,
                   guarded(self._on_steering, log, STEERING_COMMANDS), qos[STEERING_COMMANDS])
        group = MutuallyExclusiveCallbackGroup()
        # DDS silently ignores a cmd_vel publisher of the other Twist type: say so, once.
        from rclpy.clock import Clock, ClockType
        self._cmd_vel_type = ('geometry_msgs/msg/TwistStamped' if stamped
                              else 'geometry_msgs/msg/Twist')
        self._cmd_vel_warned = set()
        self.create_timer(1.0, self._check_cmd_vel_types, callback_group=group,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _check_cmd_vel_types(self):
        from rclpy.qos import ReliabilityPolicy
        from terrasim_ros.node_commands import qos_mismatch_warnings, type_mismatch_warnings
        topic = self.resolve_topic_name(CMD_VEL)
        infos = self.get_publishers_info_by_topic(topic)
        for text in type_mismatch_warnings(
                topic, self._cmd_vel_type,
                [(i.node_namespace, i.node_name, i.topic_type) for i in infos],
                self._cmd_vel_warned):
            self.get_logger().warning(text)
        # what rclpy's default incompatible-QoS event handler said (node_polled.py)
        for name in (CMD_VEL, WHEEL_COMMANDS, STEERING_COMMANDS):
            topic = self.resolve_topic_name(name)
            if name != CMD_VEL:
                infos = self.get_publishers_info_by_topic(topic)
            reliable = self._in_qos[name].reliability == ReliabilityPolicy.RELIABLE
            for text in qos_mismatch_warnings(
                    topic, reliable,
                    [(i.node_namespace, i.node_name,
                      i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT)
                     for i in infos], self._cmd_vel_warned):
                self.get_logger().warning(text)

    def _create_services(self):
        group = ReentrantCallbackGroup()
        self._dem_lock = threading.Lock()
        services = [(LoadMap, '~/load_dem', self._srv_load_dem),
                    (Trigger, '~/reset', self._srv_reset),
                    (SetBool, '~/set_paused', self._srv_set_paused),
                    (Trigger, '~/step', self._srv_step),
                    (SetBool, '~/set_recording', self._srv_set_recording)]
        if test_hooks_enabled():
            services.append((Trigger, INJECT_SERVICE, self._srv_inject_error))
        for srv_type, name, handler in services:
            self.create_service(srv_type, name, guarded(handler, self._log, name),
                                callback_group=group)
        from terrasim_ros import sim_interfaces   # the simulation_interfaces standard
        self._sim_interfaces = sim_interfaces.attach(self)

    # ------------------------------------------------------------------ commands
    def _record_command(self, topic, msg):
        self._recorder.write(topic, msg, self._sim_time)

    def _on_twist(self, msg: Twist):
        self._record_command(CMD_VEL, msg)
        self._take_twist(msg.linear.x, msg.angular.z)

    def _on_twist_stamped(self, msg: TwistStamped):
        self._record_command(CMD_VEL, msg)
        self._take_twist(msg.twist.linear.x, msg.twist.angular.z)

    def _take_twist(self, vx, wz):
        try:
            values = check_twist(vx, wz, source=CMD_VEL)
        except CommandError as exc:
            self._reject(str(exc))
            return
        values, clamped = clamp_twist(*values, *self._twist_limits)   # before any arithmetic
        if clamped:
            self.get_logger().warning(
                f'{CMD_VEL}: |linear.x| <= {self._twist_limits[0]:.3g} m/s and |angular.z| <= '
                f'{self._twist_limits[1]:.3g} rad/s (every wheel saturated); clamped',
                throttle_duration_sec=2.0)
        self._mux.submit(Command(TWIST, values, self._sim_time, CMD_VEL, clamped))

    def _on_wheels(self, msg: Float64MultiArray):
        self._record_command(WHEEL_COMMANDS, msg)
        self._take_array(WHEELS, WHEEL_COMMANDS, msg.data, self._wheel_names,
                         self._wheel_limits, self._wheel_order)

    def _on_steering(self, msg: Float64MultiArray):
        self._record_command(STEERING_COMMANDS, msg)
        self._take_array(STEERING, STEERING_COMMANDS, msg.data, self._steer_names,
                         self._steer_limits, self._steer_order)

    def _take_array(self, kind, topic, data, names, limits, order):
        try:
            values, clamped = check_array_command(
                data, names=names, lower=limits[0], upper=limits[1], order=order, source=topic)
        except CommandError as exc:
            self._reject(str(exc))
            return
        if clamped:
            self.get_logger().warning(
                f'{topic}: {clamped} value(s) beyond the joint limits clamped',
                throttle_duration_sec=2.0)
        self._mux.submit(Command(kind, tuple(values), self._sim_time, topic, clamped))

    def _reject(self, error):
        self._mux.reject(error)
        self.get_logger().warning(error, throttle_duration_sec=2.0)

    # ------------------------------------------------------------------ publishing
    def _publish_latched_description(self):
        self._publish_latched(self._rm.ROBOT_DESCRIPTION, String(data=self._model.urdf_xml))

    def _publish_terrain(self, dem):
        marker = self._rm.terrain_marker(dem, frame_id=self._odom_frame, time_s=self._sim_time)
        self._publish_latched(self._rm.TERRAIN, marker)

    def _publish_latched(self, topic, msg):
        self._pubs[topic].publish(msg)
        self._recorder.latch(topic, msg, self._sim_time)

    def _publish_state(self):
        snap = self._sim.snapshot()
        if self._time_offset:
            snap = dataclasses.replace(snap, time=self._time_offset + float(snap.time))
        t = float(snap.time)
        out = self._serializer.messages(snap)      # (topic, CDR bytes) (node_serialized.py)
        pubs, heard = self._pubs, self._heard
        for topic, msg in out:
            if not heard.get(topic, True):       # VOLATILE, no subscription matched
                continue
            pub = pubs[topic]
            if type(msg) is bytes:               # Publisher.publish(bytes) without its checks
                handle = pub.handle
                with handle:
                    handle.publish_raw(msg)
            else:
                pub.publish(msg)
        rec = self._recorder
        if rec.active:
            for topic, msg in out:
                rec.write(topic, msg, t)
        return snap

    # ------------------------------------------------------------------ recording
    def _refresh_heard(self):
        """Recount the subscriptions of every VOLATILE topic (once a second, physics
        thread): the matched events keep ``_heard``; this bounds a missed one to 1 s."""
        for topic in self._heard:
            self._heard[topic] = self._pubs[topic].get_subscription_count() > 0

    def _start_recording(self, root=None) -> Path:
        """Start a bag under ``root`` (default: record_dir); RecordingError when it cannot."""
        root = self._param('record_dir') if root is None else root
        return self._recorder.start(root, self._sim_time)

    def _stop_recording(self) -> Optional[Path]:
        """Close the bag (never raises: a failing close is reported in diagnostics)."""
        return self._recorder.stop()

    def _log(self):
        """The node's logger, or after shutdown (no rosout any more) a stderr printer."""
        if self.context.ok():
            return self.get_logger()
        return _StderrLog(self.get_name())

    # ------------------------------------------------------------------ physics thread
    def _handle_requests(self):
        with self._lock:
            requests, self._requests = self._requests, []
        for func, done, box in requests:
            try:
                box.append((func(self._sim), None))
            except Exception as exc:  # noqa: BLE001 - handed to the caller
                box.append((None, exc))
            self._sim_time = self._time_offset + float(self._sim.time)
            done.set()
        return bool(requests)

    def _apply_commands(self):
        command, timed_out = self._mux.poll(self._sim_time)
        sim = self._sim
        if command is not None:
            if command.kind == TWIST:
                sim.set_body_twist(*command.values)
            elif command.kind == WHEELS:
                sim.set_wheel_speeds(np.asarray(command.values))
            else:
                sim.set_steering(np.asarray(command.values))
        if timed_out:
            sim.set_body_twist(0.0, 0.0)     # cmd_vel timed out: stop through the ramp

    def _run(self):
        from terrasim_ros.core.engine import SimulationError
        log = self.get_logger()
        anchor_wall, anchor_sim = time.monotonic(), self._sim_time
        last_rtf = self._rtf
        snap = None
        while not self._stop.is_set():
            try:
                self._handle_requests()
                self._commands.poll()            # commands arrived since the last period
                stepping = self._step_periods > 0
                halted = self._fault.active
                if (self._paused and not stepping) or halted:
                    if halted and stepping:
                        self._finish_step()      # ~/step answers with the error
                    self._wake.wait(0.1)
                    self._wake.clear()
                    anchor_wall, anchor_sim = time.monotonic(), self._sim_time
                    self._stats.paused = self._paused
                    self._maybe_diagnostics(snap)
                    continue
                self._stats.paused = self._paused
                n = self._steps_per_publish
                t0 = time.perf_counter()
                try:
                    # One publish period in one engine call: the newest command (and a
                    # cmd_vel timeout) applies at its first step; a command arriving
                    # while the period is computed applies from the next period.
                    self._apply_commands()
                    if self._fault.inject:       # test hook (node_faults.py)
                        self._fault.inject = False
                        raise SimulationError(self._sim.steps + 1, self._sim.time,
                                              INJECTED_CAUSE)
                    self._sim.step(n)
                    self._sim_time = self._time_offset + float(self._sim.time)
                except Exception as exc:  # noqa: BLE001 - SimulationError or a bad step
                    self._sim_time = self._time_offset + float(self._sim.time)
                    self._step_failed(exc)
                    continue
                self._stats.step_seconds += time.perf_counter() - t0
                self._stats.steps += n
                snap = self._publish_state()
                if stepping:
                    self._finish_step()
                self._maybe_diagnostics(snap)
                # Pace to the real-time factor on the steady clock.
                rtf = self._rtf
                if rtf != last_rtf:
                    anchor_wall, anchor_sim, last_rtf = time.monotonic(), self._sim_time, rtf
                if rtf > 0.0 and not self._paused:
                    target = anchor_wall + (self._sim_time - anchor_sim) / rtf
                    now = time.monotonic()
                    if now - target > MAX_LAG:
                        self._stats.lagging = True
                        anchor_wall, anchor_sim = now, self._sim_time
                    while now < target and not self._stop.is_set():
                        if self._wake.wait(target - now):
                            self._wake.clear()
                            if self._handle_requests() or self._paused or self._rtf != rtf:
                                break
                        now = time.monotonic()
            except Exception as exc:  # noqa: BLE001
                if self._stop.is_set() or not self.context.ok():
                    break
                log.error(f'physics thread: {type(exc).__name__}: {exc}')
                self._step_failed(exc)
        self._fail_pending()

    def _step_failed(self, exc):
        """Enter the error state after ``exc``; with auto_reset, reset and go on (physics thread)."""
        message = self._fault.enter(exc, clock_time=self._sim_time, paused=self._paused)
        self._finish_step()
        if not self._param('auto_reset'):
            self.get_logger().error(f'simulation stopped {message}; call ~/reset to continue')
            return
        try:
            offset = self._time_offset + float(self._sim.time)
            self._sim.reset(*self._initial_pose)
            self._time_offset = offset
            self._sim_time = offset
            self._mux.clear()
        except Exception as reset_exc:  # noqa: BLE001 - stays in the error state
            self.get_logger().error(f'simulation stopped {message}; auto_reset failed: '
                                    f'{reset_exc}; call ~/reset')
            return
        self._fault.clear()
        self._fault.auto_resets += 1
        self._fault.last_auto_reset = message
        self.get_logger().warning(f'simulation error {message}; auto_reset #'
                                  f'{self._fault.auto_resets} to initial_pose, going on',
                                  throttle_duration_sec=1.0)

    def _finish_step(self):
        with self._lock:
            if self._step_periods > 0:
                self._step_periods -= 1
                if self._step_events:
                    self._step_events.pop(0).set()

    def _fail_pending(self):
        with self._lock:
            requests, self._requests = self._requests, []
        for _, done, box in requests:
            box.append((None, RuntimeError('the simulator is shutting down')))
            done.set()
        with self._lock:
            events, self._step_events = self._step_events, []
        for done in events:
            done.set()

    # ------------------------------------------------------------------ shutdown
    def destroy_node(self):
        """Stop the physics thread, complete the bag, then destroy the node."""
        self._stop.set()
        self._wake.set()
        thread = getattr(self, '_thread', None)
        if thread is not None and thread.is_alive() and thread is not threading.current_thread():
            thread.join(timeout=5.0)
        if getattr(self, '_recorder', None) is not None:
            self._stop_recording()
        return super().destroy_node()


class _StderrLog:
    """Minimal logger for after rclpy shutdown (the rosout publisher is gone)."""

    def __init__(self, name):
        self.name = name

    def _print(self, level, msg):
        import sys
        print(f'[{level}] [{self.name}]: {msg}', file=sys.stderr, flush=True)

    def info(self, msg, **_):
        self._print('INFO', msg)

    def warning(self, msg, **_):
        self._print('WARN', msg)

    def error(self, msg, **_):
        self._print('ERROR', msg)


#: GIL switch interval of the node process (s); CPython's default is 0.005.
PHYSICS_SWITCH_INTERVAL = 0.0005


def main(args=None):
    """Entry point of ``ros2 run terrasim_ros simulator`` (and ``python -m terrasim_ros.node``)."""
    # The physics thread sleeps between steps and must win the GIL back from
    # the executor threads promptly: under a command flood they always want
    # it, and with the default 5 ms switch interval each wake-up could wait
    # a whole interval (the physics rate then fell to ~50-80 % of target).
    sys.setswitchinterval(PHYSICS_SWITCH_INTERVAL)
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = SimulatorNode()
        executor = MultiThreadedExecutor(num_threads=3)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError, ParameterException) as exc:
        # Bad parameters, rover/soil/terrain files: one clear line, no traceback.
        rclpy.logging.get_logger(NODE_NAME).fatal(f'cannot start: {exc}')
        code = 1
    except Exception:  # noqa: BLE001
        # A SIGINT shuts the context down while an executor thread is between
        # its ok() check and building its wait set: RCLError "failed to
        # initialize wait set: the given context is not valid" (seen with
        # use_sim_time:=true).  That is the stop the user asked for.
        if _context_ok():
            raise
    finally:
        if node is not None:
            try:
                node.destroy_node()      # completes the bag first
            except Exception:  # noqa: BLE001 - same shutdown race, the bag is closed
                if _context_ok():
                    raise
        rclpy.try_shutdown()
    return code


def _context_ok() -> bool:
    try:
        return bool(rclpy.ok())
    except Exception:  # noqa: BLE001
        return False


if __name__ == '__main__':
    import sys
    sys.exit(main())
