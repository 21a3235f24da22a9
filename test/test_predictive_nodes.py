"""The predictor and delay_relay nodes as users meet them: child processes, driven
from a probe node in this process (real rclpy, across processes).

1. bad input: a predictor fed by the probe (wall clock) diagnoses no telemetry,
   NaN, out-of-order stamps, unknown joints and bad commands, and keeps predicting;
2. the delay relay never releases a message early, and drops when told to;
3. end to end: simulator (namespace /rover) <- uplink relay <- operator probe;
   simulator -> downlink relay -> predictor (namespace /operator), with
   use_sim_time: predicted paths, odom, envelope, risk, and a what-if answer.
"""
from __future__ import annotations

import math
import sys
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from builtin_interfaces.msg import Duration, Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import Odometry, Path  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from terrasim_ros.core.engine import Simulator  # noqa: E402
from terrasim_ros.node_harness import NodeProcess, Probe, wait_ready  # noqa: E402
from terrasim_ros.ros_messages import joint_state_message, odometry_message  # noqa: E402

pytestmark = pytest.mark.ros

PREDICTOR = [sys.executable, '-m', 'terrasim_ros.predictor_node']
RELAY = [sys.executable, '-m', 'terrasim_ros.delay_relay']


def _status(probe, topic, name_part):
    """Newest DiagnosticStatus whose name contains ``name_part`` (or None)."""
    for arr in reversed(probe.messages(topic)):
        for st in arr.status:
            if name_part in st.name:
                return st
    return None


def _values(st):
    return {kv.key: kv.value for kv in st.values}


def _wait_status(probe, topic, name_part, predicate, timeout=60.0, what=''):
    box = []

    def ok():
        st = _status(probe, topic, name_part)
        if st is not None and predicate(st):
            box.append(st)
            return True
        return False
    probe.wait_for(ok, timeout, what or f'{name_part} status')
    return box[-1]


def _stamp(t):
    sec = int(math.floor(t))
    return Time(sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)


@pytest.fixture(scope='module')
def rest_snapshot():
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    return sim.snapshot()


def _odom_at(snap, t, *, nan=False):
    msg = odometry_message(snap)
    msg.header.stamp = _stamp(t)
    if nan:
        msg.pose.pose.position.x = float('nan')
    return msg


