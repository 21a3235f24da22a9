"""Motion under commands (forward, turn, stop after the timeout; array commands; bad input).

Tests wait in simulated time, so they hold whatever the achieved real-time factor.
"""
import math
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from geometry_msgs.msg import Twist  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from test_node import (ROLLING_RADIUS, WHEELS, diag_value, drive, fresh_diagnostics,  # noqa: E402
                       odom_after, reset, start_node, t_of, trapezoid, yaw_of)

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def sim(tmp_path_factory, ros_env):
    yield from start_node(tmp_path_factory, ros_env)


#: cmd_timeout (s of simulated time) while a test drives with cmd_vel: at real
#: time, a stall of this process longer than it would time a drive out midway
DRIVE_TIMEOUT = 3.0


def simulator_values(arr):
    """{key: value} of the simulator's status in a DiagnosticArray."""
    for st in arr.status:
        if st.name.endswith('simulator'):
            return {kv.key: kv.value for kv in st.values}
    raise KeyError('simulator')


@pytest.mark.slow
def test_forward_then_turn_then_stop_after_timeout(sim):
    _, probe = sim
    assert probe.set_parameters({'cmd_timeout': DRIVE_TIMEOUT})[0].successful
    try:
        _forward_turn_stop(probe)
    finally:
        assert probe.set_parameters({'cmd_timeout': 0.5})[0].successful


def _forward_turn_stop(probe):
    reset(probe)
    pub = probe.publisher('/cmd_vel', Twist)
    fwd = Twist()
    fwd.linear.x = 0.25
    probe.clear('/odom')
    probe.clear('/joint_states')
    drive(probe, pub, fwd, 3.0)
    odom = probe.messages('/odom')
    js = probe.messages('/joint_states')
    # --- forward: moves along +x, little sideways or yaw
    p0, p1 = odom[0].pose.pose.position, odom[-1].pose.pose.position
    dx, dy = p1.x - p0.x, p1.y - p0.y
    assert dx > 0.2, dx
    assert abs(dy) < 0.1 * dx
    assert abs(yaw_of(odom[-1].pose.pose.orientation) - yaw_of(odom[0].pose.pose.orientation)) < 0.1
    # --- odometry twist agrees with the finite difference of its own poses
    later = [m for m in odom if t_of(m.header.stamp) >= t_of(odom[0].header.stamp) + 1.5]
    ts = np.array([t_of(m.header.stamp) for m in later])
    xs = np.array([m.pose.pose.position.x for m in later])
    vx_fd = (xs[-1] - xs[0]) / (ts[-1] - ts[0])
    vx_tw = trapezoid([m.twist.twist.linear.x for m in later], ts) / (ts[-1] - ts[0])
    assert vx_tw == pytest.approx(vx_fd, rel=0.1, abs=0.01)
    # --- joint states agree with odometry: wheel travel (at the rolling radius
    # r_s that the slip uses) >= body travel up to the small negative free-rolling
    # slip of r_s = r + h (about -0.01), same order
    idx = [js[0].name.index(w) for w in WHEELS]
    travel = np.array([js[-1].position[i] - js[0].position[i] for i in idx]) * ROLLING_RADIUS
    dist = math.hypot(dx, dy)
    assert np.all(travel > 0)
    assert np.all(travel >= 0.95 * dist) and np.all(travel <= 3.0 * dist), (travel, dist)
    # joint positions are the integral of joint velocities
    jt = np.array([t_of(m.header.stamp) for m in js])
    for i in idx:
        vel = np.array([m.velocity[i] for m in js])
        pos = np.array([m.position[i] for m in js])
        assert trapezoid(vel, jt) == pytest.approx(pos[-1] - pos[0], rel=0.05, abs=0.02)

    # --- turn left: yaw increases, right wheels faster than left wheels
    turn = Twist()
    turn.linear.x = 0.15
    turn.angular.z = 0.5
    yaw0 = yaw_of(probe.last('/odom').pose.pose.orientation)
    drive(probe, pub, turn, 3.0)
    yaw1 = yaw_of(probe.last('/odom').pose.pose.orientation)
    assert yaw1 - yaw0 > 0.15, (yaw0, yaw1)
    last_js = probe.last('/joint_states')
    v = {n: last_js.velocity[last_js.name.index(n)] for n in WHEELS}
    assert v['wheel_2_joint'] > v['wheel_1_joint'] and v['wheel_4_joint'] > v['wheel_3_joint']

    # --- stop: no command for cmd_timeout -> the body twist is set to zero and
    # the command limiter ramps the wheels down (angular deceleration 1.5 rad/s^2,
    # jerk 15 rad/s^3: about 0.4 s from this turn), so the commanded speeds (per
    # wheel in diagnostics) are 0 from cmd_timeout + 1 s on; then the rover stops.
    # The last command's time is the node's own (diagnostics: stamp - command_age),
    # not when this process stopped publishing.  Diagnostics come once per
    # wall-clock second: wait (in simulated time) until one is stamped late enough.
    tw = probe.last('/odom').twist.twist.linear
    v_driving = math.hypot(tw.x, tw.y)
    n_diag = len(probe.messages('/diagnostics'))

    def last_command():
        """Newest command time (s) the node reported after the drive, or None."""
        times = [t_of(a.header.stamp) - float(simulator_values(a)['command_age'])
                 for a in probe.messages('/diagnostics')[n_diag:]]
        return max(times) if times else None

    def stop_seen():
        t_cmd = last_command()
        return t_cmd is not None and any(
            t_of(a.header.stamp) >= t_cmd + DRIVE_TIMEOUT + 1.5
            for a in probe.messages('/diagnostics')[n_diag:])
    probe.wait_for(stop_seen, 60 + 10 * DRIVE_TIMEOUT,
                   'a diagnostics message 1.5 s after the cmd_vel timeout')
    t_cmd = last_command()
    commanded = {}
    for arr in probe.messages('/diagnostics')[n_diag:]:
        t = t_of(arr.header.stamp)
        commanded[t] = [float({kv.key: kv.value for kv in st.values}['commanded_speed'])
                        for st in arr.status[1:]]
    early = [v for t, v in commanded.items() if t_cmd <= t < t_cmd + DRIVE_TIMEOUT - 0.05]
    late = [v for t, v in commanded.items() if t >= t_cmd + DRIVE_TIMEOUT + 1.0]
    assert early and late, (t_cmd, commanded)
    assert all(c == 0.0 for v in late for c in v), (t_cmd, commanded)
    assert all(max(abs(c) for c in v) > 0.5 for v in early), (t_cmd, commanded)
    # ... and the rover comes to rest: wheels and body, 2 s after the timeout
    js = odom_after(probe, t_cmd + DRIVE_TIMEOUT + 2.0, '/joint_states')
    assert max(abs(js.velocity[js.name.index(w)]) for w in WHEELS) < 0.3
    tw = odom_after(probe, t_cmd + DRIVE_TIMEOUT + 2.0).twist.twist.linear
    assert math.hypot(tw.x, tw.y) < 0.05 and math.hypot(tw.x, tw.y) < 0.3 * v_driving


