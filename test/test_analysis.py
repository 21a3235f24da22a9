"""terrasim analyze: offline slip equals the engine's, foreign layouts via a topic map
(sqlite3, written by rosbags), damaged bags, wrong maps, tables and report."""
import shutil
import warnings

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')
rosbags_rosbag2 = pytest.importorskip('rosbags.rosbag2')
pa_parquet = pytest.importorskip('pyarrow.parquet')

from rclpy.serialization import serialize_message  # noqa: E402

from terrasim_ros import ros_messages as rm  # noqa: E402
from terrasim_ros.analysis.analyze import analyze_bag, dem_from_marker  # noqa: E402
from terrasim_ros.analysis.reader import BagDamageWarning, typestore  # noqa: E402
from terrasim_ros.analysis.topicmap import TopicMapError  # noqa: E402
from terrasim_ros.core.engine import Simulator  # noqa: E402
from terrasim_ros.core.rover import load_rover  # noqa: E402
from terrasim_ros.core.soil import load_soil  # noqa: E402
from terrasim_ros.core.terrain import terrain_from_spec  # noqa: E402
from terrasim_ros.rosbag import BagWriter  # noqa: E402

TERRAIN = 'slope:6'
STEPS_PER_TICK = 10          # 20 Hz at dt = 5 ms
TICKS = 60                   # 3 s


@pytest.fixture(scope='module')
def sim_run(tmp_path_factory):
    """A 3 s drive (straight, then turning) across a 6 deg slope, recorded as a
    terrasim MCAP bag (small chunks), with, per recorded snapshot, the engine's
    own instantaneous slip at that state (read after the next step: the engine
    evaluates the slip of the state at the start of each step)."""
    rover = load_rover('el_dorado_ii')
    dem = terrain_from_spec(TERRAIN)
    sim = Simulator(rover, load_soil('toyoura_flat'), dem)
    sim.reset(0.0, 0.0, 0.3)
    bag = tmp_path_factory.mktemp('analysis') / 'drive'
    snaps, inst, states = [], [], []
    with BagWriter(bag, chunk_size=8192) as w:
        rm.add_topics(w, [s for s in rm.topic_table(rover.wheel_names, include_tf=False)
                          if s.name != rm.DIAGNOSTICS])
        w.write_message(rm.ROBOT_DESCRIPTION, rm.string_message(rover.urdf_xml), 0)
        for k in range(TICKS):
            cmd = (0.1, 0.0) if k < TICKS // 2 else (0.08, 0.3)
            sim.set_body_twist(*cmd)
            snap = sim.snapshot()
            t_ns = rm.to_nanoseconds(snap.time)
            w.write_message(rm.CMD_VEL, rm.twist_message(*cmd), t_ns)
            for topic, msg in rm.snapshot_messages(snap, include_tf=False):
                w.write_message(topic, msg, t_ns)
            state = sim.state
            states.append(state)
            sim.step(1)
            last = getattr(sim, '_last', None)
            if isinstance(last, dict) and 'slip_inst' in last:
                inst.append(np.array(last['slip_inst']))       # the engine's own value
            else:   # engine internals renamed: the same definition from the public core API
                inst.append(_instantaneous_slip(rover, dem, state))
            sim.step(STEPS_PER_TICK - 1)
            snaps.append(snap)
    return {'bag': bag, 'rover': rover, 'dem': dem, 'snaps': snaps, 'inst': np.array(inst),
            'states': states, 'internal': isinstance(getattr(sim, '_last', None), dict)}


def _instantaneous_slip(rover, dem, state):
    """engine.py step 3 through the public core functions (docs/analysis.md)."""
    from terrasim_ros.core import contact, dynamics, terramechanics
    from terrasim_ros.core.engine import SLIP_SPEED_EPSILON
    kin = dynamics.forward_kinematics(rover, state)
    con = contact.wheel_contacts(dem, centres=kin.wheel_centres,
                                 headings=kin.wheel_rotations[:, :, 0],
                                 radius=np.asarray(rover.wheel_radius))
    vc = np.einsum('nij,ni->nj', con.frame, kin.wheel_velocities)
    spin = np.einsum('ni,ni->n', kin.wheel_angular_velocities, kin.wheel_rotations[:, :, 1])
    return terramechanics.wheel_motion(v_contact=vc, omega=spin,
                                       radius=np.asarray(rover.wheel_shearing_radius),
                                       speed_epsilon=SLIP_SPEED_EPSILON).slip


def _analyze(path, **kw):
    return analyze_bag(path, progress=False, **kw)