def test_predictor_diagnoses_bad_input_and_keeps_running(tmp_path, ros_env, rest_snapshot):
    log = tmp_path / 'predictor.log'
    proc = NodeProcess({'terrain': 'flat', 'ensemble': 1, 'horizon': 1.0, 'rate': 4.0,
                        'uplink_latency': 0.2, 'downlink_latency': 0.0, 'stale_after': 1.0},
                       command=PREDICTOR, env=ros_env, log=log).start()
    probe = Probe('predictive_probe', target='/terrasim_predictor')
    try:
        probe.subscribe('/diagnostics', DiagnosticArray)
        probe.subscribe('/predicted/odom', Odometry)
        probe.subscribe('/predicted/envelope', MarkerArray)
        odom = probe.publisher('/odom', Odometry)
        joints = probe.publisher('/joint_states', JointState)
        cmd = probe.publisher('/cmd_vel', Twist)
        # no telemetry yet
        _wait_status(probe, '/diagnostics', 'prediction',
                     lambda s: 'no telemetry' in s.message, 90.0, 'no-telemetry diagnostic')
        assert proc.alive()
        # new writers lose their first messages until DDS has matched them
        probe.wait_for(lambda: all(p.get_subscription_count() > 0 for p in (odom, joints, cmd)),
                       60.0, 'the predictor subscribed')
        now = time.time()
        # NaN pose
        odom.publish(_odom_at(rest_snapshot, now, nan=True))
        _wait_status(probe, '/diagnostics', 'input', lambda s: 'non-finite' in s.message)
        # a good sample, then one older than it (out of order)
        js = joint_state_message(rest_snapshot)
        js.header.stamp = _stamp(now)
        joints.publish(js)
        odom.publish(_odom_at(rest_snapshot, now))
        time.sleep(0.3)
        odom.publish(_odom_at(rest_snapshot, now - 1.0))
        _wait_status(probe, '/diagnostics', 'input', lambda s: 'out of order' in s.message)
        # a NaN command
        cmd.publish(Twist())
        bad = Twist()
        bad.linear.x = float('nan')
        cmd.publish(bad)
        _wait_status(probe, '/diagnostics', 'input', lambda s: 'non-finite' in s.message
                     and 'command' in s.message)
        # predictions flow again from the good sample
        probe.clear('/predicted/odom')
        odom.publish(_odom_at(rest_snapshot, time.time()))
        probe.wait_messages('/predicted/odom', 1, 60.0)
        st = _wait_status(probe, '/diagnostics', 'prediction', lambda s: 'predict_ms' in _values(s))
        v = _values(st)
        assert float(v['uplink_latency']) == pytest.approx(0.2)
        # no newer telemetry: after stale_after the prediction is marked stale (warning + display)
        _wait_status(probe, '/diagnostics', 'prediction', lambda s: _values(s).get('stale') == 'true'
                     and 'stale' in s.message and s.level == DiagnosticStatus.WARN)
        probe.wait_for(lambda: any(m.text == 'STALE' for arr in probe.messages('/predicted/envelope')
                                   for m in arr.markers), 30.0, 'STALE marker')
        # unknown joints: the prediction is refused with a message naming them
        js2 = joint_state_message(rest_snapshot)
        js2.header.stamp = _stamp(time.time())
        js2.name = ['bogus_joint'] + list(js2.name[1:])
        joints.publish(js2)
        _wait_status(probe, '/diagnostics', 'prediction', lambda s: 'bogus_joint' in s.message)
        counts = _values(_status(probe, '/diagnostics', 'input'))
        assert int(counts['out_of_order']) >= 1 and int(counts['telemetry_rejected']) >= 1
        assert int(counts['commands_rejected']) >= 1
        assert proc.alive(), proc.output()[-3000:]
    finally:
        probe.close()
        code = proc.stop()
    assert code == 0, proc.output()[-3000:]


def test_delay_relay_delays_and_drops(tmp_path, ros_env):
    procs = [NodeProcess({'topics': ['/relay_in /relay_out std_msgs/msg/String'], 'latency': 0.6},
                         command=RELAY, env=ros_env, log=tmp_path / 'relay.log', node_name='delay_relay'),
             NodeProcess({'topics': ['/drop_in /drop_out std_msgs/msg/String'], 'latency': 0.0,
                          'drop': 1.0}, command=RELAY, env=ros_env, log=tmp_path / 'drop.log',
                         namespace='/dropper')]
    for p in procs:
        p.start()
    probe = Probe('relay_probe')
    try:
        probe.subscribe('/relay_out', String)
        probe.subscribe('/drop_out', String)
        pub = probe.publisher('/relay_in', String)
        dpub = probe.publisher('/drop_in', String)
        sent = {}
        deadline = time.monotonic() + 60.0
        i = 0
        while len(probe.messages('/relay_out')) < 3 and time.monotonic() < deadline:
            sent[str(i)] = time.monotonic()
            pub.publish(String(data=str(i)))
            dpub.publish(String(data=str(i)))
            i += 1
            time.sleep(0.1)
        got = probe.timed('/relay_out')
        assert len(got) >= 3, [p.output()[-2000:] for p in procs]
        for t_recv, msg in got:
            assert t_recv - sent[msg.data] >= 0.6 - 0.02      # never early
        assert probe.messages('/drop_out') == []
    finally:
        probe.close()
        codes = [p.stop() for p in procs]
    assert codes == [0, 0], [p.output()[-2000:] for p in procs]


def _t(stamp):
    return stamp.sec + 1e-9 * stamp.nanosec