def test_wheel_array_commands_and_clamping(sim):
    _, probe = sim
    reset(probe)
    pub = probe.publisher('/wheel_velocity_controller/commands', Float64MultiArray)
    before = int(diag_value(probe, 'commands_clamped'))
    drive(probe, pub, Float64MultiArray(data=[3.0, 3.0, 3.0, 3.0]), 1.5)
    js = probe.last('/joint_states')
    for w in WHEELS:
        assert js.velocity[js.name.index(w)] == pytest.approx(3.0, abs=0.5)
    drive(probe, pub, Float64MultiArray(data=[50.0, 50.0, 50.0, 50.0]), 1.5)  # max_speed 6
    js = probe.last('/joint_states')
    for w in WHEELS:
        assert js.velocity[js.name.index(w)] == pytest.approx(6.0, abs=0.8)
    probe.wait_for(lambda: int(diag_value(probe, 'commands_clamped')) > before, 60,
                   'clamped commands counted in diagnostics')


def test_bad_commands_are_rejected_and_the_last_good_one_holds(sim):
    proc, probe = sim
    reset(probe)
    wheels = probe.publisher('/wheel_velocity_controller/commands', Float64MultiArray)
    steer = probe.publisher('/steering_position_controller/commands', Float64MultiArray)
    cmd = probe.publisher('/cmd_vel', Twist)
    fresh_diagnostics(probe)
    rejected0 = int(diag_value(probe, 'commands_rejected'))
    # arrays hold (no timeout): only a bad command could change the speeds
    drive(probe, wheels, Float64MultiArray(data=[2.0] * 4), 1.2)
    for pub in (steer, cmd):          # new writers lose their first messages until matched
        probe.wait_for(lambda pub=pub: pub.get_subscription_count() > 0, 60,
                       'subscriber matched')
    bad_twist = Twist()
    bad_twist.linear.x = math.nan
    bad = [(wheels, Float64MultiArray(data=[1.0, 1.0, 1.0])),           # wrong length
           (wheels, Float64MultiArray(data=[1.0, math.nan, 1.0, 1.0])),  # NaN
           (wheels, Float64MultiArray(data=[1.0, 1.0, math.inf, 1.0])),  # inf
           (steer, Float64MultiArray(data=[0.1])),                      # El-Dorado: no steering
           (cmd, bad_twist)]
    for pub, msg in bad:
        pub.publish(msg)
        time.sleep(0.05)
    # every bad command is counted once a diagnostics message after them came ...
    probe.wait_for(lambda: int(diag_value(probe, 'commands_rejected')) - rejected0 >= len(bad),
                   60, f'{len(bad)} rejections in diagnostics')
    arr = probe.last('/diagnostics')
    assert int(diag_value(probe, 'commands_rejected')) - rejected0 == len(bad)
    # ... and after them (by stamp) the wheels still turn at the last good command
    js = odom_after(probe, t_of(arr.header.stamp), '/joint_states')
    for w in WHEELS:
        assert js.velocity[js.name.index(w)] == pytest.approx(2.0, abs=0.5)
    out = proc.output()
    assert 'expected 4 values' in out or 'not finite' in out, out[-2000:]