def _slip(res, wheels):
    return np.stack([res.series[f'slip_{w}'] for w in wheels], axis=1)


def test_offline_slip_equals_the_engines_instantaneous_slip(sim_run, tmp_path):
    res = _analyze(sim_run['bag'], terrain=TERRAIN, out_dir=tmp_path)
    wheels = sim_run['rover'].wheel_names
    slip = _slip(res, wheels)
    assert slip.shape == sim_run['inst'].shape
    np.testing.assert_allclose(slip, sim_run['inst'], rtol=0, atol=1e-6)
    # the run is not trivial: wheels slip by different amounts while turning
    assert np.ptp(sim_run['inst'][-10:], axis=1).max() > 0.01
    # energy from recorded efforts x rates at 20 Hz vs the engine's every-step integral
    e_engine = sim_run['snaps'][-1].energy_used
    assert e_engine > 1.0
    assert res.metrics['energy'] == pytest.approx(e_engine, rel=0.1)


def test_documented_slip_definition_is_the_engines(sim_run):
    """docs/analysis.md's definition (public core functions) gives the engine's
    own instantaneous slip."""
    if not sim_run['internal']:
        pytest.skip('engine internals (Simulator._last) renamed; nothing to compare')
    ref = np.array([_instantaneous_slip(sim_run['rover'], sim_run['dem'], st)
                    for st in sim_run['states']])
    np.testing.assert_allclose(ref, sim_run['inst'], rtol=0, atol=1e-12)


