"""Fault containment in the node (issue 13), against the real node process over real rclpy.

Each test provokes one fault and checks that it is reported (service result,
SetParameters result, diagnostics) and that the node goes on simulating
(/clock advances afterwards).  No timing assertions: waits are generous
deadlines only.
"""
import os
import shutil
import subprocess

import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from nav_msgs.srv import LoadMap  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from terrasim_ros.node_faults import INJECT_SERVICE, INJECTED_CAUSE, TEST_HOOKS_ENV  # noqa: E402
from terrasim_ros.node_harness import NodeProcess, Probe, wait_ready  # noqa: E402

pytestmark = [pytest.mark.ros]

WAIT = 60.0
INJECT = INJECT_SERVICE.lstrip('~/')


@pytest.fixture
def node(tmp_path, ros_env):
    """Start a node (parameters given to the returned function) with the test hooks on."""
    started = []

    def start(**parameters):
        env = dict(ros_env)
        env[TEST_HOOKS_ENV] = '1'
        params = {'terrain': 'flat', 'real_time_factor': 2.0, 'record_dir':
                  str(tmp_path / 'bags')}
        params.update(parameters)
        proc = NodeProcess(params, env=env, log=tmp_path / 'node.log').start()
        probe = Probe('terrasim_fault_probe')
        started.append((proc, probe))
        probe.subscribe('/diagnostics', DiagnosticArray)
        wait_ready(probe, proc)
        return proc, probe
    yield start
    for proc, probe in started:
        probe.close()
        code = proc.stop()
        assert code == 0, proc.output()[-3000:]


def clock(probe):
    msg = probe.last('/clock')
    return msg.clock.sec + 1e-9 * msg.clock.nanosec


def assert_clock_advances(probe, proc, by=0.2):
    t0 = clock(probe)
    probe.wait_for(lambda: clock(probe) > t0 + by, WAIT, f'/clock past {t0 + by:.3f} s')
    assert proc.alive()


def simulator_status(arr):
    for st in arr.status:
        if st.name.endswith(': simulator'):
            return st, {kv.key: kv.value for kv in st.values}
    return None, {}


def wait_status(probe, predicate, what):
    """The newest simulator diagnostics status for which ``predicate(status, values)`` holds."""
    found = []

    def check():
        msg = probe.last('/diagnostics')
        if msg is None:
            return False
        st, values = simulator_status(msg)
        if st is not None and predicate(st, values):
            found[:] = [st, values]
            return True
        return False
    probe.wait_for(check, WAIT, what)
    return found


# ----------------------------------------------------------------------------- recording

def test_record_parameter_onto_a_bad_directory_is_a_failed_result(node, tmp_path):
    proc, probe = node()
    a_file = tmp_path / 'not_a_dir'
    a_file.write_text('x')
    for bad in (str(a_file), str(a_file / 'sub'), '/proc/terrasim_bags'):
        results = probe.set_parameters({'record_dir': bad, 'record': True})
        assert not all(r.successful for r in results), bad
        reason = ' '.join(r.reason for r in results)
        assert 'cannot record under' in reason and bad in reason, reason
        assert probe.get_parameters(['record'])['record'] is False
        assert_clock_advances(probe, proc)
    # the same through the service, then a good directory works
    res = probe.call(SetBool, 'set_recording', SetBool.Request(data=True))
    assert not res.success and 'cannot record under' in res.message
    good = tmp_path / 'good'
    results = probe.set_parameters({'record_dir': str(good), 'record': True})
    assert all(r.successful for r in results), [r.reason for r in results]
    assert_clock_advances(probe, proc)
    results = probe.set_parameters({'record': False})
    assert all(r.successful for r in results)
    bags = [p for p in good.iterdir() if p.is_dir()]
    assert len(bags) == 1 and (bags[0] / 'metadata.yaml').is_file()


@pytest.fixture
def small_tmpfs(tmp_path):
    """A 4 MiB tmpfs (we need to be root); skipped with one line where it cannot be mounted."""
    mnt = tmp_path / 'tmpfs'
    mnt.mkdir()
    if shutil.which('mount') is None:
        pytest.skip('no mount command: cannot make a full filesystem')
    res = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=4m', 'tmpfs', str(mnt)],
                         capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here ({res.stderr.strip() or res.returncode})')
    yield mnt
    subprocess.run(['umount', '-l', str(mnt)], capture_output=True)


