"""What a ROS 2 user expects of the node, across processes: TF, arrays that hold,
the cmd_vel type-mismatch warning (integer parameters and Ctrl-C: test_node_sigint.py).

Tests wait in simulated time; none asserts on wall-clock durations.
"""
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from geometry_msgs.msg import TwistStamped  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from test_node import LATCHED, WHEELS, odom_after, start_node, t_of  # noqa: E402

pytestmark = pytest.mark.ros

try:
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - make install builds it
    TFMessage = None
needs_tf = pytest.mark.skipif(TFMessage is None, reason='tf2_msgs not built: run make install')


@pytest.fixture(scope='module')
def sim(tmp_path_factory, ros_env):
    gen = start_node(tmp_path_factory, ros_env)
    proc, probe = next(gen)
    if TFMessage is not None:
        probe.subscribe('/tf', TFMessage)
        probe.subscribe('/tf_static', TFMessage, LATCHED)
    yield proc, probe
    gen.close()


@needs_tf
def test_tf_consumer_gets_odom_base_link_and_wheel_links(sim):
    _, probe = sim
    probe.wait_messages('/tf', 5, 60)          # subscribed after start-up: discovery first
    probe.wait_messages('/tf_static', 1, 60)
    msg = probe.last('/tf')
    parent = {tf.child_frame_id: tf.header.frame_id for tf in msg.transforms}
    parent.update({tf.child_frame_id: tf.header.frame_id
                   for tf in probe.last('/tf_static').transforms})
    assert parent['base_link'] == 'odom'
    assert parent['payload_link'] == 'base_link'            # fixed joint, /tf_static
    for k in (1, 2, 3, 4):
        chain, frame = [], f'wheel_{k}_link'
        while frame in parent:
            chain.append(frame)
            frame = parent[frame]
        assert frame == 'odom' and chain[-1] == 'base_link', chain
        assert parent[f'wheel_{k}_contact'] == 'odom'
    stamps = {(tf.header.stamp.sec, tf.header.stamp.nanosec) for tf in msg.transforms}
    assert len(stamps) == 1                                 # one instant per message


@needs_tf
def test_tf_type_hash_seen_by_a_subscriber_is_jazzys(sim):
    from rosbags.typesys import Stores, get_typestore
    _, probe = sim
    expected = get_typestore(Stores.ROS2_JAZZY).hash_rihs01('tf2_msgs/msg/TFMessage')
    # The endpoint and the name of the node it belongs to are discovered apart (the
    # name comes with ros_discovery_info, seconds later under load): wait for both.
    def ours():
        return [i for i in probe.node.get_publishers_info_by_topic('/tf')
                if i.node_name == 'terrasim']
    probe.wait_for(ours, 60, "terrasim's /tf publisher")
    assert str(ours()[0].topic_type_hash) == expected


def test_wheel_array_holds_like_forward_command_controller(sim):
    """One message (``ros2 topic pub --once``), then nothing: the wheels keep turning."""
    _, probe = sim
    pub = probe.publisher('/wheel_velocity_controller/commands', Float64MultiArray)
    probe.wait_for(lambda: pub.get_subscription_count() > 0, 60, 'subscriber matched')
    pub.publish(Float64MultiArray(data=[2.0] * 4))
    probe.wait_for(lambda: all(abs(v - 2.0) < 0.5 for v in _wheel_speeds(probe)), 60,
                   'wheels at 2 rad/s')
    t_reached = t_of(probe.last('/joint_states').header.stamp)
    odom_after(probe, t_reached + 2.0, '/joint_states')     # 4 x cmd_timeout later (by stamp)
    assert _wheel_speeds(probe) == pytest.approx([2.0] * 4, abs=0.5)


def _wheel_speeds(probe):
    js = probe.last('/joint_states')
    return [js.velocity[js.name.index(w)] for w in WHEELS]


def test_cmd_vel_type_mismatch_is_one_warning_naming_both_types(sim):
    proc, probe = sim
    pub = probe.publisher('/cmd_vel', TwistStamped)
    # the node checks the graph once a second; discovery of this new publisher
    # can take many seconds on a loaded machine: publish until it says so
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        msg = TwistStamped()
        msg.twist.linear.x = 0.2
        pub.publish(msg)
        time.sleep(0.1)
        if 'geometry_msgs/msg/TwistStamped' in proc.output():
            break
    time.sleep(2.5)                        # more checks of the graph (under load maybe fewer)
    lines = [ln for ln in proc.output().splitlines() if 'publishes geometry_msgs/msg/TwistStamped' in ln]
    assert len(lines) == 1, proc.output()[-3000:]
    assert 'subscribes geometry_msgs/msg/Twist' in lines[0]
    assert 'cmd_vel_stamped:=true' in lines[0]
    probe.node.destroy_publisher(pub)
