"""node_serialized: the node's filled CDR templates against rclpy's serializer of the reference messages.

The reference is the ordinary path (ros_messages.snapshot_messages and
SensorSuite.messages, serialized by rclpy.serialization): on real engine
snapshots of a drive the fast path must give the same bytes, topic for topic,
tick after tick, including after a reset and on a rotated contact frame.
"""
import numpy as np
import pytest

pytest.importorskip('rclpy')
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from terrasim_ros import ros_messages as rm  # noqa: E402
from terrasim_ros.core.engine import GRAVITY, Simulator  # noqa: E402
from terrasim_ros.core.link_frames import link_tree  # noqa: E402
from terrasim_ros.core.rover import load_rover  # noqa: E402
from terrasim_ros.core.soil import load_soil  # noqa: E402
from terrasim_ros.core.spatial import matrix_to_quat, quat_to_matrix  # noqa: E402
from terrasim_ros.core.terrain import terrain_from_spec  # noqa: E402
from terrasim_ros.node_serialized import (CdrTemplate, StateSerializer, TemplateError,  # noqa: E402
                                          matrices_to_quats)
from terrasim_ros.sensor_messages import SensorSuite  # noqa: E402


def test_matrices_to_quats_is_the_core_function_bit_for_bit():
    rng = np.random.default_rng(7)
    q = rng.normal(size=(3000, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    m = quat_to_matrix(q)
    # include the non-positive-trace branches (rotations by ~pi) in a mixed batch
    m[:20] = quat_to_matrix(np.array([[1.0, 1e-3 * k, 0.0, 1e-4] for k in range(20)]) /
                            np.linalg.norm([[1.0, 1e-3 * k, 0.0, 1e-4] for k in range(20)],
                                           axis=1)[:, None])
    ref = np.array([matrix_to_quat(r) for r in m])
    got = matrices_to_quats(m)
    assert np.array_equal(got, ref)
    assert np.array_equal(matrices_to_quats(m[20:]), ref[20:])       # all-positive fast branch


def test_template_fill_is_the_filled_message():
    from nav_msgs.msg import Odometry
    msg = Odometry(child_frame_id='chassis')
    msg.header.frame_id = 'world'
    paths = [('pose', 'pose', 'position', c) for c in 'xyz'] + [('twist', 'covariance', 35)]
    tpl = CdrTemplate(msg, paths, [('header', 'stamp')])
    data = tpl.fill(np.array([1.5, -2.0, 1e-300, 7.0]), 12, 345)
    msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = 1.5, -2.0, 1e-300
    msg.twist.covariance[35] = 7.0
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    assert deserialize_message(data, Odometry) == msg
    assert len(data) == len(serialize_message(msg))


def test_template_refuses_a_field_it_cannot_locate():
    from std_msgs.msg import Float64
    with pytest.raises(AttributeError):
        CdrTemplate(Float64(), [('nope',)])
    from geometry_msgs.msg import Point32
    with pytest.raises(TemplateError):       # a float32 field: the float64 sentinel is not in the CDR
        CdrTemplate(Point32(), [('x',)])


_TYPES = {}


class _Log:
    def __init__(self):
        self.lines = []

    def warning(self, text, **_):
        self.lines.append(text)


def _messages(pairs):
    """{topic: message}, every message through rclpy's (de)serializer (CDR padding aside,
    the bytes are the content)."""
    out = {}
    for topic, msg in pairs:
        data = msg if isinstance(msg, bytes) else serialize_message(msg)
        out[topic] = deserialize_message(data, _TYPES[topic])
    return out


@pytest.mark.parametrize('rover, link_tf', [('el_dorado_ii', True), ('el_dorado_ii', False),
                                             ('rocker_bogie_6w', True)])
def test_state_serializer_gives_the_reference_bytes_on_a_drive(rover, link_tf):
    model = load_rover(rover)
    sim = Simulator(model, load_soil('toyoura_flat'), terrain_from_spec('random:0'))
    tree = link_tree(model) if link_tf and rm.TF_AVAILABLE else None
    log = _Log()
    fast = StateSerializer(odom_frame='odom', base_frame='base_link', link_tree=tree,
                           sensors=SensorSuite(model, gravity=GRAVITY), log=lambda: log)
    ref_sensors = SensorSuite(model, gravity=GRAVITY)
    sim.set_body_twist(0.3, 0.2)
    _TYPES.update({spec.name: spec.msg_class for spec in rm.topic_table(
        model.wheel_names, extra=SensorSuite(model).topics())})
    seen = set()
    for tick in range(60):
        if tick == 40:
            sim.reset(0.5, -0.2, 1.0)            # sensors restart; stamps go back
            sim.set_body_twist(-0.2, -0.4)
        sim.step(4)
        snap = sim.snapshot()
        got = fast.messages(snap)
        ref = rm.snapshot_messages(snap, link_tree=tree) + ref_sensors.messages(snap)
        assert [t for t, _ in got] == [t for t, _ in ref]
        slow = [t for t, m in got if not isinstance(m, bytes)]
        assert not slow, (slow, log.lines)         # every topic through its template
        assert _messages(got) == _messages(ref), f'tick {tick}'
        seen.update(t for t, _ in got)
    assert {'imu', 'wheel_odom', rm.ODOM, rm.CLOCK} <= seen
    assert not log.lines


def test_state_serializer_raises_the_reference_error_on_a_non_finite_snapshot():
    import dataclasses
    model = load_rover('el_dorado_ii')
    sim = Simulator(model, load_soil('toyoura_flat'), terrain_from_spec('flat'))
    sim.step(2)
    fast = StateSerializer(odom_frame='odom', base_frame='base_link')
    fast.messages(sim.snapshot())
    slip = np.array(sim.snapshot().slip, dtype=float)
    slip[1] = np.nan
    bad = dataclasses.replace(sim.snapshot(), slip=slip)
    with pytest.raises(rm.SnapshotError, match='slip'):
        fast.messages(bad)


@pytest.mark.parametrize('rover', ['el_dorado_ii', 'rocker_bogie_6w'])
def test_link_transforms_are_the_core_function_bit_for_bit(rover):
    import dataclasses
    tree = link_tree(load_rover(rover))
    rng = np.random.default_rng(3)
    # and the same tree with oblique axes (the shipped rovers' are along y: many exact zeros)
    axes = rng.normal(size=(len(tree.joints), 3))
    oblique = dataclasses.replace(tree, axis=axes / np.linalg.norm(axes, axis=1)[:, None])
    for t in (tree, oblique):
        _check_link_transforms(t, rng)


def _check_link_transforms(tree, rng):
    from terrasim_ros.core.link_frames import movable_transforms
    from terrasim_ros.node_serialized import LinkTransforms
    fast = LinkTransforms(tree)
    for q in list(rng.uniform(-7.0, 7.0, size=(200, len(tree.joints)))) + \
            [np.zeros(len(tree.joints)), np.full(len(tree.joints), np.pi)]:
        rot, xyz = movable_transforms(tree, q)
        got_rot, got_xyz = fast(q)
        assert np.array_equal(got_rot, rot) and np.array_equal(got_xyz, xyz)
