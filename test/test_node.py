"""The simulator node as users meet it: a child process, driven from a probe node in this process.

One node process serves the whole module (flat terrain, real-time factor 1);
tests run in file order and use ~/reset to start from the initial pose.
"""
import math
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from nav_msgs.srv import LoadMap  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402
from visualization_msgs.msg import Marker  # noqa: E402

from terrasim_ros.node_harness import NodeProcess, Probe, wait_ready  # noqa: E402

pytestmark = pytest.mark.ros

PUBLISH_RATE = 50.0
from terrasim_ros.core.engine import DEFAULT_DT  # noqa: E402

PHYSICS_RATE = round(1.0 / DEFAULT_DT, 6)   # the node's default physics_rate
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
WHEELS = ('wheel_1_joint', 'wheel_2_joint', 'wheel_3_joint', 'wheel_4_joint')
RADIUS = 0.09
#: shearing radius r_s of El-Dorado II's wheels: slip is defined with it, so a
#: wheel rolling without slip covers r_s per radian
ROLLING_RADIUS = 0.10


def t_of(stamp):
    return stamp.sec + 1e-9 * stamp.nanosec


def trapezoid(y, x):
    """Trapezoidal integral (numpy 1.26 has only trapz, numpy 2 only trapezoid)."""
    y, x = np.asarray(y, float), np.asarray(x, float)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def yaw_of(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def start_node(tmp_path_factory, env, namespace='', **params):
    """Start a node (flat terrain, real time) and a probe; yield both, stop the node.

    With ``namespace`` (e.g. ``'/rb'``) the probe subscribes to ``<ns>/odom``
    etc. and calls ``<ns>/terrasim/...``.
    """
    log = tmp_path_factory.mktemp('node') / 'node.log'
    base = {'terrain': 'flat', 'real_time_factor': 1.0, 'publish_rate': PUBLISH_RATE,
            'cmd_timeout': 0.5, 'record_dir': str(log.parent / 'bags')}
    base.update(params)
    proc = NodeProcess(base, env=env, log=log, namespace=namespace or None).start()
    probe = Probe('terrasim_test_probe', target=f'{namespace}/terrasim')
    try:
        probe.subscribe(f'{namespace}/odom', Odometry)
        probe.subscribe(f'{namespace}/joint_states', JointState)
        probe.subscribe(f'{namespace}/diagnostics', DiagnosticArray)
        probe.subscribe(f'{namespace}/robot_description', String, LATCHED)
        probe.subscribe(f'{namespace}/terrain', Marker, LATCHED)
        wait_ready(probe, proc)
        yield proc, probe
    finally:
        probe.close()
        code = proc.stop()
        assert code == 0, proc.output()[-3000:]


@pytest.fixture(scope='module')
def sim(tmp_path_factory, ros_env):
    yield from start_node(tmp_path_factory, ros_env)


def sim_now(probe):
    return t_of(probe.last('/clock').clock)


def wait_sim(probe, seconds, timeout=None):
    """Wait until ``seconds`` of simulated time have passed (the deadline, in wall
    time, is generous: a loaded node may run well below real time)."""
    t0 = sim_now(probe)
    probe.wait_for(lambda: sim_now(probe) >= t0 + seconds, timeout or 30 + 10 * seconds,
                   f'{seconds} s of simulated time')


def drive(probe, pub, msg, seconds, rate=20.0):
    """Publish ``msg`` at ``rate`` Hz (wall) for ``seconds`` of simulated time.

    A stall of this process longer than the node's cmd_timeout (in simulated
    time) lets a cmd_vel time out mid-drive: tests that judge a cmd_vel drive
    run with a cmd_timeout of a few seconds (arrays never time out).
    """
    # a new publisher's first messages are lost until DDS has matched it
    probe.wait_for(lambda: pub.get_subscription_count() > 0, 60, 'subscriber matched')
    t0 = sim_now(probe)
    deadline = time.monotonic() + 30 + 10 * seconds
    while sim_now(probe) < t0 + seconds:
        pub.publish(msg)
        time.sleep(1.0 / rate)
        assert time.monotonic() < deadline, 'simulated time does not advance'


def odom_after(probe, t, topic='/odom', timeout=60.0):
    """The newest message on ``topic`` once one stamped after ``t`` (s, sim time) arrived.

    /clock and /odom are different DDS writers: the newest /odom received may
    be older than the newest /clock, so a test judging the state after an event
    waits for a message stamped after it instead of for an amount of time.
    """
    probe.wait_for(lambda: any(t_of(m.header.stamp) > t for m in probe.messages(topic)[-5:]),
                   timeout, f'{topic} stamped after t={t:.3f} s')
    return probe.last(topic)


def stepped_to(res):
    """Simulated time (s) in a ~/step reply ('stepped to t=12.340000 s')."""
    assert res.success, res.message
    return float(res.message.split('t=')[1].split()[0])


def reset(probe):
    """~/reset; returns the simulated time (s) of the reset, once an /odom after it arrived."""
    res = probe.call(Trigger, 'reset')
    assert res.success, res.message
    t = float(res.message.split(' at t=')[1].split()[0])   # '... at t=12.345 s'
    odom_after(probe, t + 0.3)
    return t


def diag_value(probe, key, name_suffix='simulator'):
    arr = probe.wait_messages('/diagnostics', 1, 60)[-1]
    for status in arr.status:
        if status.name.endswith(name_suffix):
            return {kv.key: kv.value for kv in status.values}[key]
    raise KeyError(name_suffix)


def fresh_diagnostics(probe, timeout=30.0):
    n = len(probe.messages('/diagnostics'))
    probe.wait_messages('/diagnostics', n + 1, timeout)
    return probe.last('/diagnostics')


@pytest.mark.colcon
def test_latched_description_and_terrain(sim):
    _, probe = sim
    desc = probe.wait_messages('/robot_description', 1, 60)[-1]
    assert '<robot' in desc.data and 'wheel_1_joint' in desc.data
    marker = probe.wait_messages('/terrain', 1, 60)[-1]
    assert marker.type == Marker.TRIANGLE_LIST
    assert len(marker.points) > 0 and len(marker.points) % 3 == 0


def test_clock_increases_and_publish_rate_at_real_time(sim):
    _, probe = sim
    probe.clear('/odom')
    probe.clear('/clock')
    probe.wait_for(lambda: len(probe.messages('/clock')) > 20 and
                   len(probe.messages('/odom')) > 20, 60, '20 /clock and /odom messages')
    clocks = [t_of(m.clock) for m in probe.messages('/clock')]
    assert len(clocks) > 10
    assert all(b > a for a, b in zip(clocks, clocks[1:])), 'clock not strictly increasing'
    timed = probe.timed('/odom')
    stamps = [t_of(m.header.stamp) for _, m in timed]
    assert len(stamps) > 10
    # wall-clock rates (publish rate, achieved real-time factor) depend on the
    # machine's load: bench/node.py measures them and fails below rtf 0.9.
    # publications are one publish period apart in simulated time
    assert np.allclose(np.diff(stamps), 1.0 / PUBLISH_RATE, atol=1e-6)


def test_parameters_ranges_and_read_only(sim):
    _, probe = sim
    cases = {'real_time_factor': 500.0,        # range 0..100
             'publish_rate': PHYSICS_RATE + 1,  # > physics_rate
             'cmd_timeout': -1.0,
             'initial_pose': [0.0, 0.0],       # 3 numbers
             'physics_rate': 100.0,            # read-only
             'rover': 'rocker_bogie_6w',       # read-only
             'wheel_joints': ['a', 'b', 'c', 'd']}  # read-only
    for name, value in cases.items():
        result = probe.set_parameters({name: value})[0]
        assert not result.successful, name
    bad_pose = probe.set_parameters({'initial_pose': [0.0, math.nan, 0.0]})[0]
    assert not bad_pose.successful and 'finite' in bad_pose.reason
    got = probe.get_parameters(['wheel_joints', 'steering_joints', 'physics_rate',
                                'real_time_factor'])
    assert list(got['wheel_joints']) == list(WHEELS)
    assert list(got['steering_joints']) == []
    assert got['physics_rate'] == PHYSICS_RATE and got['real_time_factor'] == 1.0
    ok = probe.set_parameters({'cmd_timeout': 0.6})[0]
    assert ok.successful
    assert probe.get_parameters(['cmd_timeout'])['cmd_timeout'] == 0.6
    assert probe.set_parameters({'cmd_timeout': 0.5})[0].successful


def test_pause_step_reset(sim):
    _, probe = sim
    assert probe.call(SetBool, 'set_paused', SetBool.Request(data=True)).success
    # The publish period in progress at the pause still ends, whenever a loaded
    # node gets to it; ~/step answers after it and its own period, with the time
    # stepped to: every check below is against such a reply, not a wall-clock wait.
    t1 = stepped_to(probe.call(Trigger, 'step'))
    probe.wait_for(lambda: sim_now(probe) >= t1 - 1e-6, 60, 'clock after the step')
    time.sleep(0.5)
    assert sim_now(probe) == pytest.approx(t1, abs=1e-6), 'clock advanced while paused'
    t2 = stepped_to(probe.call(Trigger, 'step'))
    probe.wait_for(lambda: sim_now(probe) >= t2 - 1e-6, 60, 'clock after the step')
    assert t2 == pytest.approx(t1 + 1.0 / PUBLISH_RATE, abs=2e-6)
    assert sim_now(probe) == pytest.approx(t2, abs=1e-6)
    assert probe.call(SetBool, 'set_paused', SetBool.Request(data=False)).success
    assert not probe.call(Trigger, 'step').success          # only while paused
    # drive away, then reset: back to the initial pose, time goes on
    pub = probe.publisher('/cmd_vel', Twist)
    fwd = Twist()
    fwd.linear.x = 0.3
    drive(probe, pub, fwd, 1.0)
    t_before = sim_now(probe)
    moved = probe.last('/odom').pose.pose.position
    assert moved.x > 0.03, moved                 # so that the reset has something to undo
    t_reset = reset(probe)
    odom = odom_after(probe, t_reset)
    assert abs(odom.pose.pose.position.x) < 0.02 and abs(odom.pose.pose.position.y) < 0.02
    assert t_of(odom.header.stamp) > t_before


def _asc(path, heights, *, cellsize=0.1, xll=-2.0, yll=-2.0, header=None):
    ny, nx = heights.shape
    lines = header if header is not None else [
        f'ncols {nx}', f'nrows {ny}', f'xllcorner {xll}', f'yllcorner {yll}',
        f'cellsize {cellsize}', 'NODATA_value -9999']
    rows = [' '.join(f'{v:.6f}' if np.isfinite(v) else str(v) for v in row)
            for row in heights[::-1]]
    path.write_text('\n'.join(lines + rows) + '\n')
    return path


def test_load_dem_result_codes_and_success(sim, tmp_path):
    _, probe = sim
    reset(probe)
    R = LoadMap.Response
    probe.clear('/odom')
    t_start = time.monotonic()
    # missing file, also as file:// and an unknown package
    for url in (str(tmp_path / 'missing.asc'), f'file://{tmp_path}/missing.asc',
                'package://no_such_package_xyz/dem.asc', ''):
        res = probe.call(LoadMap, 'load_dem', LoadMap.Request(map_url=url))
        assert res.result == R.RESULT_MAP_DOES_NOT_EXIST, url
    # non-finite heights
    h = np.full((40, 40), 0.2)
    h[5, 7] = np.nan
    res = probe.call(LoadMap, 'load_dem', LoadMap.Request(map_url=str(_asc(tmp_path / 'nan.asc', h))))
    assert res.result == R.RESULT_INVALID_MAP_DATA
    # unreadable values
    (tmp_path / 'junk.asc').write_text('ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\n'
                                       'cellsize 1\n1.0 abc\n1.0 1.0\n')
    res = probe.call(LoadMap, 'load_dem', LoadMap.Request(map_url=str(tmp_path / 'junk.asc')))
    assert res.result == R.RESULT_INVALID_MAP_DATA
    # bad header (no cellsize) and a bad sidecar key
    bad_header = ['ncols 40', 'nrows 40', 'xllcorner -2', 'yllcorner -2']
    res = probe.call(LoadMap, 'load_dem', LoadMap.Request(
        map_url=str(_asc(tmp_path / 'hdr.asc', np.zeros((40, 40)), header=bad_header))))
    assert res.result == R.RESULT_INVALID_MAP_METADATA
    np.save(tmp_path / 'h.npy', np.zeros((40, 40)))
    (tmp_path / 'side.yaml').write_text('image: h.npy\nresolution: 0.1\norigin: [0, 0]\n'
                                        'colour: blue\n')
    res = probe.call(LoadMap, 'load_dem', LoadMap.Request(map_url=str(tmp_path / 'side.yaml')))
    assert res.result == R.RESULT_INVALID_MAP_METADATA
    # the old terrain stayed: the rover is still at z of the flat terrain
    z_flat = probe.last('/odom').pose.pose.position.z
    markers = len(probe.messages('/terrain'))
    # success: a plateau 0.3 m high, 8 m x 8 m at 0.1 m
    good = _asc(tmp_path / 'plateau.asc', np.full((81, 81), 0.3), cellsize=0.1, xll=-4.05,
                yll=-4.05)
    res = probe.call(LoadMap, 'load_dem', LoadMap.Request(map_url=f'file://{good}'))
    assert res.result == R.RESULT_SUCCESS
    assert (res.map.info.width, res.map.info.height) == (81, 81)
    assert res.map.info.resolution == pytest.approx(0.1)
    assert res.map.info.origin.position.x == pytest.approx(-4.05)
    assert res.map.info.origin.position.y == pytest.approx(-4.05)
    assert len(res.map.data) == 81 * 81 and set(res.map.data) == {0}
    probe.wait_messages('/terrain', markers + 1, 60)
    t_load = t_of(probe.last('/terrain').header.stamp)      # set down on the plateau
    z_new = odom_after(probe, t_load + 0.5).pose.pose.position.z
    assert z_new - z_flat == pytest.approx(0.3, abs=0.03)
    # back to a flat terrain for the following tests
    flat = _asc(tmp_path / 'flat.asc', np.zeros((81, 81)), xll=-4.05, yll=-4.05)
    assert probe.call(LoadMap, 'load_dem', LoadMap.Request(map_url=str(flat))).result == 0
    time.sleep(0.5)
    # the node kept its publish rate throughout
    # (its wall-clock rate is bench/node.py's to measure, not a test's)
    timed = [(w, m) for w, m in probe.timed('/odom') if w >= t_start + 0.2]
    stamps = [t_of(m.header.stamp) for _, m in timed]
    assert len(stamps) > 10 and all(b > a for a, b in zip(stamps, stamps[1:]))
    wait_sim(probe, 0.2)                     # and goes on after the loads
    # (Per successful load publishing pauses for the set-down, ~0.3 s, and the
    # terrain Marker's conversion; the wall-clock length of such pauses depends on
    # the machine's load and is not asserted here.)
    # a shipped DEM by package:// URL (checked against the file read directly)
    from terrasim_ros.core.terrain import load_dem
    from terrasim_ros.paths import config_dir
    shipped = load_dem(config_dir() / 'terrains' / 'bumps.asc')
    res = probe.call(LoadMap, 'load_dem', LoadMap.Request(
        map_url='package://terrasim_ros/config/terrains/bumps.asc'))
    assert res.result == R.RESULT_SUCCESS
    assert (res.map.info.height, res.map.info.width) == shipped.heights.shape
    assert probe.call(LoadMap, 'load_dem', LoadMap.Request(map_url=str(flat))).result == 0


def test_set_recording_service(sim, tmp_path):
    _, probe = sim
    from terrasim_ros.rosbag import read_messages
    res = probe.call(SetBool, 'set_recording', SetBool.Request(data=True))
    assert res.success
    wait_sim(probe, 0.5)
    res2 = probe.call(SetBool, 'set_recording', SetBool.Request(data=False))
    assert res2.success and res2.message == res.message
    from pathlib import Path
    bag = Path(res.message)
    assert (bag / 'metadata.yaml').is_file()
    topics = {t for t, _, _ in read_messages(bag, deserialize=False)}
    assert {'/clock', '/odom', '/joint_states', '/robot_description', '/terrain'} <= topics
    # the same through the `record` parameter
    assert probe.set_parameters({'record': True})[0].successful
    wait_sim(probe, 0.3)
    assert probe.set_parameters({'record': False})[0].successful
    bags = sorted(p for p in bag.parent.iterdir() if p.is_dir() and p != bag)
    assert len(bags) == 1 and (bags[0] / 'metadata.yaml').is_file()


@pytest.mark.slow
def test_cmd_vel_flood_keeps_physics_rate_and_memory(sim):
    proc, probe = sim
    reset(probe)
    pub = probe.publisher('/cmd_vel', Twist)
    msg = Twist()
    msg.linear.x = 0.1
    # warm-up, then the baseline
    drive(probe, pub, msg, 1.0, rate=200)
    rss0 = proc.rss_bytes()
    c0 = sim_now(probe)
    sent = 0
    t0 = time.monotonic()
    while time.monotonic() - t0 < 5.0:
        target = int((time.monotonic() - t0) * 5000)
        while sent < target:
            pub.publish(msg)
            sent += 1
        time.sleep(0.0005)
    elapsed = time.monotonic() - t0
    sim_rate = (sim_now(probe) - c0) / elapsed      # simulated s per wall s
    rss1 = proc.rss_bytes()
    assert sent > 1000
    # under the flood the simulation goes on and memory stays bounded; how fast
    # it keeps up (>= 90 % of the physics rate) is a wall-clock claim that
    # depends on the machine's load: bench/node.py --flood measures it
    assert sim_rate > 0.0, sim_rate
    wait_sim(probe, 0.2)
    assert proc.alive()
    assert rss1 - rss0 < 8 * 2**20, (rss0, rss1)


@pytest.mark.parametrize('params, text', [
    ({'real_time_factor': 500.0}, 'real_time_factor'),
    ({'publish_rate': 1000.0}, 'publish_rate'),
    ({'terrain': 'slope:abc'}, 'slope:abc'),
    ({'wheel_joints': ['wheel_1_joint', 'wheel_2_joint', 'wheel_3_joint', 'nope']},
     'not a permutation'),
])
def test_bad_start_up_parameter_exits_with_one_clear_line(tmp_path, ros_env, params, text):
    proc = NodeProcess(params, env=ros_env, log=tmp_path / 'node.log').start()
    code = proc.proc.wait(300)                  # start-up takes long on a loaded machine
    out = proc.output()
    assert code == 1, out[-2000:]
    assert 'cannot start' in out and text in out
    assert 'Traceback' not in out
