"""Headless runs: the bag read back by two independent readers (rosbags, mcap_ros2)
against what the simulator produced, the summary, the command topics, the CLI,
errors, Ctrl-C."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytest.importorskip('nav_msgs.msg')
engine = pytest.importorskip('terrasim_ros.core.engine')
if not hasattr(engine, 'Simulator') or not hasattr(engine.Simulator, 'step'):
    pytest.skip('engine not available yet', allow_module_level=True)

from rosbags.highlevel import AnyReader  # noqa: E402
from mcap_ros2.reader import read_ros2_messages  # noqa: E402

from terrasim_ros import headless, ros_messages as rm  # noqa: E402
from terrasim_ros.core.scenario import ScenarioError, load_scenario  # noqa: E402
from terrasim_ros.rosbag import BagExistsError  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def read_rosbags(bag):
    """{topic: [(log_time_ns, msg)]} and {topic: type} with rosbags (bag's own definitions)."""
    out, types = defaultdict(list), {}
    with AnyReader([Path(bag)]) as reader:
        for conn in reader.connections:
            types[conn.topic] = conn.msgtype
        for conn, t, raw in reader.messages():
            out[conn.topic].append((t, reader.deserialize(raw, conn.msgtype)))
    return out, types


def read_mcap(bag):
    """{topic: [(log_time_ns, msg)]} with mcap_ros2's decoder (dynamic types)."""
    out = defaultdict(list)
    files = sorted(Path(bag).glob('*.mcap'))
    assert len(files) == 1
    for m in read_ros2_messages(str(files[0])):
        out[m.channel.topic].append((m.log_time_ns, m.ros_msg))
    return out


@pytest.fixture(scope='module')
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp('quick') / 'bag'
    result = headless.run_scenario(load_scenario('quick'), out, progress=False, plots=True)
    return result, read_rosbags(result.out_dir), read_mcap(result.out_dir)


def test_layout_and_summary_file(quick):
    result, _, _ = quick
    d = result.out_dir
    assert (d / 'metadata.yaml').is_file()
    assert (d / f'{d.name}_0.mcap').is_file()
    on_disk = json.loads((d / 'summary.json').read_text())
    assert on_disk == json.loads(json.dumps(result.summary))
    assert on_disk['interrupted'] is False and on_disk['error'] is None
    for p in result.plots:
        assert p.is_file() and p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_topics_and_types_match_the_node_table(quick):
    result, (msgs, types), _ = quick
    from terrasim_ros.core.rover import load_rover
    from terrasim_ros.sensor_messages import SensorSuite
    sensors = SensorSuite(load_rover('el_dorado_ii')).topics()    # the node's default sensors
    expected = {rm.resolve_topic(s.name): s.type_name
                for s in rm.topic_table(result.series.wheel_names, extra=sensors)
                if s.name != rm.DIAGNOSTICS}
    expected['/' + headless.EXTERNAL_FORCE_TOPIC] = 'geometry_msgs/msg/WrenchStamped'
    assert types == expected
    for topic in expected:
        if topic.endswith('steering_position_controller/commands') or topic == '/cmd_vel':
            continue  # no steering on El-Dorado II; cmd_vel checked below
        assert msgs[topic], f'no messages on {topic}'
    assert len(msgs['/robot_description']) == 1 and len(msgs['/terrain']) == 1
    assert msgs['/robot_description'][0][1].data.startswith('<')


def test_two_readers_agree_and_log_time_is_sim_time(quick):
    result, (a, _), b = quick
    assert set(a) == set(b)
    for topic in a:
        assert [t for t, _ in a[topic]] == [t for t, _ in b[topic]], topic
    odom_a, odom_b = a['/odom'], b['/odom']
    for (t, ma), (_, mb) in zip(odom_a, odom_b):
        assert t == ma.header.stamp.sec * 10**9 + ma.header.stamp.nanosec
        for f in 'xyz':
            assert getattr(ma.pose.pose.position, f) == getattr(mb.pose.pose.position, f)
    clock = [m.clock.sec * 10**9 + m.clock.nanosec for _, m in a['/clock']]
    assert clock == [t for t, _ in a['/clock']]
    assert all(y > x for x, y in zip(clock, clock[1:]))


def test_recorded_at_publish_rate_not_every_step(quick):
    result, (a, _), _ = quick
    times = np.array([t for t, _ in a['/odom']]) * 1e-9
    s = result.summary
    assert times[0] == 0.0
    assert times[-1] == pytest.approx(s['duration'], abs=1e-9)
    period = 1.0 / s['publish_rate']
    np.testing.assert_allclose(np.diff(times), period, atol=1e-6)
    assert len(times) == s['samples'] == len(result.series.time)
    assert s['steps'] == round(s['duration'] / s['dt']) > len(times)


def test_final_pose_bag_summary_snapshot_agree(quick):
    result, (a, _), b = quick
    final = result.final
    s = result.summary['final_pose']
    for msgs in (a, b):
        pose = msgs['/odom'][-1][1].pose.pose
        pos = [pose.position.x, pose.position.y, pose.position.z]
        q = [pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w]
        assert pos == s['position'] == [float(v) for v in final.base_position]
        np.testing.assert_allclose(q, s['orientation'], atol=1e-15)
        np.testing.assert_allclose(q, final.base_quaternion, atol=1e-15)
    assert msgs['/odom'][-1][0] == round(float(final.time) * 1e9)


def test_bag_fields_equal_the_simulator_series(quick):
    result, (a, _), _ = quick
    s = result.series
    js = [m for _, m in a['/joint_states']]
    assert tuple(js[0].name) == s.joint_names
    np.testing.assert_array_equal([m.position for m in js], s.joint_positions)
    np.testing.assert_array_equal([m.velocity for m in js], s.joint_velocities)
    np.testing.assert_array_equal([m.effort for m in js], s.joint_efforts)
    for i, w in enumerate(s.wheel_names):
        slip = [m.data for _, m in a[f'/wheels/{w}/slip']]
        sink = [m.data for _, m in a[f'/wheels/{w}/sinkage']]
        skid = [m.data for _, m in a[f'/wheels/{w}/skid_angle']]
        np.testing.assert_array_equal(slip, s.slip[:, i])
        np.testing.assert_array_equal(sink, s.sinkage[:, i])
        np.testing.assert_array_equal(skid, s.skid[:, i])
        wr = [m.wrench for _, m in a[f'/wheels/{w}/wrench']]
        got = np.array([[x.force.x, x.force.y, x.force.z, x.torque.x, x.torque.y, x.torque.z]
                        for x in wr])
        np.testing.assert_array_equal(got, s.wheel_wrenches[:, i, :])
        assert a[f'/wheels/{w}/wrench'][0][1].header.frame_id == f'{w}_contact'


def test_summary_recomputed_from_the_bag(quick):
    result, (a, _), _ = quick
    s = result.summary
    pos = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z]
                    for _, m in a['/odom']])
    assert s['distance'] == pytest.approx(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1)),
                                          rel=1e-12)
    assert s['displacement'] == pytest.approx(np.hypot(*(pos[-1, :2] - pos[0, :2])), rel=1e-12)
    for w, stats in s['wheels'].items():
        slip = np.array([m.data for _, m in a[f'/wheels/{w}/slip']])
        sink = np.maximum([m.data for _, m in a[f'/wheels/{w}/sinkage']], 0.0)
        assert stats['slip_mean'] == pytest.approx(slip.mean(), abs=1e-15)
        assert stats['slip_peak'] == pytest.approx(np.abs(slip).max(), abs=1e-15)
        assert stats['sinkage_mean'] == pytest.approx(sink.mean(), abs=1e-15)
        assert stats['sinkage_peak'] == pytest.approx(sink.max(), abs=1e-15)
        assert stats['sinkage_peak'] > 0.0       # the rover stands in the sand
    assert s['energy_used'] == float(result.final.energy_used) > 0.0
    # the rover drove forward along +x (schedule: 0.1 m/s after 0.2 s)
    assert 0.01 < s['displacement'] < 0.1 * 0.8 + 0.01


