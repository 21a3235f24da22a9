"""TF as a consumer meets it: a headless bag read with rosbags, the transforms composed here.

No tf2 and none of terrasim_ros's rotation helpers: this file composes the
recorded /tf and /tf_static transforms with its own quaternion algebra, walks
each wheel link up to ``odom`` through the recorded parent frames, and checks
the result against Pinocchio's forward kinematics of the URDF (an independent
implementation) at the recorded base pose (/odom) and joint positions
(/joint_states) of the same instant.  It also checks that TFMessage's type
hash is the one rosbags' Jazzy typestore knows (a real Jazzy install's).
"""
import textwrap
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')
tf2_msgs = pytest.importorskip('tf2_msgs.msg', reason='tf2_msgs not built: run make install')
pin = pytest.importorskip('pinocchio')

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from terrasim_ros import headless, msgdefs  # noqa: E402
from terrasim_ros.core.rover import load_rover  # noqa: E402
from terrasim_ros.core.scenario import load_scenario  # noqa: E402


def test_tfmessage_type_hash_matches_rosbags_jazzy_typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    expected = store.hash_rihs01('tf2_msgs/msg/TFMessage')
    assert msgdefs.type_hash('tf2_msgs/msg/TFMessage') == expected
    # and the definitions rosbags derives from the built package's text agree
    assert expected.startswith('RIHS01_') and len(expected) == 7 + 64


# ----------------------------------------------------------------------------- quaternions

