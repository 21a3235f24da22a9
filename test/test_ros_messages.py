"""ros_messages: Snapshot -> ROS messages, checked against independent rotations and DEM queries."""
import importlib.util
import math

import numpy as np
import pytest

pytest.importorskip('rclpy')
from scipy.spatial.transform import Rotation  # noqa: E402

from ros_snapshot_helpers import random_snapshot  # noqa: E402
from terrasim_ros import msgdefs, ros_messages as rm  # noqa: E402
from terrasim_ros.core.terrain import DEM  # noqa: E402

WHEELS = ('fl', 'fr', 'ml', 'mr', 'rl', 'rr')


def replace(snapshot, **changes):
    import dataclasses
    return dataclasses.replace(snapshot, **changes)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.mark.parametrize('seed', range(5))
def test_odometry_pose_and_body_frame_twist(seed):
    snap = random_snapshot(np.random.default_rng(seed), time=12.345678901)
    msg = rm.odometry_message(snap, odom_frame='map2', base_frame='chassis')
    assert msg.header.frame_id == 'map2' and msg.child_frame_id == 'chassis'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345678901)
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    np.testing.assert_allclose([p.x, p.y, p.z], snap.base_position, rtol=0, atol=0)
    np.testing.assert_allclose([q.x, q.y, q.z, q.w], snap.base_quaternion, atol=1e-15)
    # Independent: scipy's rotation (xyzw), inverse applied to the inertial velocities.
    rot = Rotation.from_quat(snap.base_quaternion)
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    np.testing.assert_allclose([v.x, v.y, v.z], rot.inv().apply(snap.base_linear_velocity),
                               atol=1e-12)
    np.testing.assert_allclose([w.x, w.y, w.z], rot.inv().apply(snap.base_angular_velocity),
                               atol=1e-12)
    assert not any(msg.pose.covariance) and not any(msg.twist.covariance)


def test_odometry_of_a_yawed_rover_driving_forward(rng):
    # Yaw 90 deg, moving along +y in odom: the body sees pure forward motion.
    snap = replace(random_snapshot(rng), base_quaternion=np.array(
        [0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)]),
        base_linear_velocity=np.array([0.0, 0.3, 0.0]),
        base_angular_velocity=np.array([0.0, 0.0, 0.2]))
    t = rm.odometry_message(snap).twist.twist
    np.testing.assert_allclose([t.linear.x, t.linear.y, t.linear.z], [0.3, 0, 0], atol=1e-15)
    np.testing.assert_allclose([t.angular.x, t.angular.y, t.angular.z], [0, 0, 0.2], atol=1e-15)


def test_joint_states(rng):
    snap = random_snapshot(rng, time=2.5)
    msg = rm.joint_state_message(snap)
    assert list(msg.name) == list(snap.joint_names)
    np.testing.assert_array_equal(msg.position, snap.joint_positions)
    np.testing.assert_array_equal(msg.velocity, snap.joint_velocities)
    np.testing.assert_array_equal(msg.effort, snap.joint_efforts)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (2, 500000000)


def test_wheel_wrenches_in_contact_frames(rng):
    snap = random_snapshot(rng, wheel_names=WHEELS)
    msgs = rm.wheel_wrench_messages(snap)
    assert [m.header.frame_id for m in msgs] == [f'{w}_contact' for w in WHEELS]
    for m, row in zip(msgs, snap.wheel_wrenches):
        f, t = m.wrench.force, m.wrench.torque
        assert [f.x, f.y, f.z, t.x, t.y, t.z] == row.tolist()


def test_transforms_match_independent_rotations(rng):
    snap = random_snapshot(rng, wheel_names=WHEELS)
    tfs = rm.transforms(snap, odom_frame='odom', base_frame='base_link')
    assert [(t.header.frame_id, t.child_frame_id) for t in tfs] == \
        [('odom', 'base_link')] + [('odom', f'{w}_contact') for w in WHEELS]
    base = tfs[0].transform
    np.testing.assert_allclose([base.translation.x, base.translation.y, base.translation.z],
                               snap.base_position)
    r = base.rotation
    np.testing.assert_allclose(Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix(),
                               Rotation.from_quat(snap.base_quaternion).as_matrix(), atol=1e-12)
    for i, t in enumerate(tfs[1:]):
        r, p = t.transform.rotation, t.transform.translation
        assert abs(math.sqrt(r.x**2 + r.y**2 + r.z**2 + r.w**2) - 1) < 1e-12
        # The contact frame's columns are its axes in odom: R e_k == column k.
        np.testing.assert_allclose(Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix(),
                                   snap.contact_frames[i], atol=1e-12)
        np.testing.assert_allclose([p.x, p.y, p.z], snap.contact_points[i])
    stamps = {(t.header.stamp.sec, t.header.stamp.nanosec) for t in tfs}
    assert len(stamps) == 1


