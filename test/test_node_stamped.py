"""A node with cmd_vel_stamped:=true, a non-zero initial_pose and reordered wheel_joints.

Its own module: one simulator per DDS domain at a time.
"""
import math

import pytest

rclpy = pytest.importorskip('rclpy')

from test_node import WHEELS, drive, odom_after, reset, start_node, yaw_of  # noqa: E402

pytestmark = pytest.mark.ros


def test_stamped_cmd_vel_initial_pose_and_wheel_order(tmp_path_factory, ros_env):
    from geometry_msgs.msg import TwistStamped
    pose = [1.0, 0.5, 0.3]
    order = list(reversed(WHEELS))
    # cmd_timeout 3 s: a stall of this process during the cmd_vel drive must not
    # time it out (the timeout itself: test_node_dynamics)
    gen = start_node(tmp_path_factory, ros_env, cmd_vel_stamped=True, initial_pose=pose,
                     wheel_joints=order, cmd_timeout=3.0)
    _, probe = next(gen)
    try:
        odom = probe.wait_messages('/odom', 1, 60)[-1]
        p = odom.pose.pose
        assert (p.position.x, p.position.y) == pytest.approx(pose[:2], abs=0.02)
        assert yaw_of(p.orientation) == pytest.approx(pose[2], abs=0.02)
        pub = probe.publisher('/cmd_vel', TwistStamped)
        msg = TwistStamped()
        msg.header.frame_id = 'base_link'
        msg.twist.linear.x = 0.25
        drive(probe, pub, msg, 1.5)
        p1 = probe.last('/odom').pose.pose.position
        moved = math.hypot(p1.x - pose[0], p1.y - pose[1])
        heading = math.atan2(p1.y - pose[1], p1.x - pose[0])
        assert moved > 0.1
        assert heading == pytest.approx(pose[2], abs=0.15)      # along the initial yaw
        p2 = odom_after(probe, reset(probe)).pose.pose.position
        assert (p2.x, p2.y) == pytest.approx(pose[:2], abs=0.02)
        # wheel commands are read in wheel_joints order (here wheel_4 ... wheel_1)
        from std_msgs.msg import Float64MultiArray
        wheels = probe.publisher('/wheel_velocity_controller/commands', Float64MultiArray)
        drive(probe, wheels, Float64MultiArray(data=[1.0, 2.0, 3.0, 4.0]), 1.5)
        js = probe.last('/joint_states')
        for name, target in zip(order, [1.0, 2.0, 3.0, 4.0]):
            assert js.velocity[js.name.index(name)] == pytest.approx(target, abs=0.8), name
    finally:
        gen.close()
