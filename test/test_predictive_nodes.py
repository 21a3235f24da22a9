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

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from builtin_interfaces.msg import Duration, Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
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
                        'uplink_latency': 0.2, 'downlink_latency': 0.0, 'stale_after': 30.0},
                       command=PREDICTOR, env=ros_env, log=log).start()
    probe = Probe('predictive_probe', target='/terrasim_predictor')
    try:
        probe.subscribe('/diagnostics', DiagnosticArray)
        probe.subscribe('/predicted/odom', Odometry)
        odom = probe.publisher('/odom', Odometry)
        joints = probe.publisher('/joint_states', JointState)
        cmd = probe.publisher('/cmd_vel', Twist)
        # no telemetry yet
        _wait_status(probe, '/diagnostics', 'prediction',
                     lambda s: 'no telemetry' in s.message, 90.0, 'no-telemetry diagnostic')
        assert proc.alive()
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
