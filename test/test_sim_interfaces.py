"""The simulation_interfaces services and action, called from another process as a client would.

Each service with its result codes for good and bad requests.  Waits are in
simulated time or on responses; nothing asserts on wall-clock durations.
"""
import math
import time

import pytest

rclpy = pytest.importorskip('rclpy')
si = pytest.importorskip('simulation_interfaces.srv',
                         reason='simulation_interfaces not built: run make install')

from simulation_interfaces.action import SimulateSteps  # noqa: E402
from simulation_interfaces.msg import (EntityCategory, Result, SimulationState,  # noqa: E402
                                       SimulatorFeatures)
from simulation_interfaces.srv import (GetEntities, GetEntityState,  # noqa: E402
                                       GetSimulationState, GetSimulatorFeatures,
                                       ResetSimulation, SetEntityState, SetSimulationState,
                                       StepSimulation)

from test_node import odom_after, sim_now, start_node, t_of, wait_sim  # noqa: E402

pytestmark = pytest.mark.ros
ROVER = 'el_dorado_ii'
OK = Result.RESULT_OK


@pytest.fixture(scope='module')
def sim(tmp_path_factory, ros_env):
    yield from start_node(tmp_path_factory, ros_env)


def paused_time(probe):
    """Simulated time (s) at which a just-paused simulation stands, once /clock shows it.

    The publish period in progress at the pause still ends, whenever a loaded
    node gets to it; GetEntityState is answered by the physics thread after it,
    stamped with the simulated time, so no wall-clock wait guesses when /clock stops.
    """
    res = probe.call(GetEntityState, 'get_entity_state', GetEntityState.Request(entity=ROVER))
    assert res.result.result == OK
    t = t_of(res.state.header.stamp)
    probe.wait_for(lambda: sim_now(probe) >= t - 1e-6, 60, f'/clock at t={t:.6f} s')
    return t


def state(probe):
    res = probe.call(GetSimulationState, 'get_simulation_state')
    assert res.result.result == OK
    return res.state.state


def set_state(probe, target):
    req = SetSimulationState.Request()
    req.state.state = target
    return probe.call(SetSimulationState, 'set_simulation_state', req).result


def test_features_declare_what_is_supported_and_nothing_else(sim):
    _, probe = sim
    f = probe.call(GetSimulatorFeatures, 'get_simulator_features').features
    F = SimulatorFeatures
    have = set(f.features)
    assert {F.SIMULATION_RESET, F.SIMULATION_RESET_TIME, F.SIMULATION_RESET_STATE,
            F.SIMULATION_STATE_GETTING, F.SIMULATION_STATE_SETTING, F.SIMULATION_STATE_PAUSE,
            F.STEP_SIMULATION_SINGLE, F.STEP_SIMULATION_MULTIPLE, F.STEP_SIMULATION_ACTION,
            F.ENTITY_STATE_GETTING, F.ENTITY_STATE_SETTING} <= have
    assert not have & {F.SPAWNING, F.DELETING, F.NAMED_POSES, F.ENTITY_TAGS, F.ENTITY_BOUNDS,
                       F.SIMULATION_RESET_SPAWNED, F.WORLD_LOADING, F.SPAWNABLES}


def test_play_pause_stop_transitions_and_codes(sim):
    _, probe = sim
    S = SimulationState
    R = SetSimulationState.Response
    assert state(probe) == S.STATE_PLAYING
    probe.wait_for(lambda: sim_now(probe) > 1.0, 60, '1 s of simulated time')
    assert set_state(probe, S.STATE_PLAYING).result == R.ALREADY_IN_TARGET_STATE
    assert set_state(probe, S.STATE_PAUSED).result == OK
    assert state(probe) == S.STATE_PAUSED
    t0 = sim_now(probe)
    assert set_state(probe, S.STATE_PAUSED).result == R.ALREADY_IN_TARGET_STATE
    # STOPPED = paused and reset: time restarts at 0
    assert set_state(probe, S.STATE_STOPPED).result == OK
    assert state(probe) == S.STATE_STOPPED
    assert set_state(probe, S.STATE_PAUSED).result == R.INCORRECT_TRANSITION
    assert set_state(probe, S.STATE_NO_WORLD).result == R.INCORRECT_TRANSITION
    assert set_state(probe, S.STATE_PLAYING).result == OK
    # a /clock from the restarted time (below the time of the pause), running
    probe.wait_for(lambda: 0.2 < sim_now(probe) < t0, 60, 'time restarted and running')
    assert state(probe) == S.STATE_PLAYING


