"""Nodes started one at a time (no other simulator on the domain): integer parameters
and Ctrl-C with use_sim_time.  Nothing asserts on wall-clock durations."""
import random
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip('rclpy')

from nav_msgs.msg import Odometry  # noqa: E402

from test_node import PUBLISH_RATE, start_node  # noqa: E402
from terrasim_ros.node_harness import NodeProcess, Probe, wait_ready  # noqa: E402

pytestmark = pytest.mark.ros

try:
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - make install builds it
    TFMessage = None


def test_integer_parameters_are_accepted(tmp_path_factory, ros_env):
    """``-p real_time_factor:=0 publish_rate:=100 cmd_timeout:=0 initial_pose:=[1,2,0]``."""
    gen = start_node(tmp_path_factory, ros_env, real_time_factor=0, publish_rate=100,
                     cmd_timeout=0, initial_pose=[1, 2, 0], publish_link_tf=False)
    proc, probe = next(gen)
    try:
        got = probe.get_parameters(['real_time_factor', 'publish_rate', 'cmd_timeout',
                                    'initial_pose'])
        assert got['real_time_factor'] == 0.0 and isinstance(got['real_time_factor'], float)
        assert got['publish_rate'] == 100.0 and isinstance(got['publish_rate'], float)
        assert got['cmd_timeout'] == 0.0
        assert list(got['initial_pose']) == [1.0, 2.0, 0.0]
        # ... and at run time (ros2 param set real_time_factor 1)
        results = probe.set_parameters({'real_time_factor': 1, 'cmd_timeout': 2})
        assert all(r.successful for r in results), [r.reason for r in results]
        got = probe.get_parameters(['real_time_factor', 'cmd_timeout'])
        assert got == {'real_time_factor': 1.0, 'cmd_timeout': 2.0}
        # a string is still refused
        assert not probe.set_parameters({'real_time_factor': 'fast'})[0].successful
        probe.subscribe('/odom', Odometry)
        odom = probe.wait_messages('/odom', 1, 60)[-1]       # a new subscription: discovery
        assert (odom.pose.pose.position.x, odom.pose.pose.position.y) == pytest.approx(
            (1.0, 2.0), abs=0.05)
        if TFMessage is not None:
            # publish_link_tf:=false: only the odom-rooted frames, no /tf_static
            probe.subscribe('/tf', TFMessage)
            msg = probe.wait_messages('/tf', 2, 60)[-1]
            assert {tf.header.frame_id for tf in msg.transforms} == {'odom'}
            # endpoints' node names come apart from the endpoints (ros_discovery_info):
            # once /tf's is known as terrasim's, a /tf_static of terrasim's would be too
            probe.wait_for(lambda: [i for i in probe.node.get_publishers_info_by_topic('/tf')
                                    if i.node_name == 'terrasim'], 60, "terrasim's /tf publisher")
            assert not [i for i in probe.node.get_publishers_info_by_topic('/tf_static')
                        if i.node_name == 'terrasim']
    finally:
        gen.close()


def test_command_limit_parameters(tmp_path_factory, ros_env):
    """diff_drive_controller-style cmd_vel limits: rover-file defaults, integer
    overrides, run-time changes, bad values refused; cmd_vel ramps at the limit."""
    from geometry_msgs.msg import Twist
    # Real time, not as fast as possible: at real_time_factor 0 the node publishes
    # hundreds of /odom a second and a loaded probe keeps only the newest of them
    # (seen: the first moving sample received was already at 0.245 m/s).  A long
    # cmd_timeout, so that a stall of this process does not interrupt the ramp.
    gen = start_node(tmp_path_factory, ros_env, terrain='flat', real_time_factor=1,
                     cmd_timeout=10, **{'linear.x.max_acceleration': 1, 'angular.z.max_jerk': 0})
    proc, probe = next(gen)
    try:
        names = ['linear.x.max_acceleration', 'linear.x.max_velocity', 'angular.z.max_jerk',
                 'angular.z.max_acceleration']
        got = probe.get_parameters(names)
        assert got == {'linear.x.max_acceleration': 1.0, 'linear.x.max_velocity': 0.6,
                       'angular.z.max_jerk': 0.0, 'angular.z.max_acceleration': 1.5}
        assert not probe.set_parameters({'linear.x.max_acceleration': -1.0})[0].successful
        assert probe.set_parameters({'linear.x.max_acceleration': 0.2})[0].successful
        # the commanded wheel speeds ramp: at 0.2 m/s^2 a 0.5 m/s command takes 2.5 s
        pub = probe.publisher('/cmd_vel', Twist)
        cmd = Twist()
        cmd.linear.x = 0.5

        def stamped():
            """(sim time s, body speed m/s) of every odom message received so far."""
            return [(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                     m.twist.twist.linear.x) for m in probe.messages('/odom')]
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            pub.publish(cmd)
            time.sleep(0.02)
            moving = [(t, v) for t, v in stamped() if v > 0.005]
            if moving and moving[-1][0] - moving[0][0] > 1.5:
                break
        # Judged on every odom message the probe got, by its stamp, from the first
        # one that moves, so neither polling nor discovery delay changes what is
        # measured (the one before it must be one publish period earlier: the start
        # of the ramp was received, not skipped).  The ramp
        # limits the wheels' rim speed, 0.2 m/s^2 from when the command arrived; on
        # flat ground a driven body trails its rims, so its speed stays under the
        # ramp (0.05 m/s of margin for the few steps before it moves 5 mm/s).  An
        # unramped 0.5 m/s step passes 0.3 m/s within a few tenths of a second.
        samples = stamped()
        start = next(t for t, v in samples if v > 0.005)
        before = [t for t, v in samples if t < start]
        assert before and start - before[-1] < 1.5 / PUBLISH_RATE, (before[-3:], start)
        window = [(t - start, v) for t, v in samples if start <= t <= start + 1.5]
        assert window[-1][0] > 1.0, window[-5:]
        over = [(t, v) for t, v in window if v > 0.2 * t + 0.05]
        assert not over, over[:5]                       # ramped, not stepped to 0.5
        assert window[-1][1] > 0.15, window[-5:]        # ... and it did accelerate
    finally:
        gen.close()


@pytest.mark.slow
def test_sigint_with_sim_time_always_exits_0_with_a_complete_bag(tmp_path, ros_env):
    """20 Ctrl-C stops of a recording node with use_sim_time:=true, at varied moments."""
    from rosbags.highlevel import AnyReader
    rng = random.Random(11)
    failures = []
    for k in range(20):
        bags = tmp_path / f'run{k}'
        proc = NodeProcess({'terrain': 'flat', 'use_sim_time': True, 'record': True,
                            'record_dir': str(bags)}, env=ros_env,
                           log=tmp_path / f'node{k}.log').start()
        probe = Probe(f'sigint_probe_{k}')
        try:
            wait_ready(probe, proc, timeout=300)      # start-up is slow on a loaded machine
            time.sleep(rng.uniform(0.0, 0.6))
        finally:
            probe.close()
            code = proc.stop()
        out = proc.output()
        found = sorted(Path(bags).glob('terrasim_*'))
        if code != 0 or len(found) != 1 or not (found[0] / 'metadata.yaml').is_file():
            failures.append((k, code, out[-1500:]))
            continue
        with AnyReader([found[0]]) as reader:
            topics = {c.topic for c in reader.connections}
            n = sum(1 for _ in reader.messages())
        assert {'/clock', '/odom', '/robot_description'} <= topics and n > 0
    assert not failures, failures