def test_tf_message_only_where_tf2_msgs_is_installed(rng):
    tfs = rm.transforms(random_snapshot(rng))
    msg = rm.tf_message(tfs)
    if importlib.util.find_spec('tf2_msgs') is None:
        assert msg is None and not rm.TF_AVAILABLE
        assert all(spec.name != '/tf' for spec in rm.topic_table(WHEELS))
    else:
        assert len(msg.transforms) == len(tfs)


def test_clock_and_stamps():
    assert (rm.clock_message(0.0).clock.sec, rm.clock_message(0.0).clock.nanosec) == (0, 0)
    c = rm.clock_message(1.999999999)
    assert (c.clock.sec, c.clock.nanosec) == (1, 999999999)
    c = rm.clock_message(3.0000000004)  # rounds to the nearest ns
    assert (c.clock.sec, c.clock.nanosec) == (3, 0)
    assert rm.to_nanoseconds(1e5 + 0.5) == 100000500000000
    for bad in (-1e-9, float('nan'), float('inf')):
        with pytest.raises(rm.SnapshotError, match='time must be finite'):
            rm.to_nanoseconds(bad)


def test_topic_table_names_types_and_qos():
    table = rm.topic_table(WHEELS, include_tf=True)
    names = [s.name for s in table]
    assert len(names) == len(set(names))
    expected = {'/clock', 'odom', 'joint_states', 'robot_description', 'terrain', 'diagnostics',
                '/tf', '/tf_static', 'cmd_vel', 'wheel_velocity_controller/commands',
                'steering_position_controller/commands'}
    for w in WHEELS:
        expected |= {f'wheels/{w}/wrench', f'wheels/{w}/slip', f'wheels/{w}/skid_angle',
                     f'wheels/{w}/sinkage'}
    assert set(names) == expected
    by_name = {s.name: s for s in table}
    assert by_name['/clock'].type_name == 'rosgraph_msgs/msg/Clock'
    assert (by_name['/clock'].qos['reliability'], by_name['/clock'].qos['depth']) == \
        ('best_effort', 1)
    for latched in ('robot_description', 'terrain'):
        assert by_name[latched].qos['durability'] == 'transient_local'
        assert by_name[latched].qos['reliability'] == 'reliable'
    assert by_name['wheels/ml/skid_angle'].wheel == 'ml'
    assert by_name['cmd_vel'].type_name == 'geometry_msgs/msg/Twist'
    assert {s.direction for s in table if s.name in (
        'cmd_vel', 'wheel_velocity_controller/commands',
        'steering_position_controller/commands')} == {'in'}
    stamped = {s.name: s for s in rm.topic_table(WHEELS, cmd_vel_stamped=True)}
    assert stamped['cmd_vel'].type_name == 'geometry_msgs/msg/TwistStamped'
    assert '/tf' not in {s.name for s in rm.topic_table(WHEELS, include_tf=False)}
    assert '/tf_static' not in {s.name for s in rm.topic_table(WHEELS, include_tf=True,
                                                               link_tf=False)}
    assert by_name['/tf_static'].qos['durability'] == 'transient_local'
    # Every type has a full definition and (except tf2_msgs, maybe absent) a message class.
    for spec in table:
        if spec.type_name.startswith('tf2_msgs') and not rm.TF_AVAILABLE:
            continue
        assert msgdefs.message_definition(spec.type_name)
        assert spec.msg_class.__name__ == spec.type_name.rsplit('/', 1)[1]


@pytest.mark.parametrize('wheels', [('a', 'a'), ('a', ''), ('a/b',)])
def test_topic_table_rejects_bad_wheel_names(wheels):
    with pytest.raises(ValueError, match='wheel names'):
        rm.topic_table(wheels)