def test_published_transient_slip_lags_the_instantaneous_one(sim_run):
    """The bag's wheels/<w>/slip is the engine's transient (relaxed) slip, a
    first-order lag of the instantaneous one: different in transients, close
    once the drive is steady (end of the straight segment)."""
    snaps = sim_run['snaps']
    pub = np.array([s.slip for s in snaps])
    inst = sim_run['inst']
    assert np.abs(pub[:5] - inst[:5]).max() > 1e-2
    window = slice(TICKS // 2 - 15, TICKS // 2)
    # a lag keeps the mean of a stationary signal and smooths its fluctuations;
    # the window still holds the tail of the start-up transient (a slow drift),
    # so the fluctuations are the second differences (a drift's are ~0): with the
    # first ones a lag that trails a drift looked rougher (wheel 2, 7.6e-4
    # against 6.3e-4, after the engine's active-set re-solve changed the start-up)
    np.testing.assert_allclose(pub[window].mean(axis=0), inst[window].mean(axis=0), atol=5e-3)
    assert (np.std(np.diff(pub[window], n=2, axis=0), axis=0) <
            np.std(np.diff(inst[window], n=2, axis=0), axis=0)).all()


def test_terrain_from_the_bag_marker_reproduces_the_dem():
    dem = terrain_from_spec('random:4')
    back = dem_from_marker(rm.terrain_marker(dem, max_triangles=10 ** 7))
    assert back.heights.shape == dem.heights.shape
    np.testing.assert_allclose(back.heights, dem.heights, atol=1e-12)
    np.testing.assert_allclose(back.origin, dem.origin, atol=1e-12)


# ----------------------------------------------------------------- another layout, sqlite3
SENSOR_AXES = {'drawbar_pull': '-force.y', 'side': 'force.x', 'normal': '-force.z',
               'resistance_moment': 'torque.y'}
RENAME = {'wheel_1_joint': 'fl_drive', 'wheel_2_joint': 'fr_drive', 'wheel_3_joint': 'rl_drive',
          'wheel_4_joint': 'rr_drive', 'rocker_left_joint': 'rocker_l'}


def _foreign_bag(sim_run, path, storage):
    """The same run in another robot's layout, written with rosbags' Writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    store = typestore()
    rover = sim_run['rover']
    plugin = StoragePlugin.SQLITE3 if storage == 'sqlite3' else StoragePlugin.MCAP
    with Writer(path, version=8, storage_plugin=plugin) as wr:
        c_odom = wr.add_connection('/base/odometry', 'nav_msgs/msg/Odometry', typestore=store)
        c_js = wr.add_connection('/hw/joints', 'sensor_msgs/msg/JointState', typestore=store)
        c_ft = {w: wr.add_connection(f'/ft/{i}', 'geometry_msgs/msg/WrenchStamped',
                                     typestore=store)
                for i, w in enumerate(rover.wheel_names)}
        for snap in sim_run['snaps']:
            t = rm.to_nanoseconds(snap.time)
            wr.write(c_odom, t, serialize_message(rm.odometry_message(snap)))
            js = rm.joint_state_message(snap)
            js.name = [RENAME.get(n, n) for n in js.name]
            wr.write(c_js, t, serialize_message(js))
            for w, msg in zip(rover.wheel_names, rm.wheel_wrench_messages(snap)):
                f, m = msg.wrench.force, msg.wrench.torque
                fdp, fs, fn, my = f.x, f.y, f.z, m.y
                r = float(rover.wheel_radius[0])
                mr = r * fdp - my
                # a sensor mounted with x = side, y = backward, z = down; torque.y = M_R
                f.x, f.y, f.z = fs, -fdp, -fn
                m.y = mr
                wr.write(c_ft[w], t, serialize_message(msg))
    return path


def _map(tmp_path, **changes):
    data = {'rover': 'el_dorado_ii', 'odom': '/base/odometry', 'joint_states': '/hw/joints',
            'terrain': TERRAIN, 'joints': dict(RENAME),
            'wheels': {w: {'wrench': f'/ft/{i}', 'axes': dict(SENSOR_AXES)}
                       for i, w in enumerate(('wheel_1', 'wheel_2', 'wheel_3', 'wheel_4'))}}
    for k, v in changes.items():
        data[k] = v
    p = tmp_path / 'topics.yaml'
    p.write_text(yaml.safe_dump(data), encoding='utf-8')
    return p


def test_another_layout_with_topic_map_and_sqlite3(sim_run, tmp_path):
    bag = _foreign_bag(sim_run, tmp_path / 'foreign', 'sqlite3')
    assert list(bag.glob('*.db3'))
    res = _analyze(bag, topic_map=_map(tmp_path))
    wheels = sim_run['rover'].wheel_names
    np.testing.assert_allclose(_slip(res, wheels), sim_run['inst'], rtol=0, atol=1e-6)
    snaps = sim_run['snaps']
    for key, attr in (('fdp', 'drawbar_pull'), ('fn', 'normal_forces'),
                      ('mr', 'resistance_moment'), ('fs', 'side_force')):
        got = np.stack([res.series[f'{key}_{w}'] for w in wheels], axis=1)
        want = np.array([getattr(s, attr) for s in snaps])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, err_msg=key)


def test_wrong_maps_name_the_topic_or_joint(sim_run, tmp_path):
    bag = _foreign_bag(sim_run, tmp_path / 'foreign', 'mcap')
    with pytest.raises(TopicMapError, match='/base/odom_typo'):
        _analyze(bag, topic_map=_map(tmp_path, odom='/base/odom_typo'))
    with pytest.raises(TopicMapError, match='/ft/0 has type .*JointState'):
        _analyze(bag, topic_map=_map(tmp_path, joint_states='/ft/0'))
    bad = dict(RENAME, wheel_3_joint='rl_wheel_typo')
    with pytest.raises(TopicMapError, match='rl_wheel_typo'):
        _analyze(bag, topic_map=_map(tmp_path, joints=bad))
    # without the rename, the rover's own joint names are not in the bag
    with pytest.raises(TopicMapError, match='wheel_1_joint|rocker_left_joint'):
        _analyze(bag, topic_map=_map(tmp_path, joints={}))
    with pytest.raises(TopicMapError, match='wheel_9'):
        _analyze(bag, topic_map=_map(tmp_path, wheels={'wheel_9': {'wrench': '/ft/0'}}))
    with pytest.raises(TopicMapError, match='/ft/7'):
        _analyze(bag, topic_map=_map(tmp_path, wheels={'wheel_1': {'wrench': '/ft/7'}}))
    with pytest.raises(TopicMapError, match="force.q"):
        _analyze(bag, topic_map=_map(tmp_path, wheels={'wheel_1': {
            'wrench': '/ft/0', 'axes': {'normal': 'force.q'}}}))


# ----------------------------------------------------------------- damaged bags
def test_killed_mcap_bag_is_read_up_to_the_damage_with_one_warning(sim_run, tmp_path):
    src = sim_run['bag']
    full = _analyze(src, terrain=TERRAIN)
    dst = tmp_path / 'killed'
    dst.mkdir()
    data = (src / f'{src.name}_0.mcap').read_bytes()
    # a recorder killed mid-run: no metadata.yaml, no summary/footer, a torn last chunk
    (dst / 'killed_0.mcap').write_bytes(data[:int(len(data) * 0.6)])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        part = _analyze(dst, terrain=TERRAIN, rover='el_dorado_ii')
    damage = [w for w in caught if issubclass(w.category, BagDamageWarning)]
    assert len(damage) == 1, [str(w.message) for w in caught]
    assert 'killed' in str(damage[0].message)
    n = part.metrics['samples']
    assert 0 < n < full.metrics['samples']
    wheels = sim_run['rover'].wheel_names
    np.testing.assert_allclose(_slip(part, wheels), _slip(full, wheels)[:n], atol=1e-12)
    assert part.metrics['damaged']


def test_sqlite3_bag_without_metadata_and_torn_file(sim_run, tmp_path):
    bag = _foreign_bag(sim_run, tmp_path / 'crashed', 'sqlite3')
    (bag / 'metadata.yaml').unlink()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        res = _analyze(bag, topic_map=_map(tmp_path))
    assert sum(issubclass(w.category, BagDamageWarning) for w in caught) == 1
    assert res.metrics['samples'] == TICKS
    # a torn database file: read what sqlite can, one warning, no crash
    db = next(bag.glob('*.db3'))
    raw = db.read_bytes()
    torn = tmp_path / 'torn'
    torn.mkdir()
    (torn / db.name).write_bytes(raw[:len(raw) // 2])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        try:
            res = _analyze(torn, topic_map=_map(tmp_path))
            assert res.metrics['samples'] <= TICKS
        except ValueError as exc:        # nothing readable: a clear error naming the bag
            assert 'torn' in str(exc)
    assert sum(issubclass(w.category, BagDamageWarning) for w in caught) <= 1


# ----------------------------------------------------------------- CLI, tables, overlay
def test_cli_writes_report_and_matching_tables(sim_run, tmp_path):
    from terrasim_ros.cli import main
    other = tmp_path / 'copy'
    shutil.copytree(sim_run['bag'], other)
    out = tmp_path / 'out'
    assert main(['analyze', str(sim_run['bag']), str(other), '--out', str(out),
                 '--terrain', TERRAIN, '--no-progress']) == 0
    html = (out / 'report.html').read_text()
    assert html.count('data:image/png;base64,') >= 6
    assert 'drive' in html and 'copy' in html
    import csv
    with open(out / 'drive' / 'samples.csv') as f:
        rows = list(csv.DictReader(f))
    table = pa_parquet.read_table(out / 'drive' / 'samples.parquet')
    assert table.num_rows == len(rows) == TICKS
    assert table.column_names == list(rows[0])
    np.testing.assert_array_equal(table.column('slip_wheel_2').to_numpy(),
                                  [float(r['slip_wheel_2']) for r in rows])
    summary = pa_parquet.read_table(out / 'summary.parquet')
    assert summary.num_rows == 8           # 2 bags x 4 wheels
    assert main(['analyze', str(tmp_path / 'nothing'), '--out', str(out)]) == 1


def test_stuck_interval_is_found(tmp_path):
    """A constructed bag: at rest 1 s, wheels spinning at 3 rad/s with the body
    still for 2 s (immobilised), then rolling at the wheel speed for 1 s."""
    from types import SimpleNamespace
    rover = load_rover('el_dorado_ii')
    names = rover.joint_names
    wheel_idx = [names.index(w.joint) for w in rover.wheels]
    bag = tmp_path / 'stuck'
    r_s = float(rover.wheel_shearing_radius[0])
    x = 0.0
    with BagWriter(bag) as w:
        rm.add_topics(w, rm.topic_table(rover.wheel_names, include_tf=False))
        for k in range(201):
            t = 0.02 * k
            spin = 0.0 if t < 1.0 else 3.0
            v = r_s * spin if t >= 3.0 else 0.0
            x += 0.02 * v
            qd = np.zeros(len(names))
            qd[wheel_idx] = spin
            snap = SimpleNamespace(
                time=t, base_position=np.array([x, 0.0, 0.2]),
                base_quaternion=np.array([0.0, 0.0, 0.0, 1.0]),
                base_linear_velocity=np.array([v, 0.0, 0.0]), base_angular_velocity=np.zeros(3),
                joint_names=names, joint_positions=np.zeros(len(names)), joint_velocities=qd,
                joint_efforts=np.zeros(len(names)))
            t_ns = rm.to_nanoseconds(t)
            w.write_message(rm.ODOM, rm.odometry_message(snap), t_ns)
            w.write_message(rm.JOINT_STATES, rm.joint_state_message(snap), t_ns)
    res = _analyze(bag, terrain='flat', rover='el_dorado_ii')
    ivs = res.metrics['immobilised']
    assert len(ivs) == 1, ivs
    assert ivs[0]['start'] == pytest.approx(1.0) and ivs[0]['end'] == pytest.approx(2.98)
    assert ivs[0]['mean_slip'] == pytest.approx(1.0)