def test_step_simulation_only_when_paused(sim):
    _, probe = sim
    res = probe.call(StepSimulation, 'step_simulation', StepSimulation.Request(steps=3))
    assert res.result.result == Result.RESULT_OPERATION_FAILED        # playing
    assert set_state(probe, SimulationState.STATE_PAUSED).result == OK
    try:
        t0 = paused_time(probe)
        res = probe.call(StepSimulation, 'step_simulation', StepSimulation.Request(steps=40))
        assert res.result.result == OK, res.result.error_message
        from test_node import PHYSICS_RATE
        # the 40 steps are 10 publish periods, each with its /clock; /clock is another
        # DDS writer than the service reply, so the last one may arrive after the reply
        expected = t0 + 40 / PHYSICS_RATE
        probe.wait_for(lambda: sim_now(probe) >= expected - 1e-6, 60, 'clock after the steps')
        time.sleep(0.2)                            # paused: no period beyond the 40 steps
        assert sim_now(probe) == pytest.approx(expected, abs=1e-6)
        res = probe.call(StepSimulation, 'step_simulation', StepSimulation.Request(steps=0))
        assert res.result.result == Result.RESULT_OPERATION_FAILED
    finally:
        assert set_state(probe, SimulationState.STATE_PLAYING).result == OK


def test_simulate_steps_action_with_feedback(sim):
    from rclpy.action import ActionClient
    _, probe = sim
    client = ActionClient(probe.node, SimulateSteps, '/terrasim/simulate_steps')
    assert client.wait_for_server(timeout_sec=60)       # a new client: discovery first
    # Feedback is read from its topic: feedback and result are different DDS
    # writers, the last feedback may arrive after the result, and rclpy's
    # ActionClient drops feedback that comes after the result it has.
    topic = '/terrasim/simulate_steps/_action/feedback'
    probe.subscribe(topic, SimulateSteps.Impl.FeedbackMessage)
    probe.wait_for(lambda: probe.node.count_publishers(topic) > 0, 60, 'feedback publisher')

    def run(steps):
        goal = client.send_goal_async(SimulateSteps.Goal(steps=steps))
        probe.wait_for(goal.done, 60, 'goal response')
        handle = goal.result()
        assert handle.accepted
        res = handle.get_result_async()
        probe.wait_for(res.done, 120, 'action result')
        return res.result(), bytes(handle.goal_id.uuid)

    def feedback(goal):
        return [m.feedback for m in probe.messages(topic) if bytes(m.goal_id.uuid) == goal]
    out, _ = run(10)                                 # playing: refused
    assert out.result.result.result == Result.RESULT_OPERATION_FAILED
    assert set_state(probe, SimulationState.STATE_PAUSED).result == OK
    try:
        out, goal = run(55)
        assert out.result.result.result == OK, out.result.result.error_message
        # feedback is a topic and the result a service: the last feedback may
        # arrive after the result (it did, on a loaded CI machine: 32 of 55)
        probe.wait_for(lambda: feedback(goal) and feedback(goal)[-1].completed_steps == 55,
                       60, 'the feedback of 55 completed steps')
        assert feedback(goal)[-1].remaining_steps == 0
        done = [f.completed_steps for f in feedback(goal)]
        assert done == sorted(done) and len(done) >= 2
    finally:
        assert set_state(probe, SimulationState.STATE_PLAYING).result == OK
        client.destroy()