def test_snapshot_messages_cover_the_table_with_matching_types(rng):
    snap = random_snapshot(rng, wheel_names=WHEELS)
    table = {s.name: s for s in rm.topic_table(WHEELS, include_tf=False)}
    pairs = rm.snapshot_messages(snap, include_tf=False, include_commands=True)
    topics = [t for t, _ in pairs]
    assert len(topics) == len(set(topics))
    assert set(topics) == set(table) - {'robot_description', 'terrain', 'diagnostics', 'cmd_vel'}
    for topic, msg in pairs:
        assert type(msg) is table[topic].msg_class, topic
    values = dict(pairs)
    for i, w in enumerate(WHEELS):
        assert values[f'wheels/{w}/slip'].data == snap.slip[i]
        assert values[f'wheels/{w}/skid_angle'].data == snap.skid[i]
        assert values[f'wheels/{w}/sinkage'].data == snap.sinkage[i]
    assert list(values['wheel_velocity_controller/commands'].data) == \
        snap.commanded_wheel_speeds.tolist()
    assert list(values['steering_position_controller/commands'].data) == \
        snap.commanded_steering.tolist()
    without = [t for t, _ in rm.snapshot_messages(snap, include_tf=False)]
    assert 'wheel_velocity_controller/commands' not in without


@pytest.mark.parametrize('field, value, pattern', [
    ('base_position', np.array([0.0, np.nan, 0.0]), r'base_position\[1\] is not finite'),
    ('base_quaternion', np.zeros(3), r'base_quaternion has shape \(3,\), expected \(4,\)'),
    ('slip', np.zeros(3), r'slip has shape'),
    ('wheel_wrenches', np.full((4, 6), np.inf), r'wheel_wrenches\[0, 0\] is not finite'),
    ('joint_efforts', np.zeros(2), r'joint_efforts has shape'),
    ('contact_frames', np.zeros((4, 3)), r'contact_frames has shape'),
    ('time', -1.0, 'time must be finite'),
    ('commanded_steering', np.array([np.nan]), 'commanded_steering is not finite'),
])
def test_bad_snapshot_fields_are_named(rng, field, value, pattern):
    snap = replace(random_snapshot(rng), **{field: value})
    with pytest.raises(rm.SnapshotError, match=pattern):
        rm.snapshot_messages(snap, include_tf=False, include_commands=True)
        rm.transforms(snap)


def test_missing_snapshot_field_is_named():
    class Partial:
        time = 0.0
        wheel_names = ('a',)
        slip = skid = sinkage = np.zeros(1)
    with pytest.raises(rm.SnapshotError, match="no field 'base_position'"):
        rm.snapshot_messages(Partial(), include_tf=False)


def _dem(nx=9, ny=7, res=0.25, origin=(-1.0, 2.0), seed=0):
    heights = np.random.default_rng(seed).normal(size=(ny, nx)) * 0.1
    return DEM(heights=heights, origin=origin, resolution=res)


def _triangles(marker):
    pts = np.array([[p.x, p.y, p.z] for p in marker.points])
    return pts.reshape(-1, 3, 3)


def test_terrain_marker_full_resolution_lies_on_the_dem():
    dem = _dem()
    m = rm.terrain_marker(dem, frame_id='odom', max_triangles=10_000)
    assert m.type == m.TRIANGLE_LIST == 11 and m.header.frame_id == 'odom'
    tri = _triangles(m)
    assert len(tri) == 2 * 8 * 6
    assert len(m.colors) == len(m.points)
    # Every vertex is a DEM sample: its z is the DEM's height there (independent query).
    np.testing.assert_allclose(tri[..., 2], dem.height(tri[..., 0], tri[..., 1]), atol=1e-12)
    # Counter-clockwise seen from above, and the triangles tile the extent exactly.
    e1, e2 = tri[:, 1, :2] - tri[:, 0, :2], tri[:, 2, :2] - tri[:, 0, :2]
    area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    assert np.all(area > 0)
    x0, x1, y0, y1 = dem.extent
    assert math.isclose(area.sum(), (x1 - x0) * (y1 - y0), rel_tol=1e-12)
    assert m.pose.orientation.w == 1.0