def test_inputs_recorded_on_the_command_topics(quick):
    result, (a, _), _ = quick
    sched = result.scenario.inputs
    nw = len(result.series.wheel_names)
    wheels = [(t * 1e-9, list(m.data)) for t, m in a['/wheel_velocity_controller/commands']]
    twists = [(t * 1e-9, m.linear.x, m.angular.z) for t, m in a['/cmd_vel']]
    assert wheels and twists
    for t, data in wheels:      # wheels stand still in the first segment only
        assert t < 0.2 and data == [0.0] * nw
    for t, vx, wz in twists:
        expect = sched.inputs_at(t + 1e-6).body_twist
        assert (vx, wz) == expect
    assert twists[0][0] == pytest.approx(0.2)
    assert any(wz == 0.2 for _, _, wz in twists) and any(wz == 0.0 for _, _, wz in twists)
    forces = a['/' + headless.EXTERNAL_FORCE_TOPIC]
    assert len(forces) == len(wheels) + len(twists)
    assert all(m.header.frame_id == 'odom' and m.wrench.force.x == 0.0 for _, m in forces)
    # commands are recorded at least every publish period (a replay never times out)
    times = sorted(t for t, *_ in wheels + twists)
    assert max(np.diff(times)) <= 1.0 / result.summary['publish_rate'] + 1e-9


