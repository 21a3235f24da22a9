"""The ``terrasim_predictor`` node (executable ``predictor``): predictive display on the operator side.

A thin rclpy shell around :class:`terrasim_ros.predictive.Predictor`.  It
keeps the newest telemetry (``odom``, ``joint_states``, per-wheel
``wheels/<w>/sinkage|slip|skid_angle``) and every command the operator sends
(``cmd_vel`` Twist or TwistStamped, ``wheel_velocity_controller/commands``,
``steering_position_controller/commands``), and at ``rate`` Hz publishes:

- ``predicted/committed_path``, ``predicted/path`` (nav_msgs/Path);
- ``predicted/odom`` (nav_msgs/Odometry): the pose when a command sent now
  takes effect (stamp = that time);
- ``predicted/envelope`` (visualization_msgs/MarkerArray);
- ``diagnostics`` (diagnostic_msgs/DiagnosticArray): the risk, staleness,
  timing, the calibrated soil factors (``<node>: prediction``) and the input
  counters (``<node>: input``).

With ``calibrate`` (default true) it keeps a telemetry sample every
``calibration_every`` s between ticks, and each tick first updates the online
soil calibration (:mod:`terrasim_ros.predictive.calibration`) from them.

What-if for planners: a trajectory_msgs/MultiDOFJointTrajectory on
``predicted/what_if/request`` (see :func:`~terrasim_ros.predictive_messages.plan_from_trajectory`)
is answered at the next tick on ``predicted/what_if/path`` (Path), ``predicted/what_if/envelope``
(MarkerArray) and ``predicted/what_if/risk`` (DiagnosticArray), each with the
request's ``header.stamp`` (the request id) in its header.

Times are the node clock (``use_sim_time`` with the simulator's /clock, so
that telemetry stamps and "now" share a clock).  Bad input (no telemetry,
out-of-order stamps, unknown joints, NaN, bad commands) is diagnosed with a
throttled warning and counted; the node keeps running.  Parameters: README
section "Predictive display".
"""
from __future__ import annotations

import math
import sys
import threading
from collections import deque

import numpy as np
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterDescriptor

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, Header
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from terrasim_ros import predictive_messages as pm
from terrasim_ros.predictive import Predictor, PredictorConfig
from terrasim_ros.predictive.commands import STEERING, TWIST, WHEELS, CommandHistoryError
from terrasim_ros.predictive.ensemble import RolloutAborted
from terrasim_ros.predictive.telemetry import TelemetryError

NODE_NAME = 'terrasim_predictor'
SPREAD_KEYS = ('K_s', 'n0', 'n1', 'c', 'phi', 'k')

#: (name, default, description)
PARAMETERS = (
    ('rover', 'el_dorado_ii', 'Rover: a shipped name or a rover YAML path (the operator\'s model)'),
    ('soil', 'toyoura_flat', 'Soil: a shipped name or a soil YAML path (the operator\'s estimate)'),
    ('terrain', 'flat', "The operator's map: 'flat', 'slope:<deg>', 'random:<seed>' or a DEM file"),
    ('uplink_latency', 'auto', "Seconds from sending a command to its arrival at the rover, or "
                               "'auto' (= the measured downlink latency: a symmetric link)"),
    ('downlink_latency', 'auto', "Seconds from a telemetry stamp to its arrival here, or 'auto' "
                                 '(median of now - stamp over the last 20 odom messages)'),
    ('horizon', 10.0, 'Seconds predicted beyond the moment a command sent now takes effect'),
    ('rate', 2.0, 'Display ticks per second (Hz); a tick that takes longer delays the next'),
    ('ensemble', 4, 'Ensemble members (>= 1; member 0 is the nominal model)'),
    ('soil_spread', [0.2, 0.05, 0.1, 0.3, 0.05, 0.3],
     'Relative standard deviation of the soil parameters [K_s, n0, n1, c, phi, k]'),
    ('dem_noise', 0.02, 'Standard deviation of the map height error (m)'),
    ('dem_correlation', 1.0, 'Correlation length of the map height error (m)'),
    ('dt', 0.005, 'Engine step of the nominal member (s)'),
    ('ensemble_dt', 0.01, 'Engine step of the other members (s)'),
    ('sample_dt', 0.1, 'Spacing of the published path poses (s)'),
    ('cmd_timeout', 0.5, "The rover's command timeout (s; 0 = none), as the simulator's"),
    ('envelope_margin', 0.05, 'Added to the ensemble spread for the envelope radius (m)'),
    ('stale_after', 1.0, 'Telemetry older than the downlink latency plus this (s) is stale'),
    ('max_telemetry_age', 30.0, 'No prediction from telemetry older than this (s)'),
    ('cmd_vel_stamped', False, 'Subscribe to cmd_vel as TwistStamped (stamp = send time)'),
    ('odom_frame', 'odom', 'Frame of the published paths'),
    ('base_frame', 'base_link', 'child_frame_id of predicted/odom'),
    ('seed', 0, 'Seed of the ensemble perturbations'),
    ('calibrate', True, 'Calibrate the soil (phi, k) online from the telemetry and centre the '
                        'ensemble on the estimate'),
    ('calibration_every', 0.25, 'Seconds of telemetry stamp between the samples kept for the '
                                'calibration'),
)


class PredictorNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        for name, default, text in PARAMETERS:
            dyn = name in ('uplink_latency', 'downlink_latency')
            self.declare_parameter(name, default, ParameterDescriptor(
                description=text, read_only=name not in ('horizon', 'stale_after', 'uplink_latency',
                                                         'downlink_latency'),
                dynamic_typing=dyn))
        p = self._p
        spread = [float(v) for v in p('soil_spread')]
        if len(spread) != len(SPREAD_KEYS):
            raise ValueError(f'soil_spread needs {len(SPREAD_KEYS)} values {SPREAD_KEYS}, got {spread}')
        cfg = PredictorConfig(
            horizon=float(p('horizon')), sample_dt=float(p('sample_dt')), ensemble=int(p('ensemble')),
            soil_spread=dict(zip(SPREAD_KEYS, spread)), dem_noise=float(p('dem_noise')),
            dem_correlation=float(p('dem_correlation')), dt=float(p('dt')),
            ensemble_dt=float(p('ensemble_dt')), cmd_timeout=float(p('cmd_timeout')),
            envelope_margin=float(p('envelope_margin')), stale_after=float(p('stale_after')),
            seed=int(p('seed')), calibrate=bool(p('calibrate')))
        self.get_logger().info(f'loading {p("rover")} / {p("soil")} / {p("terrain")}, '
                               f'{cfg.ensemble} member(s)')
        self.predictor = Predictor(p('rover'), p('soil'), p('terrain'), cfg)
        model = self.predictor.model
        self.wheel_names = tuple(model.wheel_names)
        self.history = self.predictor.new_history()
        self._lock = threading.Lock()
        self._odom = None
        self._joints = None
        self._wheels = {'sinkage': {}, 'slip': {}, 'skid_angle': {}}
        self._ages = deque(maxlen=20)
        self._samples = deque(maxlen=400)       # telemetry for the calibration, drained by the tick
        self._t_sample = -math.inf
        self.counts = dict(telemetry=0, telemetry_rejected=0, out_of_order=0, commands=0,
                           commands_rejected=0, ticks=0, tick_errors=0, what_if=0, what_if_rejected=0)
        self.last_error = ''
        self.last_prediction = None
        inputs = MutuallyExclusiveCallbackGroup()
        work = MutuallyExclusiveCallbackGroup()
        tel_qos = QoSProfile(depth=20, reliability=ReliabilityPolicy.BEST_EFFORT)
        sub = lambda t, n, cb, q=tel_qos: self.create_subscription(t, n, cb, q, callback_group=inputs)  # noqa
        sub(Odometry, 'odom', self._on_odom)
        sub(JointState, 'joint_states', self._on_joints)
        for w in self.wheel_names:
            for leaf in self._wheels:
                sub(Float64, f'wheels/{w}/{leaf}', lambda m, w=w, leaf=leaf: self._on_wheel(leaf, w, m))
        cmd_qos = QoSProfile(depth=50)
        if p('cmd_vel_stamped'):
            sub(TwistStamped, 'cmd_vel', self._on_twist_stamped, cmd_qos)
        else:
            sub(Twist, 'cmd_vel', lambda m: self._command(None, TWIST, (m.linear.x, m.angular.z)), cmd_qos)
        sub(Float64MultiArray, 'wheel_velocity_controller/commands',
            lambda m: self._command(None, WHEELS, m.data), cmd_qos)
        sub(Float64MultiArray, 'steering_position_controller/commands',
            lambda m: self._command(None, STEERING, m.data), cmd_qos)
        # what-if requests are queued here and answered by the tick (which owns the shadow engines)
        self._what_if = deque(maxlen=10)
        self.create_subscription(MultiDOFJointTrajectory, 'predicted/what_if/request',
                                 lambda m: self._what_if.append(m), QoSProfile(depth=10),
                                 callback_group=inputs)
        out = QoSProfile(depth=5)
        self.pub = {k: self.create_publisher(t, f'predicted/{k}', out) for k, t in (
            ('committed_path', Path), ('path', Path), ('odom', Odometry), ('envelope', MarkerArray),
            ('what_if/path', Path), ('what_if/envelope', MarkerArray), ('what_if/risk', DiagnosticArray))}
        self.diag = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        rate = float(p('rate'))
        self.create_timer(1.0 / max(rate, 1e-3), self._tick, callback_group=work)
        self.get_logger().info(f'predicting at {rate:g} Hz, horizon {cfg.horizon:g} s, '
                               f'uplink {p("uplink_latency")}, downlink {p("downlink_latency")}')

    # ------------------------------------------------------------------ helpers
    def _p(self, name):
        return self.get_parameter(name).value

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _warn(self, key: str, text: str) -> None:
        """Throttled warning; input problems (every ``key`` but 'stale') also become
        the ``input`` status message."""
        if key != 'stale':
            with self._lock:
                self.last_error = text
        self.get_logger().warning(text, throttle_duration_sec=2.0)

    def latencies(self) -> tuple:
        """(uplink, downlink) s from the parameters or the measured odom age."""
        with self._lock:
            measured = float(np.median(self._ages)) if self._ages else 0.0
        out = []
        for name in ('downlink_latency', 'uplink_latency'):
            v = self._p(name)
            try:
                v = float(v)
                if not (math.isfinite(v) and v >= 0):
                    raise ValueError
            except (TypeError, ValueError):
                if str(v).strip().lower() != 'auto':
                    self._warn('latency', f"{name} must be seconds >= 0 or 'auto', got {v!r}: using auto")
                v = measured if name == 'downlink_latency' else out[0]
            out.append(v)
        return out[1], out[0]

    # ------------------------------------------------------------------ inputs
    def _on_odom(self, msg: Odometry):
        t = pm.seconds(msg.header.stamp)
        with self._lock:
            newest = None if self._odom is None else pm.seconds(self._odom.header.stamp)
        if newest is not None and t <= newest:
            with self._lock:
                self.counts['out_of_order'] += 1
            self._warn('order', f'odom stamped {t:.3f} s is not newer than the newest ({newest:.3f} s): '
                                'out of order, ignored')
            return
        vals = [msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z,
                msg.pose.pose.orientation.x, msg.pose.pose.orientation.y, msg.pose.pose.orientation.z,
                msg.pose.pose.orientation.w, msg.twist.twist.linear.x, msg.twist.twist.linear.y,
                msg.twist.twist.linear.z, msg.twist.twist.angular.x, msg.twist.twist.angular.y,
                msg.twist.twist.angular.z]
        if not all(math.isfinite(v) for v in vals):
            with self._lock:
                self.counts['telemetry_rejected'] += 1
            self._warn('nan', f'odom stamped {t:.3f} s has non-finite pose/twist: rejected')
            return
        with self._lock:
            self._odom = msg
            self.counts['telemetry'] += 1
            self._ages.append(self._now() - t)
            keep = self.predictor.calibrator is not None and \
                t >= self._t_sample + float(self._p('calibration_every')) - 1e-9
            if keep:
                self._t_sample = t
        if keep:
            tel = self._telemetry()
            if tel is not None:
                with self._lock:
                    self._samples.append(tel)

    def _on_joints(self, msg: JointState):
        t = pm.seconds(msg.header.stamp)
        with self._lock:
            old = self._joints
        if old is not None and t < pm.seconds(old.header.stamp):
            with self._lock:
                self.counts['out_of_order'] += 1
            self._warn('order', f'joint_states stamped {t:.3f} s is older than the newest: ignored')
            return
        with self._lock:
            self._joints = msg

    def _on_wheel(self, leaf, wheel, msg):
        with self._lock:
            self._wheels[leaf][wheel] = float(msg.data)

    def _on_twist_stamped(self, msg: TwistStamped):
        t = pm.seconds(msg.header.stamp)
        self._command(t if t > 0 else None, TWIST, (msg.twist.linear.x, msg.twist.angular.z))

    def _command(self, stamp, kind, values):
        t = self._now() if stamp is None else stamp
        try:
            with self._lock:
                self.history.add(t, kind, values)
                self.counts['commands'] += 1
        except CommandHistoryError as exc:
            with self._lock:
                self.counts['commands_rejected'] += 1
            self._warn('command', f'command rejected: {exc}')

    def _telemetry(self):
        with self._lock:
            odom, joints = self._odom, self._joints
            wheels = {k: dict(v) for k, v in self._wheels.items()}
        if odom is None:
            return None
        return pm.telemetry_from_messages(odom, joints, wheels, self.wheel_names)

    # ------------------------------------------------------------------ ticks
    def _tick(self):
        while self._what_if:
            self._on_what_if(self._what_if.popleft())
        now = self._now()
        uplink, downlink = self.latencies()
        try:
            tel = self._telemetry()
            if tel is None:
                self._status(DiagnosticStatus.WARN, 'no telemetry received yet (odom)')
                self._warn('none', 'no telemetry received yet on odom: nothing to predict')
                return
            age = now - tel.stamp
            if age > float(self._p('max_telemetry_age')):
                self._status(DiagnosticStatus.ERROR, f'telemetry {age:.1f} s old: no prediction')
                self._warn('old', f'telemetry is {age:.1f} s old (> max_telemetry_age): no prediction')
                return
            with self._lock:
                events = self.history.events
                samples = list(self._samples)
                self._samples.clear()
            for sample in samples:              # the telemetry since the last tick
                try:
                    self.predictor.observe(sample)
                except (TelemetryError, ValueError):
                    pass                          # the tick's own sample reports it
            pred = self.predictor.predict(tel, events, now, uplink, horizon=float(self._p('horizon')),
                                          downlink=downlink)
        except RolloutAborted:
            return                              # shutting down
        except (TelemetryError, ValueError) as exc:
            with self._lock:
                self.counts['tick_errors'] += 1
            self._status(DiagnosticStatus.WARN, f'bad telemetry: {exc}')
            self._warn('telemetry', f'no prediction: {exc}')
            return
        except Exception as exc:  # noqa: BLE001 - stay up whatever arrives
            with self._lock:
                self.counts['tick_errors'] += 1
            self._status(DiagnosticStatus.ERROR, f'prediction failed: {type(exc).__name__}: {exc}')
            self.get_logger().error(f'prediction failed: {type(exc).__name__}: {exc}',
                                    throttle_duration_sec=2.0)
            return
        with self._lock:
            self.counts['ticks'] += 1
        self.last_prediction = pred
        if pred.stale:
            self._warn('stale', f'telemetry is stale: {pred.telemetry_age:.2f} s old '
                                f'(downlink {downlink:.2f} s): prediction marked stale')
        self._publish(pred, uplink, downlink)

    def _publish(self, pred, uplink, downlink):
        frame = self._p('odom_frame')
        self.pub['committed_path'].publish(pm.path_message(pred.committed, pred.times[:pred.i_eff + 1],
                                                           frame, pred.now))
        self.pub['path'].publish(pm.path_message(pred.path, pred.times[pred.i_eff:], frame, pred.now))
        self.pub['odom'].publish(pm.effect_odometry(pred, frame, self._p('base_frame')))
        self.pub['envelope'].publish(pm.envelope_markers(pred, frame, stale=pred.stale))
        st = pm.risk_status(pred, f'{self.get_name()}: prediction', self.predictor.model.name,
                            uplink=uplink, downlink=downlink)
        self._status(None, '', prediction=st)

    def _status(self, level, message, *, prediction=None):
        arr = DiagnosticArray(header=Header(stamp=pm._stamp(self._now())))
        if prediction is None:
            prediction = DiagnosticStatus(level=level, name=f'{self.get_name()}: prediction',
                                          message=message, hardware_id=self.predictor.model.name)
        with self._lock:
            counts = dict(self.counts)
            err = self.last_error
        inp = DiagnosticStatus(name=f'{self.get_name()}: input', hardware_id=self.predictor.model.name,
                               level=DiagnosticStatus.WARN if err else DiagnosticStatus.OK,
                               message=err or 'ok')
        inp.values = [KeyValue(key=k, value=str(v)) for k, v in counts.items()] + \
            [KeyValue(key='last_error', value=err)]
        arr.status = [prediction, inp]
        self.diag.publish(arr)

    # ------------------------------------------------------------------ what-if
    def _on_what_if(self, msg: MultiDOFJointTrajectory):
        rid = msg.header.stamp
        now = self._now()
        uplink, downlink = self.latencies()
        arr = DiagnosticArray(header=Header(stamp=rid, frame_id=msg.header.frame_id))
        try:
            plan = pm.plan_from_trajectory(msg)
            tel = self._telemetry()
            if tel is None:
                raise ValueError('no telemetry received yet (odom)')
            with self._lock:
                events = self.history.events
            pred = self.predictor.what_if(tel, events, now, uplink, plan, downlink=downlink)
        except Exception as exc:  # noqa: BLE001 - answer every request, stay up
            with self._lock:
                self.counts['what_if_rejected'] += 1
            text = f'what-if rejected: {type(exc).__name__}: {exc}'
            self._warn('what_if', text)
            arr.status = [DiagnosticStatus(level=DiagnosticStatus.ERROR, name=f'{self.get_name()}: what_if',
                                           message=text, hardware_id=self.predictor.model.name)]
            self.pub['what_if/risk'].publish(arr)
            return
        with self._lock:
            self.counts['what_if'] += 1
        frame = self._p('odom_frame')
        path = pm.path_message(pred.path, pred.times[pred.i_eff:], frame, 0.0)
        path.header.stamp = rid
        env = pm.envelope_markers(pred, frame, stale=pred.stale, ns=f'{pm.NS}/what_if')
        for m in env.markers:
            m.header.stamp = rid
        self.pub['what_if/path'].publish(path)
        self.pub['what_if/envelope'].publish(env)
        arr.status = [pm.risk_status(pred, f'{self.get_name()}: what_if', self.predictor.model.name,
                                     uplink=uplink, downlink=downlink)]
        self.pub['what_if/risk'].publish(arr)


def main(args=None):
    rclpy.init(args=args)
    try:
        node = PredictorNode()
    except Exception as exc:  # noqa: BLE001 - a clear line instead of a traceback
        print(f'{NODE_NAME}: cannot start: {type(exc).__name__}: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    executor = MultiThreadedExecutor(num_threads=3)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.predictor.abort()          # a tick in progress ends at its next sample
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
