"""The ROS 2 ``simulation_interfaces`` standard (Jazzy, 1.5.1) on the simulator node.

Gazebo, Isaac Sim and O3DE offer these services; a client written against
them drives terrasim the same way.  Names are the node's private ones (as
Gazebo's are under ``/gzserver/``): with the default node name,

==============================  ==========================================
``/terrasim/get_simulator_features``  GetSimulatorFeatures
``/terrasim/get_simulation_state``    GetSimulationState
``/terrasim/set_simulation_state``    SetSimulationState (play/pause/stop/quit)
``/terrasim/reset_simulation``        ResetSimulation (scopes TIME, STATE)
``/terrasim/step_simulation``         StepSimulation (physics steps, paused)
``/terrasim/simulate_steps``          SimulateSteps action (with feedback)
``/terrasim/get_entities``            GetEntities (the one rover)
``/terrasim/get_entity_state``        GetEntityState
``/terrasim/set_entity_state``        SetEntityState (pose; set down on the terrain)
==============================  ==========================================

Semantics (``Result.result`` codes as the standard defines them):

- States: PLAYING (the node starts playing, as before), PAUSED, STOPPED
  (= paused and reset: the rover at ``initial_pose``, time 0), QUITTING (the
  node completes its bag and exits).  Setting the current state gives 101
  ALREADY_IN_TARGET_STATE; pausing a stopped simulation 103
  INCORRECT_TRANSITION (the srv's own example); NO_WORLD and LOADING_WORLD
  are not states of this simulator (103).
- ResetSimulation: SCOPE_STATE puts the rover back at ``initial_pose`` at
  rest with time going on (as ``~/reset``); SCOPE_TIME restarts the
  simulation time at 0 (``/clock`` jumps back); DEFAULT/ALL do both.
  SCOPE_SPAWNED alone is FEATURE_UNSUPPORTED (nothing is ever spawned).
- StepSimulation / SimulateSteps: ``steps`` physics steps (1/physics_rate
  each) with the current commands, only while paused or stopped (else
  OPERATION_FAILED); the state is published after every publish period and
  at the end.
- Entities: one, named after the rover model (e.g. ``el_dorado_ii``),
  category ROBOT.  EntityState is ground truth in ``odom_frame`` (the
  world): pose, and twist with the inertial velocities; acceleration is not
  tracked (zero).  SetEntityState takes the pose's x, y and yaw (roll, pitch
  and z follow from the terrain: the rover is set down at rest); a non-zero
  twist is OPERATION_FAILED (the engine cannot start a rover moving), a
  non-finite pose, a non-unit quaternion or a position off the terrain is
  101 INVALID_POSE.

Everything not listed (spawning, deleting, tags, bounds, named poses,
entity info, worlds) is absent from GetSimulatorFeatures and not offered.

Needs the simulation_interfaces package: a ROS 2 install's, or in the PyPI
venv the one ``make install`` builds (tools/build_interfaces.sh).  Without it
:func:`attach` logs one line and returns None.  The existing ``~/reset``,
``~/set_paused`` and ``~/step`` services are unchanged.
"""
from __future__ import annotations

import math
import re
import threading

import numpy as np

__all__ = ['attach', 'SimulationInterfaces', 'FEATURES', 'AVAILABLE']

try:
    from simulation_interfaces.action import SimulateSteps
    from simulation_interfaces.msg import (EntityCategory, Result, SimulationState,
                                           SimulatorFeatures)
    from simulation_interfaces.srv import (GetEntities, GetEntityState, GetSimulationState,
                                           GetSimulatorFeatures, ResetSimulation,
                                           SetEntityState, SetSimulationState, StepSimulation)
    AVAILABLE = True
except ImportError:  # pragma: no cover - depends on the install
    AVAILABLE = False

#: The feature ids (SimulatorFeatures constants) this simulator supports.
FEATURES = (8, 10, 11, 20, 21, 22, 24, 25, 26, 31, 32, 33)


def attach(node):
    """Create the services and the action on ``node`` (a SimulatorNode); None without the package."""
    if not AVAILABLE:
        node.get_logger().info(
            'simulation_interfaces is not importable: its standard services are not offered '
            '(in the PyPI venv `make install` builds it; on ROS 2: ros-jazzy-simulation-interfaces)')
        return None
    return SimulationInterfaces(node)