@pytest.mark.parametrize('max_triangles', [2, 10, 40, 95])
def test_terrain_marker_decimation_is_bounded_and_spans_the_extent(max_triangles):
    dem = _dem()
    m = rm.terrain_marker(dem, max_triangles=max_triangles, color_by_height=False)
    tri = _triangles(m)
    assert 0 < len(tri) <= max_triangles
    assert len(m.colors) == 0
    x0, x1, y0, y1 = dem.extent
    xy = tri[..., :2].reshape(-1, 2)
    np.testing.assert_allclose([xy[:, 0].min(), xy[:, 0].max(), xy[:, 1].min(), xy[:, 1].max()],
                               [x0, x1, y0, y1])
    np.testing.assert_allclose(tri[..., 2], dem.height(tri[..., 0], tri[..., 1]), atol=1e-12)


def test_terrain_marker_colors_follow_height():
    dem = _dem(seed=3)
    m = rm.terrain_marker(dem)
    z = np.array([p.z for p in m.points])
    r = np.array([c.r for c in m.colors])
    assert r[np.argmax(z)] == r.max() and r[np.argmin(z)] == r.min()
    assert all(c.a == 1.0 for c in m.colors)


def test_terrain_marker_rejects_bad_input():
    with pytest.raises(ValueError, match='max_triangles'):
        rm.terrain_marker(_dem(), max_triangles=1)

    class Bad:
        heights = np.array([[0.0, np.nan], [0.0, 0.0]])
        origin, resolution, source = (0, 0), 1.0, 'bad.npy'
    with pytest.raises(rm.SnapshotError, match='bad.npy.*not all finite'):
        rm.terrain_marker(Bad())
    Bad.heights = np.zeros(3)
    with pytest.raises(rm.SnapshotError, match='bad.npy.*shape'):
        rm.occupancy_grid_preview(Bad())


def test_occupancy_grid_preview_layout():
    nx, ny, res = 5, 4, 0.5
    yy, xx = np.mgrid[0:ny, 0:nx]
    heights = 0.1 * xx + 1.0 * yy          # grows along rows (y) fastest
    dem = DEM(heights=heights, origin=(1.0, -2.0), resolution=res)
    g = rm.occupancy_grid_preview(dem, frame_id='odom', time_s=3.0)
    assert (g.info.width, g.info.height) == (nx, ny)
    assert math.isclose(g.info.resolution, res)
    o = g.info.origin.position
    assert (o.x, o.y) == (1.0 - res / 2, -2.0 - res / 2) == dem.cell_origin
    data = np.array(g.data, dtype=int).reshape(ny, nx)  # row-major, row 0 at the bottom
    lo, hi = heights.min(), heights.max()
    np.testing.assert_array_equal(data, np.rint((heights - lo) / (hi - lo) * 100).astype(int))
    assert data[0, 0] == 0 and data[-1, -1] == 100
    assert g.header.frame_id == 'odom' and g.header.stamp.sec == 3


def test_occupancy_grid_preview_of_flat_dem_is_zero():
    g = rm.occupancy_grid_preview(DEM(heights=np.full((3, 4), 2.0), origin=(0, 0),
                                      resolution=1.0))
    assert list(g.data) == [0] * 12


def test_input_messages():
    t = rm.twist_message(0.4, -0.1)
    assert (t.linear.x, t.angular.z) == (0.4, -0.1)
    ts = rm.twist_message(0.4, -0.1, stamped=True, time_s=1.5, frame_id='base_link')
    assert ts.header.frame_id == 'base_link' and ts.header.stamp.nanosec == 500000000
    assert ts.twist.linear.x == 0.4
    a = rm.float64_array_message([1, 2.5])
    assert list(a.data) == [1.0, 2.5] and not a.layout.dim
    assert rm.string_message('<robot/>').data == '<robot/>'


def test_add_topics_puts_the_table_into_a_bag(tmp_path):
    from terrasim_ros.rosbag import BagWriter
    table = rm.topic_table(WHEELS, include_tf=False)
    with BagWriter(tmp_path / 'b') as w:
        rm.add_topics(w, table)
        assert w.topics == {rm.resolve_topic(s.name): s.type_name for s in table}
    assert rm.resolve_topic('odom', '/r1') == '/r1/odom' and rm.resolve_topic('/clock') == '/clock'