def test_full_disk_stops_the_recording_not_the_simulation(node, small_tmpfs):
    from mcap.reader import make_reader
    proc, probe = node(record=True, record_dir=str(small_tmpfs), real_time_factor=0.0)
    st, values = wait_status(probe, lambda st, v: v.get('recording_error'),
                             'a recording error in diagnostics')
    assert st.level == DiagnosticStatus.ERROR
    assert 'recording stopped at t=' in st.message and 'No space left' in st.message, st.message
    assert values['recording'] == ''
    assert_clock_advances(probe, proc)
    bags = [p for p in small_tmpfs.iterdir() if p.is_dir()]
    assert len(bags) == 1
    files = sorted(p.name for p in bags[0].iterdir())
    assert '.terrasim_space_reserve' not in files
    # the space reserve, released at the fault, leaves room for the footer and metadata.yaml
    assert 'closed with its footer and metadata.yaml' in st.message, st.message
    assert 'metadata.yaml' in files
    with open(next(bags[0].glob('*.mcap')), 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count > 0
    # acknowledging the fault clears the ERROR; the node is still fine
    res = probe.call(SetBool, 'set_recording', SetBool.Request(data=False))
    assert res.success
    wait_status(probe, lambda st, v: st.level != DiagnosticStatus.ERROR, 'diagnostics not ERROR')
    assert_clock_advances(probe, proc)


# ----------------------------------------------------------------------------- maps

def test_rejected_maps_leave_the_simulation_running(node, tmp_path):
    proc, probe = node()
    big = tmp_path / 'big.asc'
    big.write_text('ncols 4\nnrows 4\nxllcorner 0\nyllcorner 0\ncellsize 1\n'
                   '0 0 0 0\n0 1e308 0 0\n0 0 0 0\n0 0 0 0\n')
    truncated = tmp_path / 'truncated.png'
    _truncated_png(truncated)
    for url, code in ((str(big), LoadMap.Response.RESULT_INVALID_MAP_DATA),
                      (str(truncated), LoadMap.Response.RESULT_INVALID_MAP_DATA),
                      (str(tmp_path / 'missing.asc'), LoadMap.Response.RESULT_MAP_DOES_NOT_EXIST)):
        res = probe.call(LoadMap, 'load_dem', LoadMap.Request(map_url=url), timeout=WAIT)
        assert res.result == code, url
        assert_clock_advances(probe, proc)
    res = probe.call(Trigger, 'reset', timeout=WAIT)
    assert res.success, res.message
    assert_clock_advances(probe, proc)


def _truncated_png(path):
    """A PNG whose header says 400 x 400 but whose (valid) zlib stream holds 3 rows."""
    import struct
    import zlib
    w = h = 400

    def chunk(kind, data):
        return (struct.pack('>I', len(data)) + kind + data
                + struct.pack('>I', zlib.crc32(kind + data) & 0xffffffff))
    rows = b''.join(b'\0' + bytes(w) for _ in range(3))
    png = (b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', w, h, 8, 0, 0, 0, 0))
           + chunk(b'IDAT', zlib.compress(rows)) + chunk(b'IEND', b''))
    path.write_bytes(png)
    path.with_suffix('.yaml').write_text(
        f'image: {path.name}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n'
        'min_height: 0.0\nmax_height: 1.0\n')
    return path


# ----------------------------------------------------------------------------- error state

def test_simulation_error_state_step_reset(node):
    proc, probe = node()
    res = probe.call(Trigger, INJECT)
    assert res.success
    st, values = wait_status(probe, lambda st, v: v.get('error'), 'an error in diagnostics')
    assert st.level == DiagnosticStatus.ERROR
    assert INJECTED_CAUSE in st.message and 'at /clock t=' in st.message
    t_err = float(values['error_clock_time'])
    assert t_err > 0.0
    # /clock stops at the error (nothing is stepped); /clock and /diagnostics are
    # different writers, so the last /clock may arrive after the diagnostics
    probe.wait_for(lambda: clock(probe) >= t_err - 0.1, WAIT, f'/clock at {t_err:.3f} s')
    t_stop = clock(probe)
    assert t_stop == pytest.approx(t_err, abs=0.1)
    res = probe.call(Trigger, 'step')
    assert not res.success and INJECTED_CAUSE in res.message, res.message
    # ~/reset: running again (the node was not paused before)
    res = probe.call(Trigger, 'reset', timeout=WAIT)
    assert res.success and 'error cleared, running' in res.message, res.message
    assert_clock_advances(probe, proc)
    wait_status(probe, lambda st, v: not v.get('error'), 'the error cleared in diagnostics')


def test_reset_after_an_error_keeps_a_paused_node_paused(node):
    proc, probe = node()
    assert probe.call(SetBool, 'set_paused', SetBool.Request(data=True)).success
    assert probe.call(Trigger, INJECT).success
    res = probe.call(Trigger, 'step', timeout=WAIT)
    assert not res.success and INJECTED_CAUSE in res.message, res.message
    res = probe.call(Trigger, 'step')
    assert not res.success and 'call ~/reset first' in res.message, res.message
    res = probe.call(Trigger, 'reset', timeout=WAIT)
    assert res.success and 'still paused' in res.message, res.message
    t0 = clock(probe)
    res = probe.call(Trigger, 'step', timeout=WAIT)
    assert res.success, res.message
    probe.wait_for(lambda: clock(probe) > t0, WAIT, '/clock after ~/step')


def test_auto_reset_resets_resumes_and_counts(node):
    proc, probe = node(auto_reset=True)
    for k in (1, 2):
        assert probe.call(Trigger, INJECT).success
        st, values = wait_status(probe, lambda st, v, k=k: v.get('auto_resets') == str(k),
                                 f'auto_resets == {k}')
        assert INJECTED_CAUSE in values['last_auto_reset_error']
        assert values['error'] == ''
        assert_clock_advances(probe, proc)


def test_test_hook_is_off_without_the_environment_variable(tmp_path, ros_env):
    env = {k: v for k, v in ros_env.items() if k != TEST_HOOKS_ENV}
    proc = NodeProcess({'terrain': 'flat'}, env=env, log=tmp_path / 'node.log').start()
    probe = Probe('terrasim_fault_probe_nohook')
    try:
        wait_ready(probe, proc)
        # /clock is one endpoint; the services are discovered on their own time
        # (up to seconds under load): wait for those created around the hook's
        want = {'/terrasim/reset', '/terrasim/set_recording', '/terrasim/set_parameters'}
        probe.wait_for(lambda: want <= {n for n, _ in probe.node.get_service_names_and_types()},
                       WAIT, 'the node\'s services')
        names = [n for n, _ in probe.node.get_service_names_and_types()]
        assert not any('inject' in n for n in names), names
    finally:
        probe.close()
        assert proc.stop() == 0
    assert os.environ.get(TEST_HOOKS_ENV, '') == ''


# ----------------------------------------------------------------------------- contracts

def test_huge_commands_are_clamped_and_counted_and_poses_bounded(node):
    from geometry_msgs.msg import Twist
    proc, probe = node()
    pub = probe.publisher('/cmd_vel', Twist)
    msg = Twist()
    msg.linear.x = 1e308
    msg.angular.z = -1e308
    for _ in range(5):
        pub.publish(msg)
    st, values = wait_status(probe, lambda st, v: int(v.get('commands_clamped', 0)) >= 2,
                             'clamped commands in diagnostics')
    assert values['commands_rejected'] == '0'
    assert_clock_advances(probe, proc)
    results = probe.set_parameters({'initial_pose': [1e15, 0.0, 0.0]})
    assert not results[0].successful and '1e+06 m' in results[0].reason
    assert probe.call(Trigger, 'reset', timeout=WAIT).success
    assert_clock_advances(probe, proc)
    out = proc.output()
    import re
    assert 'RuntimeWarning' not in out and not re.search(r'\binf\b', out), out[-2000:]


def test_physics_rate_outside_the_stable_range_is_refused(tmp_path, ros_env):
    proc = NodeProcess({'terrain': 'flat', 'physics_rate': 20.0}, env=ros_env,
                       log=tmp_path / 'node.log').start()
    try:
        proc.proc.wait(300)                 # start-up is slow on a loaded machine
    finally:
        code = proc.stop()
    assert code == 1
    assert 'cannot start' in proc.output() and 'physics_rate' in proc.output()