def test_end_to_end_through_relays(tmp_path, ros_env):
    """Simulator as the remote rover, 0.75 s each way: the predictor's pose at the
    moment a command sent now takes effect is closer to the rover's own odometry at
    that stamp than the delayed telemetry is; a what-if request is answered."""
    L = 0.75
    # No command timeout on either side (cmd_timeout 0): at real time a stall of
    # this process or of a relay longer than a timeout would stop the rover (and
    # the predictor, seeing commands at other instants, may not agree); the
    # timeout's model is checked against the node's CommandMux in test_predictive_core.
    sim = NodeProcess({'terrain': 'flat', 'real_time_factor': 1.0, 'publish_rate': 20.0,
                       'cmd_timeout': 0.0}, env=ros_env, log=tmp_path / 'sim.log',
                      namespace='/rover')
    up = NodeProcess({'topics': ['/operator/cmd_vel /rover/cmd_vel geometry_msgs/msg/Twist'],
                      'latency': L, 'use_sim_time': True}, command=RELAY, env=ros_env,
                     log=tmp_path / 'up.log', namespace='/uplink')
    down = NodeProcess({'topics': ['/rover/odom /operator/odom nav_msgs/msg/Odometry',
                                   '/rover/joint_states /operator/joint_states sensor_msgs/msg/JointState'],
                        'latency': L, 'use_sim_time': True}, command=RELAY, env=ros_env,
                       log=tmp_path / 'down.log', namespace='/downlink')
    pred = NodeProcess({'terrain': 'flat', 'ensemble': 2, 'horizon': 2.0, 'rate': 1.0,
                        'cmd_timeout': 0.0, 'use_sim_time': True}, command=PREDICTOR, env=ros_env,
                       log=tmp_path / 'pred.log', namespace='/operator')
    procs = [sim, up, down, pred]
    for p in procs:
        p.start()
    probe = Probe('e2e_probe', target='/rover/terrasim')
    outs = lambda: '\n'.join(p.output()[-1500:] for p in procs)  # noqa: E731
    try:
        probe.subscribe('/rover/odom', Odometry)
        probe.subscribe('/operator/odom', Odometry)
        probe.subscribe('/operator/predicted/odom', Odometry)
        probe.subscribe('/operator/predicted/path', Path)
        probe.subscribe('/operator/predicted/committed_path', Path)
        probe.subscribe('/operator/predicted/envelope', MarkerArray)
        probe.subscribe('/operator/diagnostics', DiagnosticArray)
        probe.subscribe('/operator/predicted/what_if/path', Path)
        probe.subscribe('/operator/predicted/what_if/risk', DiagnosticArray)
        wait_ready(probe, sim)
        cmd = probe.publisher('/operator/cmd_vel', Twist)
        tw = Twist()
        tw.linear.x = 0.15
        deadline = time.monotonic() + 150.0
        good = []
        while time.monotonic() < deadline and len(good) < 2:
            cmd.publish(tw)
            time.sleep(0.1)
            rover = probe.messages('/rover/odom')
            # judged from 3 s (sim) after the rover started moving: discovery of the
            # relays' endpoints can take seconds under load, and until then the
            # commands the predictor hears do not reach the rover
            t_move = next((_t(m.header.stamp) for m in rover if m.twist.twist.linear.x > 0.05), None)
            for p in probe.messages('/operator/predicted/odom'):
                t_eff = _t(p.header.stamp)
                if t_move is None or t_eff < t_move + 3.0 or \
                        any(_t(g[0].header.stamp) == t_eff for g in good):
                    continue            # wait until the rover has been driving for a while
                at = [m for m in rover if abs(_t(m.header.stamp) - t_eff) < 0.03]
                if at:
                    good.append((p, at[0]))
        assert len(good) >= 2, outs()
        # auto: the measured odom age (median of the last 20; the predictor's /clock
        # may trail the relay's a little).  A stall of the predictor or the relay
        # skews a few samples, so it is judged on the statuses until one is in range.
        def measured(s):
            v = _values(s)
            return 'predict_ms' in v and L - 0.1 <= float(v['downlink_latency']) < L + 0.5
        try:
            st = _wait_status(probe, '/operator/diagnostics', 'prediction', measured)
        except TimeoutError as exc:
            raise AssertionError(f"{exc}: {_values(_status(probe, '/operator/diagnostics', 'prediction'))}") \
                from None
        v = _values(st)
        # online soil calibration is on by default: its corrections are in the status
        assert 0.3 < float(v['soil_factor_phi']) < 3 and 0.3 < float(v['soil_factor_k']) < 3, v
        for p, truth in good:
            err = math.hypot(p.pose.pose.position.x - truth.pose.pose.position.x,
                             p.pose.pose.position.y - truth.pose.pose.position.y)
            # the delayed telemetry shown at that moment lags by the round trip
            delayed = 0.15 * 2 * L
            assert err < 0.5 * delayed, (err, delayed, outs())
        path = probe.last('/operator/predicted/path')
        committed = probe.last('/operator/predicted/committed_path')
        assert len(path.poses) >= 20 and len(committed.poses) >= 10
        assert path.header.frame_id == 'odom'
        assert _t(path.poses[-1].header.stamp) - _t(path.poses[0].header.stamp) == pytest.approx(2.0, abs=0.11)
        env = probe.last('/operator/predicted/envelope')
        assert {m.id for m in env.markers} == {0, 1, 2, 3}
        # what-if: 2 s at 0.3 m/s, answered with the request's stamp
        req = MultiDOFJointTrajectory()
        req.header.stamp = Time(sec=424242, nanosec=7)
        for t, vx in ((0.0, 0.3), (2.0, 0.0)):
            pt = MultiDOFJointTrajectoryPoint(time_from_start=Duration(sec=int(t)))
            tv = Twist()
            tv.linear.x = vx
            pt.velocities = [tv]
            req.points.append(pt)
        wpub = probe.publisher('/operator/predicted/what_if/request', MultiDOFJointTrajectory)
        bad = MultiDOFJointTrajectory()
        bad.header.stamp = Time(sec=515151)
        probe.wait_for(lambda: wpub.get_subscription_count() > 0, 30.0, 'what-if subscriber')
        wpub.publish(req)
        wpub.publish(bad)
        ids = lambda topic: {m.header.stamp.sec for m in probe.messages(topic)}  # noqa: E731
        try:
            probe.wait_for(lambda: 424242 in ids('/operator/predicted/what_if/path')
                           and 515151 in ids('/operator/predicted/what_if/risk'), 120.0, 'what-if answers')
        except TimeoutError as exc:
            raise AssertionError(f"{exc}: {ids('/operator/predicted/what_if/path')} "
                                 f"{ids('/operator/predicted/what_if/risk')}\n{outs()}") from None
        wpath = [m for m in probe.messages('/operator/predicted/what_if/path') if m.header.stamp.sec == 424242][0]
        travel = math.hypot(wpath.poses[-1].pose.position.x - wpath.poses[0].pose.position.x,
                            wpath.poses[-1].pose.position.y - wpath.poses[0].pose.position.y)
        assert 0.3 < travel < 0.7                       # 2 s at 0.3 m/s, slip and spin-up
        risks = {m.header.stamp.sec: m.status[0] for m in probe.messages('/operator/predicted/what_if/risk')}
        assert risks[515151].level == DiagnosticStatus.ERROR and 'no points' in risks[515151].message
        wv = _values(risks[424242])
        assert float(wv['peak_slip']) > 0 and float(wv['stability_limit_deg']) > 10
        assert all(p.alive() for p in procs), outs()
    finally:
        probe.close()
        codes = [p.stop() for p in reversed(procs)]
    assert codes == [0, 0, 0, 0], outs()