def test_same_scenario_same_messages(quick, tmp_path):
    """Deterministic: a second run records equal messages at identical times.

    (Compared field by field: rclpy's CDR serializer leaves alignment padding
    uninitialised, and chunk boundaries follow the writer's wall-clock flush
    period, so the bytes themselves may differ.)"""
    from terrasim_ros.rosbag import read_messages
    result, _, _ = quick
    again = headless.run_scenario(result.scenario, tmp_path / 'bag', progress=False, plots=False)
    first = list(read_messages(result.out_dir))
    second = list(read_messages(again.out_dir))
    assert len(first) == len(second)
    for (ta, sa, ma), (tb, sb, mb) in zip(first, second):
        assert (ta, sa) == (tb, sb)
        assert ma == mb, (ta, sa)


def test_existing_bag_is_not_overwritten(quick):
    result, _, _ = quick
    with pytest.raises(BagExistsError):
        headless.run_scenario(result.scenario, result.out_dir, progress=False, plots=False)


def test_wheel_count_error_before_anything_is_written(tmp_path):
    text = (REPO / 'config' / 'scenarios' / 'quick.yaml').read_text()
    text = text.replace('    - duration: 0.2                      # stand still',
                        '    - duration: 0.2\n      wheel_speeds: [1, 2]')
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        headless.run_file(path, tmp_path / 'bag', progress=False, plots=False)
    assert info.value.key == 'inputs.schedule[0].wheel_speeds'
    assert not (tmp_path / 'bag').exists()


def test_simulation_error_leaves_a_complete_bag(tmp_path):
    # A push of 1 MN on the base drives the state far past the engine's bounds.
    sc = load_scenario('quick')
    from terrasim_ros.core.scenario import Inputs, Schedule, Segment
    sc = sc.with_changes(inputs=Schedule((Segment(None, Inputs(
        wheel_speeds=0.0, external_force=(1e6, 0.0, 0.0))),)))
    with pytest.raises(engine.SimulationError):
        headless.run_scenario(sc, tmp_path / 'bag', progress=False, plots=True)
    summary = json.loads((tmp_path / 'bag' / 'summary.json').read_text())
    assert summary['error'] and 'step' in summary['error']
    (msgs, _), other = read_rosbags(tmp_path / 'bag'), read_mcap(tmp_path / 'bag')
    assert msgs['/odom'] and len(msgs['/odom']) == len(other['/odom'])
    pos = msgs['/odom'][-1][1].pose.pose.position
    assert [pos.x, pos.y, pos.z] == summary['final_pose']['position']
    assert all(math.isfinite(v) for v in summary['final_pose']['position'])