def qmul(a, b):
    """Hamilton product of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


def qrot(q, v):
    """Rotate v by the unit quaternion q: q v q*."""
    qv = np.array([v[0], v[1], v[2], 0.0])
    conj = np.array([-q[0], -q[1], -q[2], q[3]])
    return qmul(qmul(q, qv), conj)[:3]


def compose(parent_to_mid, mid_to_child):
    """(p, q) of child in parent from (p, q) of mid in parent and of child in mid."""
    (p1, q1), (p2, q2) = parent_to_mid, mid_to_child
    return p1 + qrot(q1, p2), qmul(q1, q2)


def pose_of(tf):
    t, r = tf.transform.translation, tf.transform.rotation
    return np.array([t.x, t.y, t.z]), np.array([r.x, r.y, r.z, r.w])


def lookup(edges, target, child):
    """Pose of ``child`` in ``target`` by walking child -> parent edges."""
    pose = (np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
    frame = child
    for _ in range(50):
        if frame == target:
            return pose
        parent, local = edges[frame]
        pose = compose(local, pose)
        frame = parent
    raise AssertionError(f'no path from {child} to {target}')


# ----------------------------------------------------------------------------- the bag

def read(bag):
    out = defaultdict(list)
    with AnyReader([Path(bag)]) as reader:
        for conn, t, raw in reader.messages():
            out[conn.topic].append((t, reader.deserialize(raw, conn.msgtype)))
    return out


SCENARIO = """
name: tf_check
rover: {rover}
soil: toyoura_flat
terrain: 'random:3'
initial_pose: {{x: 0.0, y: 0.0, yaw: 0.4}}
duration: 0.6
publish_rate: 25
inputs:
  schedule:
    - wheel_speeds: 2.0
{steering}
"""


@pytest.fixture(scope='module', params=['el_dorado_ii', 'rocker_bogie_6w'])
def recorded(request, tmp_path_factory):
    rover = request.param
    model = load_rover(rover)
    steering = ''
    if model.steering:
        angles = ', '.join(f'{0.3 * (-1) ** k:.1f}' for k in range(len(model.steering)))
        steering = f'      steering: [{angles}]'
    tmp = tmp_path_factory.mktemp('tf')
    spec = tmp / 'scenario.yaml'
    spec.write_text(textwrap.dedent(SCENARIO.format(rover=rover, steering=steering)))
    result = headless.run_scenario(load_scenario(str(spec)), tmp / 'bag', progress=False,
                                   plots=False)
    return model, read(result.out_dir)


def test_wheel_links_from_recorded_tf_match_the_urdf(recorded):
    model, bag = recorded
    pm = pin.buildModelFromXML(model.urdf_xml, pin.JointModelFreeFlyer())
    pd = pm.createData()
    static = bag['/tf_static']
    assert len(static) >= 1
    static_edges = {tf.child_frame_id: (tf.header.frame_id, pose_of(tf))
                    for tf in static[0][1].transforms}
    odom = dict(bag['/odom'])
    joints = dict(bag['/joint_states'])
    assert len(bag['/tf']) >= 10
    moved = []
    for t, msg in bag['/tf']:
        edges = dict(static_edges)
        edges.update({tf.child_frame_id: (tf.header.frame_id, pose_of(tf))
                      for tf in msg.transforms})
        stamps = {tf.header.stamp.sec * 10**9 + tf.header.stamp.nanosec for tf in msg.transforms}
        assert stamps == {t}
        # Pinocchio at the recorded base pose and joint positions.
        o, js = odom[t], joints[t]
        q = pin.neutral(pm)
        p, r = o.pose.pose.position, o.pose.pose.orientation
        q[:7] = [p.x, p.y, p.z, r.x, r.y, r.z, r.w]
        for name, value in zip(js.name, js.position):
            j = pm.joints[pm.getJointId(name)]
            if j.nq == 2:
                q[j.idx_q:j.idx_q + 2] = [np.cos(value), np.sin(value)]
            else:
                q[j.idx_q] = value
        pin.forwardKinematics(pm, pd, q)
        pin.updateFramePlacements(pm, pd)
        links = [f.name for f in pm.frames if f.type == pin.FrameType.BODY]
        assert set(links) >= set(model.link_names) and len(links) > len(model.wheels)
        for link in links:
            pos, quat = lookup(edges, 'odom', link)
            ref = pd.oMf[pm.getFrameId(link)]
            assert np.allclose(pos, ref.translation, atol=1e-9), (link, pos, ref.translation)
            rot_ref = pin.Quaternion(ref.rotation).coeffs()     # x, y, z, w
            assert abs(abs(np.dot(quat, rot_ref)) - 1.0) < 1e-9, link
        moved.append([js.position[js.name.index(j)] for j in model.joint_names])
        # The contact frames: one wheel radius below the wheel centre along
        # the contact frame's z axis (the terrain normal).  They are the
        # frames of the last step's forces (one engine step, 5 ms, before the
        # joint positions: the wheel moves ~1 mm in it), hence 2 mm / 0.03 rad.
        for k, wheel in enumerate(model.wheels):
            centre, _ = lookup(edges, 'odom', wheel.link)
            contact, cq = lookup(edges, 'odom', f'{wheel.name}_contact')
            z = qrot(cq, [0.0, 0.0, 1.0])
            offset = centre - contact
            assert np.linalg.norm(offset) == pytest.approx(wheel.radius, abs=2e-3)
            assert np.allclose(offset / np.linalg.norm(offset), z, atol=3e-2)
    # The joints did move (the check above is not of a rover at q = 0).
    assert np.ptp(np.array(moved), axis=0).max() > 0.1



def test_headless_bag_records_the_sensors(recorded):
    model, bag = recorded
    imu = [m for _, m in bag['/imu']]
    odo = [m for _, m in bag['/wheel_odom']]
    assert len(imu) >= 10 and len(odo) >= 10
    assert imu[-1].header.frame_id == 'base_link' and imu[-1].orientation_covariance[0] == -1.0
    # driving on rough ground: the accelerometer still reads about 1 g
    g = np.linalg.norm([[m.linear_acceleration.x, m.linear_acceleration.y,
                         m.linear_acceleration.z] for m in imu], axis=1)
    assert 5.0 < float(np.median(g)) < 15.0
    assert odo[-1].header.frame_id == 'odom' and odo[-1].child_frame_id == 'base_link'
    # dead-reckoning uncertainty grows with travel
    assert odo[-1].pose.covariance[0] > odo[0].pose.covariance[0] >= 0.0
    assert odo[-1].pose.covariance[14] == pytest.approx(1e6)        # z unobserved
