"""Recording by the node: complete after SIGINT/SIGTERM, readable up to about the last second after SIGKILL.

Bags are read back with two independent readers: ``rosbags`` (its own
rosbag2 reader and CDR deserializer) and ``mcap`` (low-level records).
"""
import signal
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from geometry_msgs.msg import Twist  # noqa: E402

from terrasim_ros.node_harness import NodeProcess, Probe, wait_ready  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _clock(probe):
    c = probe.last('/clock').clock
    return c.sec + 1e-9 * c.nanosec


def _run(tmp_path, env, sig, seconds=3.0):
    """Start a recording node, drive it for ``seconds`` of simulated time, stop it with ``sig``.

    cmd_vel goes out at 5 Hz once DDS has matched the publisher: the node's
    subscription keeps 10 messages, so only a stall of the node of 2 s could
    lose one (at 20 Hz, 0.5 s did).
    """
    bags = tmp_path / 'bags'
    proc = NodeProcess({'terrain': 'flat', 'record': True, 'record_dir': str(bags),
                        'real_time_factor': 1.0}, env=env, log=tmp_path / 'node.log').start()
    probe = Probe('terrasim_rec_probe')
    try:
        wait_ready(probe, proc)
        pub = probe.publisher('/cmd_vel', Twist)
        probe.wait_for(lambda: pub.get_subscription_count() > 0, 60, 'cmd_vel matched')
        msg = Twist()
        msg.linear.x = 0.2
        sent = 0
        t0 = _clock(probe)
        deadline = time.monotonic() + 60 + 10 * seconds
        while _clock(probe) < t0 + seconds:
            pub.publish(msg)
            sent += 1
            time.sleep(0.2)
            assert time.monotonic() < deadline, 'simulated time does not advance'
        time.sleep(0.2)
        t_kill = _clock(probe)
    finally:
        probe.close()
        code = proc.stop(sig)
    dirs = [p for p in bags.iterdir() if p.is_dir()]
    assert len(dirs) == 1, dirs
    return dirs[0], code, t_kill, sent, proc


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_bag_complete_after_sigint_and_sigterm(tmp_path, ros_env, sig):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    bag, code, t_kill, sent, proc = _run(tmp_path, ros_env, sig)
    assert code == 0, proc.output()[-3000:]
    assert (bag / 'metadata.yaml').is_file()
    # rosbags: metadata, topics and messages
    with AnyReader([bag]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics['/odom'] == 'nav_msgs/msg/Odometry'
        assert topics['/cmd_vel'] == 'geometry_msgs/msg/Twist'
        assert topics['/clock'] == 'rosgraph_msgs/msg/Clock'
        clocks, cmds = [], 0
        for conn, _, raw in reader.messages():
            if conn.topic == '/clock':
                m = reader.deserialize(raw, conn.msgtype)
                clocks.append(m.clock.sec + 1e-9 * m.clock.nanosec)
            elif conn.topic == '/cmd_vel':
                cmds += 1
                assert reader.deserialize(raw, conn.msgtype).linear.x == pytest.approx(0.2)
    assert np.all(np.diff(clocks) > 0)
    assert clocks[-1] >= t_kill - 0.1
    assert 0.8 * sent <= cmds <= sent, (cmds, sent)
    # mcap (seeking reader: the file has its summary and footer)
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 0
        assert sum(1 for _ in reader.iter_messages(topics=['/odom'])) > 10
        meta = {m.name: m for m in reader.iter_metadata()}
        assert 'rosbag2' in meta


def test_bag_readable_after_sigkill(tmp_path, ros_env):
    from mcap.reader import NonSeekingReader
    from rosbags.typesys import Stores, get_typestore
    bag, code, t_kill, _, _ = _run(tmp_path, ros_env, signal.SIGKILL, seconds=3.0)
    assert code == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()
    store = get_typestore(Stores.ROS2_JAZZY)
    clocks = []
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        reader = NonSeekingReader(f)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if channel.topic == '/clock':
                    m = store.deserialize_cdr(message.data, schema.name)
                    clocks.append(m.clock.sec + 1e-9 * m.clock.nanosec)
        except Exception:  # noqa: BLE001 - the killed writer's partial last record
            pass
    assert clocks, 'nothing readable'
    assert np.all(np.diff(clocks) > 0)
    # all but about the last second: the flush period is 0.5 s of wall time; in
    # simulated time add what a node behind its schedule steps at once to catch
    # up (up to MAX_LAG s) after a stall under load.
    # log_time_order=False: the default sorts, reading everything before yielding
    from terrasim_ros.node import MAX_LAG
    assert clocks[-1] >= t_kill - 1.2 - MAX_LAG, (clocks[-1], t_kill)