def _result(code, message=''):
    return Result(result=code, error_message=message)


class SimulationInterfaces:
    """The standard services of one SimulatorNode (see the module docstring)."""

    def __init__(self, node):
        from rclpy.action import ActionServer, CancelResponse
        from rclpy.callback_groups import ReentrantCallbackGroup
        self.node = node
        self.stopped = False            # STOPPED: paused and reset
        self._step_lock = threading.Lock()
        group = ReentrantCallbackGroup()
        for srv, name, cb in (
                (GetSimulatorFeatures, 'get_simulator_features', self.get_features),
                (GetSimulationState, 'get_simulation_state', self.get_state),
                (SetSimulationState, 'set_simulation_state', self.set_state),
                (ResetSimulation, 'reset_simulation', self.reset),
                (StepSimulation, 'step_simulation', self.step),
                (GetEntities, 'get_entities', self.get_entities),
                (GetEntityState, 'get_entity_state', self.get_entity_state),
                (SetEntityState, 'set_entity_state', self.set_entity_state)):
            node.create_service(srv, f'~/{name}', cb, callback_group=group)
        self._action = ActionServer(node, SimulateSteps, '~/simulate_steps', self.simulate_steps,
                                    callback_group=group,
                                    cancel_callback=lambda _: CancelResponse.ACCEPT)

    @property
    def entity(self) -> str:
        return str(self.node._model.name)

    # ------------------------------------------------------------ state
    def current_state(self) -> int:
        if not self.node._paused:
            self.stopped = False        # played since (e.g. through ~/set_paused)
            return SimulationState.STATE_PLAYING
        return SimulationState.STATE_STOPPED if self.stopped else SimulationState.STATE_PAUSED

    def get_features(self, request, response):
        response.features.features = list(FEATURES)
        response.features.spawn_formats = []
        response.features.custom_info = (
            f'terrasim_ros: one wheeled rover ({self.entity}) on deformable terrain; '
            'steps are physics steps of 1/physics_rate s')
        return response

    def get_state(self, request, response):
        response.state.state = self.current_state()
        response.result = _result(Result.RESULT_OK)
        return response

    def set_state(self, request, response):
        target = int(request.state.state)
        now = self.current_state()
        S = SimulationState
        if target == now:
            response.result = _result(SetSimulationState.Response.ALREADY_IN_TARGET_STATE,
                                      f'already in state {target}')
            return response
        node = self.node
        if target == S.STATE_PLAYING:
            self._set_paused(False)
        elif target == S.STATE_PAUSED:
            if now == S.STATE_STOPPED:
                response.result = _result(SetSimulationState.Response.INCORRECT_TRANSITION,
                                          'cannot pause a stopped simulation: play it (or step it)')
                return response
            self._set_paused(True)
        elif target == S.STATE_STOPPED:
            self._set_paused(True)
            try:
                self._reset(state=True, time=True)
            except Exception as exc:  # noqa: BLE001 - reported to the caller
                response.result = _result(SetSimulationState.Response.STATE_TRANSITION_ERROR,
                                          f'reset failed: {exc}')
                return response
            self.stopped = True
        elif target == S.STATE_QUITTING:
            node.get_logger().info('set_simulation_state: QUITTING - completing the bag, exiting')
            threading.Timer(0.2, node.context.try_shutdown).start()
        else:
            response.result = _result(SetSimulationState.Response.INCORRECT_TRANSITION,
                                      f'state {target} is not a state of this simulator '
                                      '(PLAYING 1, PAUSED 2, STOPPED 0, QUITTING 3)')
            return response
        response.result = _result(Result.RESULT_OK)
        return response

    def _set_paused(self, paused: bool):
        node = self.node
        node._paused = bool(paused)
        if not paused:
            self.stopped = False
        node._wake.set()

    def _reset(self, *, state: bool, time: bool):
        node = self.node
        x, y, yaw = node._initial_pose

        def do(sim):
            elapsed = node._time_offset + float(sim.time)
            if state:
                sim.reset(x, y, yaw)
                node._mux.clear()
                node._fault.clear()     # as ~/reset: leaves the error state
                node._time_offset = 0.0 if time else elapsed
            elif time:
                node._time_offset = -float(sim.time)
        node._call_in_loop(do)

    def reset(self, request, response):
        scope = int(request.scope)
        R = ResetSimulation.Request
        if scope in (R.SCOPE_DEFAULT, R.SCOPE_ALL):
            scope = R.SCOPE_TIME | R.SCOPE_STATE
        want_time, want_state = bool(scope & R.SCOPE_TIME), bool(scope & R.SCOPE_STATE)
        if not (want_time or want_state):
            response.result = _result(Result.RESULT_FEATURE_UNSUPPORTED,
                                      f'scope {request.scope}: only SCOPE_TIME (1) and '
                                      'SCOPE_STATE (2) are supported (nothing is ever spawned)')
            return response
        try:
            self._reset(state=want_state, time=want_time)
        except Exception as exc:  # noqa: BLE001
            response.result = _result(Result.RESULT_OPERATION_FAILED, f'reset failed: {exc}')
            return response
        response.result = _result(Result.RESULT_OK)
        return response

    # ------------------------------------------------------------ stepping
    def _check_steppable(self, steps) -> str:
        if not self.node._paused:
            return 'the simulation is playing: pause it first (set_simulation_state PAUSED)'
        if int(steps) < 1:
            return f'steps must be >= 1, got {steps}'
        return ''

    def _run_steps(self, n: int):
        """Step ``n`` physics steps in the physics thread; publish each publish period and at the end."""
        node = self.node
        from terrasim_ros.core.engine import SimulationError

        def do(sim):
            per = max(1, int(node._steps_per_publish))
            done = 0
            try:
                for k in range(n):
                    node._apply_commands()
                    sim.step(1)
                    done += 1
                    node._sim_time = node._time_offset + float(sim.time)
                    if (k + 1) % per == 0 or k == n - 1:
                        node._publish_state()
            except SimulationError as exc:
                node._fault.enter(exc, clock_time=node._sim_time, paused=node._paused)
                return done, str(exc)
            return done, ''
        return node._call_in_loop(do, timeout=30.0 + n * 0.05)

    def step(self, request, response):
        problem = self._check_steppable(request.steps)
        if problem:
            response.result = _result(Result.RESULT_OPERATION_FAILED, problem)
            return response
        with self._step_lock:
            self.stopped = False
            try:
                done, error = self._run_steps(int(request.steps))
            except Exception as exc:  # noqa: BLE001
                done, error = 0, str(exc)
        if error:
            response.result = _result(Result.RESULT_OPERATION_FAILED,
                                      f'stopped after {done} step(s): {error}')
        else:
            response.result = _result(Result.RESULT_OK)
        return response

    def simulate_steps(self, goal_handle):
        steps = int(goal_handle.request.steps)
        result = SimulateSteps.Result()
        problem = self._check_steppable(steps)
        if problem:
            result.result = _result(Result.RESULT_OPERATION_FAILED, problem)
            goal_handle.abort()
            return result
        chunk = max(1, int(self.node._steps_per_publish))
        completed = 0
        with self._step_lock:
            self.stopped = False
            while completed < steps:
                if goal_handle.is_cancel_requested:
                    goal_handle.canceled()
                    result.result = _result(Result.RESULT_OK,
                                            f'canceled after {completed} of {steps} steps')
                    return result
                n = min(chunk, steps - completed)
                try:
                    done, error = self._run_steps(n)
                except Exception as exc:  # noqa: BLE001
                    done, error = 0, str(exc)
                completed += done
                feedback = SimulateSteps.Feedback(completed_steps=completed,
                                                  remaining_steps=steps - completed)
                goal_handle.publish_feedback(feedback)
                if error:
                    goal_handle.abort()
                    result.result = _result(Result.RESULT_OPERATION_FAILED,
                                            f'stopped after {completed} step(s): {error}')
                    return result
        goal_handle.succeed()
        result.result = _result(Result.RESULT_OK)
        return result

    # ------------------------------------------------------------ entities
    def get_entities(self, request, response):
        f = request.filters
        if f.tags.tags:
            response.result = _result(Result.RESULT_FEATURE_UNSUPPORTED,
                                      'entity tags are not supported (ENTITY_TAGS)')
            return response
        if int(f.bounds.type) != 0 or len(f.bounds.points):
            response.result = _result(Result.RESULT_FEATURE_UNSUPPORTED,
                                      'bounds filters are not supported (ENTITY_BOUNDS)')
            return response
        names = [self.entity]
        if f.filter:
            try:
                pattern = re.compile(f.filter)
            except re.error as exc:
                response.result = _result(Result.RESULT_OPERATION_FAILED,
                                          f'filter {f.filter!r} is not a regular expression: {exc}')
                return response
            names = [n for n in names if pattern.search(n)]
        if f.categories and EntityCategory.CATEGORY_ROBOT not in [int(c.category)
                                                                  for c in f.categories]:
            names = []
        response.entities = names
        response.result = _result(Result.RESULT_OK)
        return response

    def get_entity_state(self, request, response):
        if request.entity != self.entity:
            response.result = _result(Result.RESULT_NOT_FOUND,
                                      f'no entity {request.entity!r} (the rover is {self.entity!r})')
            return response
        node = self.node
        try:
            snap = node._call_in_loop(lambda sim: sim.snapshot())
        except Exception as exc:  # noqa: BLE001
            response.result = _result(Result.RESULT_OPERATION_FAILED, str(exc))
            return response
        st = response.state
        st.header.frame_id = node._odom_frame
        st.header.stamp = node._rm.stamp(max(0.0, node._time_offset + float(snap.time)))
        p, q = snap.base_position, snap.base_quaternion
        st.pose.position.x, st.pose.position.y, st.pose.position.z = (float(v) for v in p)
        (st.pose.orientation.x, st.pose.orientation.y, st.pose.orientation.z,
         st.pose.orientation.w) = (float(v) for v in q)
        v, w = snap.base_linear_velocity, snap.base_angular_velocity
        st.twist.linear.x, st.twist.linear.y, st.twist.linear.z = (float(a) for a in v)
        st.twist.angular.x, st.twist.angular.y, st.twist.angular.z = (float(a) for a in w)
        response.result = _result(Result.RESULT_OK)
        return response

    def set_entity_state(self, request, response):
        node = self.node
        if request.entity != self.entity:
            response.result = _result(Result.RESULT_NOT_FOUND,
                                      f'no entity {request.entity!r} (the rover is {self.entity!r})')
            return response
        frame = request.state.header.frame_id
        if frame not in ('', 'world', node._odom_frame):
            response.result = _result(Result.RESULT_OPERATION_FAILED,
                                      f'frame {frame!r}: poses are set in {node._odom_frame!r} '
                                      '(or empty = world)')
            return response
        pose = request.state.pose
        p = np.array([pose.position.x, pose.position.y, pose.position.z], dtype=float)
        q = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z,
                      pose.orientation.w], dtype=float)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))) \
                or abs(float(np.linalg.norm(q)) - 1.0) > 1e-3:
            response.result = _result(SetEntityState.Response.INVALID_POSE,
                                      f'pose must be finite with a unit quaternion, got '
                                      f'position {p.tolist()}, orientation {q.tolist()}')
            return response
        dem = node._dem
        if hasattr(dem, 'contains') and not bool(np.all(dem.contains(p[0], p[1]))):
            response.result = _result(SetEntityState.Response.INVALID_POSE,
                                      f'({p[0]:g}, {p[1]:g}) m is off the terrain')
            return response
        tw = request.state.twist
        twist = [tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z]
        if any(v != 0.0 for v in twist):
            response.result = _result(Result.RESULT_OPERATION_FAILED,
                                      'a non-zero twist cannot be set: the rover is set down on '
                                      'the terrain at rest (send cmd_vel to move it)')
            return response
        yaw = math.atan2(2.0 * (q[3] * q[2] + q[0] * q[1]), 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2))

        def do(sim):
            elapsed = node._time_offset + float(sim.time)
            sim.reset(float(p[0]), float(p[1]), float(yaw))
            node._time_offset = elapsed
            node._mux.clear()
            node._fault.clear()
        try:
            node._call_in_loop(do)
        except Exception as exc:  # noqa: BLE001
            response.result = _result(Result.RESULT_OPERATION_FAILED,
                                      f'could not set the rover down there: {exc}')
            return response
        response.result = _result(Result.RESULT_OK)
        return response