def test_entities_and_filters(sim):
    _, probe = sim
    res = probe.call(GetEntities, 'get_entities')
    assert res.result.result == OK and list(res.entities) == [ROVER]
    req = GetEntities.Request()
    req.filters.filter = '^el_'
    assert list(probe.call(GetEntities, 'get_entities', req).entities) == [ROVER]
    req.filters.filter = 'nothing_like_it'
    assert list(probe.call(GetEntities, 'get_entities', req).entities) == []
    req.filters.filter = '('
    assert probe.call(GetEntities, 'get_entities', req).result.result == \
        Result.RESULT_OPERATION_FAILED
    req = GetEntities.Request()
    req.filters.categories = [EntityCategory(category=EntityCategory.CATEGORY_HUMAN)]
    assert list(probe.call(GetEntities, 'get_entities', req).entities) == []
    req.filters.categories = [EntityCategory(category=EntityCategory.CATEGORY_ROBOT)]
    assert list(probe.call(GetEntities, 'get_entities', req).entities) == [ROVER]
    req = GetEntities.Request()
    req.filters.tags.tags = ['x']
    assert probe.call(GetEntities, 'get_entities', req).result.result == \
        Result.RESULT_FEATURE_UNSUPPORTED


def test_get_and_set_entity_state(sim):
    _, probe = sim
    res = probe.call(GetEntityState, 'get_entity_state', GetEntityState.Request(entity='nope'))
    assert res.result.result == Result.RESULT_NOT_FOUND
    res = probe.call(GetEntityState, 'get_entity_state', GetEntityState.Request(entity=ROVER))
    assert res.result.result == OK and res.state.header.frame_id == 'odom'
    odom = probe.last('/odom').pose.pose.position
    assert res.state.pose.position.x == pytest.approx(odom.x, abs=0.05)

    def set_pose(px, py, yaw, **twist):
        req = SetEntityState.Request(entity=ROVER)
        req.state.header.frame_id = 'odom'
        req.state.pose.position.x, req.state.pose.position.y = px, py
        req.state.pose.orientation.z = math.sin(yaw / 2)
        req.state.pose.orientation.w = math.cos(yaw / 2)
        for k, v in twist.items():
            setattr(req.state.twist.linear, k, v)
        return probe.call(SetEntityState, 'set_entity_state', req).result
    assert set_pose(1.5, -0.5, 0.7).result == OK
    wait_sim(probe, 0.3)
    res = probe.call(GetEntityState, 'get_entity_state', GetEntityState.Request(entity=ROVER))
    p, q = res.state.pose.position, res.state.pose.orientation
    assert (p.x, p.y) == pytest.approx((1.5, -0.5), abs=0.02)
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(0.7, abs=0.02)
    assert set_pose(1.0, 0.0, 0.0, x=0.5).result == Result.RESULT_OPERATION_FAILED
    assert set_pose(1e6, 0.0, 0.0).result == SetEntityState.Response.INVALID_POSE
    assert set_pose(math.nan, 0.0, 0.0).result == SetEntityState.Response.INVALID_POSE
    req = SetEntityState.Request(entity='nope')
    assert probe.call(SetEntityState, 'set_entity_state', req).result.result == \
        Result.RESULT_NOT_FOUND


def test_reset_simulation_scopes(sim):
    _, probe = sim
    R = ResetSimulation.Request
    req = SetEntityState.Request(entity=ROVER)              # away from initial_pose first
    req.state.pose.position.x, req.state.pose.orientation.w = 1.0, 1.0
    assert probe.call(SetEntityState, 'set_entity_state', req).result.result == OK
    wait_sim(probe, 0.5)
    t_before = sim_now(probe)
    res = probe.call(ResetSimulation, 'reset_simulation', R(scope=R.SCOPE_STATE))
    assert res.result.result == OK
    # GetEntityState is answered by the physics thread after the reset, stamped
    got = probe.call(GetEntityState, 'get_entity_state', GetEntityState.Request(entity=ROVER))
    t_reset = t_of(got.state.header.stamp)
    assert t_reset > t_before                            # time goes on
    q = got.state.pose.position
    assert (q.x, q.y) == pytest.approx((0.0, 0.0), abs=0.02)
    p = odom_after(probe, t_reset).pose.pose.position    # /odom from after the reset
    assert (p.x, p.y) == pytest.approx((0.0, 0.0), abs=0.02)   # initial_pose
    res = probe.call(ResetSimulation, 'reset_simulation', R(scope=R.SCOPE_SPAWNED))
    assert res.result.result == Result.RESULT_FEATURE_UNSUPPORTED
    t_before = sim_now(probe)
    res = probe.call(ResetSimulation, 'reset_simulation', R())      # default = all
    assert res.result.result == OK
    probe.wait_for(lambda: sim_now(probe) < t_before, 60, 'time restarted')