def test_progress_bar_forced_and_disabled(tmp_path, capsys, monkeypatch):
    sc = load_scenario('quick').with_changes(duration=0.2)
    monkeypatch.setattr(headless, 'PROGRESS_MIN_WALL', 0.0)
    headless.run_scenario(sc, tmp_path / 'a', progress=True, plots=False)
    assert 'simulating' in capsys.readouterr().err
    headless.run_scenario(sc, tmp_path / 'b', progress=False, plots=False)
    assert capsys.readouterr().err == ''
    headless.run_scenario(sc, tmp_path / 'c', progress='auto', plots=False)  # not a TTY
    assert capsys.readouterr().err == ''


def test_cli_run(tmp_path, capsys):
    from terrasim_ros.cli import main
    rc = main(['run', 'quick', '--out', str(tmp_path / 'bag'), '--no-plots',
               '--duration', '0.3', '--publish-rate', '10', '--no-progress'])
    assert rc == 0
    out = capsys.readouterr().out
    assert str(tmp_path / 'bag') in out
    summary = json.loads((tmp_path / 'bag' / 'summary.json').read_text())
    assert summary['duration'] == pytest.approx(0.3) and summary['samples'] == 4
    assert main(['run', 'quick', '--out', str(tmp_path / 'bag2'), '--duration', '-1']) == 1
    assert main(['run', str(tmp_path / 'nope.yaml'), '--out', str(tmp_path / 'x')]) == 1
    assert 'nope.yaml' in capsys.readouterr().err


@pytest.mark.slow
def test_sigint_leaves_a_complete_bag(tmp_path, ros_env):
    """SIGINT to a child running a long scenario: exit 130, a complete bag, both readers."""
    text = (REPO / 'config' / 'scenarios' / 'quick.yaml').read_text()
    text = text.replace('duration: 1.0', 'duration: 600.0')
    scn = tmp_path / 'long.yaml'
    scn.write_text(text)
    out = tmp_path / 'bag'
    proc = subprocess.Popen([sys.executable, '-m', 'terrasim_ros.cli', 'run', str(scn),
                             '--out', str(out), '--no-plots', '--no-progress'],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        # Wait until the run is stepping: the bag grows past what set-up writes
        # (robot_description and the terrain marker).  Under CPU load set-up
        # can take many seconds; a fixed size was reached by set-up alone, so
        # the signal could land before the first step (issue 13).
        deadline = time.monotonic() + 120
        mcap = out / 'bag_0.mcap'
        first = None
        while time.monotonic() < deadline:
            size = mcap.stat().st_size if mcap.exists() else 0
            if first is None and size > 0:
                first = size
            if first is not None and size > first + 50_000:
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.1)
        else:
            pytest.fail('the run never started stepping within 120 s')
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=300)      # closing the bag is slow under load
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err.decode()
    assert (out / 'metadata.yaml').is_file()
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['interrupted'] is True
    # usually mid-run; under heavy load the bag can still be growing with set-up's
    # latched messages when the signal lands: then the run ends at t = 0, just as complete
    assert 0.0 <= summary['duration'] < 600.0
    (a, _), b = read_rosbags(out), read_mcap(out)
    assert len(a['/odom']) == len(b['/odom']) == summary['samples']
    last = a['/odom'][-1]
    assert last[0] == round(summary['duration'] * 1e9)
    p = last[1].pose.pose.position
    assert [p.x, p.y, p.z] == summary['final_pose']['position']
