"""Sweep files: errors name the file and key; expansion; seeded draws; one run's row.

The cluster behaviour (local vs distributed, lost worker, resume) is in
test_sweep_cluster.py.
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from terrasim_ros.sweep import spec as S

GOOD = {
    'rover': 'el_dorado_ii',
    'soil': ['toyoura_slope', {'base': 'dry_sand_lll', 'label': 'sand_u',
                               'vary': {'friction_angle_deg': {'normal': [28, 2],
                                                               'clip': [24, 32]},
                                        'cohesion': {'uniform': [500, 1500]}}}],
    'terrain': {'slope_deg': {'start': 0, 'stop': 10, 'step': 2.5},
                'direction': ['uphill', 'across'], 'rough_seed': [0, 3]},
    'duration': 2.0,
    'repetitions': 2,
}


def write(tmp_path, data, name='s.yaml'):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return path


def with_(**changes):
    data = json.loads(json.dumps(GOOD))
    for dotted, value in changes.items():
        d = data
        *head, last = dotted.split('__')
        for k in head:
            d = d[int(k)] if isinstance(d, list) else d[k]
        last = int(last) if isinstance(d, list) else last
        if value is KeyError:
            del d[last]
        else:
            d[last] = value
    return data


@pytest.mark.parametrize('changes, key, words', [
    ({'wheels': 4}, 'wheels', 'unknown key'),
    ({'terrain__slope': 5}, 'terrain.slope', 'unknown key'),
    ({'command': {'speed': 0.1, 'yaw': 1}}, 'command.yaw', 'unknown key'),
    ({'soil': []}, 'soil', 'empty list'),
    ({'terrain__slope_deg': {'start': 10, 'stop': 0, 'step': 1}}, 'terrain.slope_deg',
     'empty range'),
    ({'terrain__slope_deg': {'start': 0, 'stop': 10, 'step': 0}}, 'terrain.slope_deg.step',
     'must be > 0'),
    ({'terrain__slope_deg': {'start': 0, 'stop': 10}}, 'terrain.slope_deg', 'step or num'),
    ({'terrain__rough_seed': {'start': 5, 'stop': 2}}, 'terrain.rough_seed', 'empty range'),
    ({'terrain__slope_deg': [0, 65]}, 'terrain.slope_deg[1]', 'must be < 60'),
    ({'terrain__direction': ['uphill', 'sideways']}, 'terrain.direction[1]',
     'unknown direction'),
    ({'soil__1__vary__friction_angle_deg': {'gauss': [28, 2]}},
     'soil[1].vary.friction_angle_deg.gauss', 'unknown key'),
    ({'soil__1__vary__friction_angle_deg': {'normal': [28, -2]}},
     'soil[1].vary.friction_angle_deg.normal', 'std > 0'),
    ({'soil__1__vary__cohesion': {'uniform': [1500, 500]}},
     'soil[1].vary.cohesion.uniform', 'low < high'),
    ({'soil__1__vary__cohesion': {'uniform': [1, 2], 'normal': [1, 1]}},
     'soil[1].vary.cohesion', 'exactly one distribution'),
    ({'soil__1__vary__cohesion': {'lognormal': [1, 2, 3]}},
     'soil[1].vary.cohesion.lognormal', 'must have 2 elements'),
    ({'soil__1__vary__hardness': 3}, 'soil[1].vary.hardness', 'unknown key'),
    ({'soil__1__vary__friction_angle_deg': {'uniform': [80, 95]}}, 'soil[1].vary',
     'friction_angle_deg'),
    ({'soil__0': 'no_such_soil'}, 'soil[0]', 'no soil named'),
    ({'rover': 'no_such_rover'}, 'rover', 'no rover named'),
    ({'duration': KeyError}, 'duration', 'required key is missing'),
    ({'terrain__direction': ['uphill', 'uphill']}, 'terrain.direction', 'repeats a value'),
    ({'terrain__slope_deg': [5, 5.0]}, 'terrain.slope_deg', 'repeats a value'),
    ({'repetitions': 0}, 'repetitions', 'must be >= 1'),
    ({'terrain__rough_seed': KeyError, 'terrain__rms_height': 0.02}, 'terrain.rms_height',
     'rough terrain only'),
])
def test_bad_spec_names_file_and_key(tmp_path, changes, key, words):
    path = write(tmp_path, with_(**changes))
    with pytest.raises(S.SweepSpecError) as err:
        S.load_sweep(path)
    msg = str(err.value)
    assert msg.startswith(f'{path}: {key}:'), msg
    assert words in msg, msg
    assert err.value.key == key


def test_cli_reports_bad_spec(tmp_path):
    path = write(tmp_path, with_(terrain__slope_deg={'start': 5, 'stop': 1, 'step': 1}))
    proc = subprocess.run([sys.executable, '-m', 'terrasim_ros.cli', 'sweep', str(path),
                           '--out', str(tmp_path / 'out')], capture_output=True, text=True,
                          timeout=600)                  # start-up is slow under load
    assert proc.returncode == 1, proc.stderr
    assert f'{path}: terrain.slope_deg: empty range' in proc.stderr
    assert not (tmp_path / 'out').exists()


def test_expansion_is_the_full_product(tmp_path):
    sp = S.load_sweep(write(tmp_path, GOOD))
    runs = S.expand(sp)
    # 2 soils x 5 slopes x 2 directions x 2 seeds x 2 repetitions
    assert sp.size == len(runs) == 2 * 5 * 2 * 2 * 2
    assert [r['run_index'] for r in runs] == list(range(len(runs)))
    assert len({r['run_key'] for r in runs}) == len(runs)
    assert sorted({r['slope_deg'] for r in runs}) == [0.0, 2.5, 5.0, 7.5, 10.0]
    combos = {(r['soil_label'], r['slope_deg'], r['direction'], r['rough_seed'],
               r['repetition']) for r in runs}
    assert len(combos) == len(runs)
    # the same file expands to the same runs (keys) again
    assert [r['run_key'] for r in S.expand(S.load_sweep(write(tmp_path, GOOD, 'b.yaml')))] \
        == [r['run_key'] for r in runs]


def test_soil_draws_are_seeded_per_repetition(tmp_path):
    sp = S.load_sweep(write(tmp_path, GOOD))
    runs = S.expand(sp)
    sand = [r for r in runs if r['soil_label'] == 'sand_u']
    by_rep = {}
    for r in sand:
        by_rep.setdefault(r['repetition'], set()).add(r['soil_overrides'])
    # one draw per repetition, shared by every terrain of that repetition
    assert all(len(v) == 1 for v in by_rep.values())
    assert by_rep[0] != by_rep[1]
    for r in sand:
        assert 24.0 <= r['soil_friction_angle_deg'] <= 32.0
        assert 500.0 <= r['soil_cohesion'] <= 1500.0
        assert json.loads(r['soil_overrides'])['cohesion'] == r['soil_cohesion']
    assert all(math.isnan(r['soil_cohesion']) for r in runs if r['soil_label'] != 'sand_u')
    other = S.expand(S.load_sweep(write(tmp_path, {**GOOD, 'seed': 1}, 'c.yaml')))
    assert other[-1]['soil_overrides'] != runs[-1]['soil_overrides']


def test_draws_follow_their_distributions():
    n = 4000
    u = np.array([S.draw(('uniform', (2.0, 5.0), None), f'u{i}') for i in range(n)])
    z = np.array([S.draw(('normal', (10.0, 2.0), None), f'n{i}') for i in range(n)])
    ln = np.array([S.draw(('lognormal', (3.0, 0.5), None), f'l{i}') for i in range(n)])
    c = np.array([S.draw(('normal', (0.0, 1.0), (-0.5, 0.5)), f'c{i}') for i in range(n)])
    assert u.min() >= 2.0 and u.max() < 5.0
    assert abs(u.mean() - 3.5) < 4 * 3.0 / math.sqrt(12 * n)
    assert abs(z.mean() - 10.0) < 4 * 2.0 / math.sqrt(n)
    assert abs(z.std() - 2.0) < 0.1
    assert abs(np.median(np.log(ln)) - math.log(3.0)) < 0.05
    assert abs(np.log(ln).std() - 0.5) < 0.03
    assert c.min() == -0.5 and c.max() == 0.5          # clipped, and the tails reach it
    # stable: the same text gives the same draw
    assert S.draw(('normal', (10.0, 2.0), None), 'n7') == z[7]


def test_shipped_example_is_the_issue_grid():
    sp = S.load_sweep('el_dorado_slopes')
    assert sp.slopes_deg == tuple(2.5 * i for i in range(11))
    assert [d for d, _ in sp.directions] == ['uphill', 'downhill', 'across']
    assert len(sp.soils) == 3 and sp.rough_seeds == tuple(range(8))
    assert sp.size == 792
    quick = S.load_sweep('el_dorado_slopes_quick')
    assert quick.size == 108 and set(quick.slopes_deg) <= set(sp.slopes_deg)


def test_terrain_is_the_plane_plus_the_rough_field():
    from terrasim_ros.core import terrain as T
    from terrasim_ros.sweep.run import GRID, START, build_terrain
    slope, az = 12.5, 90.0
    dem = build_terrain(slope, az, -1, 0.0, 0.5)
    g = np.asarray(dem.gradient(np.array([1.0, 3.0]), np.array([0.5, -2.0]))).T  # (2, n)
    # uphill toward +y (90 deg from the heading +x): dz/dy = tan(slope), dz/dx = 0
    assert np.allclose(g[0], 0.0, atol=1e-9)
    assert np.allclose(g[1], math.tan(math.radians(slope)), rtol=1e-9)
    rough = build_terrain(slope, az, 3, 0.02, 0.4)
    field = T.random_rough(3, rms_height=0.02, correlation_length=0.4, flat_center=START[:2],
                           **GRID)
    assert np.allclose(np.asarray(rough.heights) - np.asarray(dem.heights),
                       np.asarray(field.heights), rtol=0, atol=1e-15)
    assert float(rough.height(0.0, 0.0)) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.slow
def test_one_run_row(tmp_path):
    """At zero slope the direction does not matter (same row); the derived metrics
    follow from the row's own numbers."""
    from terrasim_ros.core.engine import GRAVITY
    from terrasim_ros.core.rover import load_rover
    from terrasim_ros.sweep.run import run_chunk
    data = {'rover': 'el_dorado_ii', 'soil': 'toyoura_slope',
            'terrain': {'slope_deg': [0.0], 'direction': ['uphill', 'across']},
            'duration': 2.0, 'goal_distance': 0.05}
    runs = S.expand(S.load_sweep(write(tmp_path, data)))
    rows = run_chunk(runs)
    a, b = rows
    metrics = [k for k in a if k not in runs[0] and not k.startswith('exec_')]
    assert {k: a[k] for k in metrics} == {k: b[k] for k in metrics}
    assert a['status'] == 'success' and a['success'] and a['failure_reason'] == ''
    assert a['progress_m'] >= 0.05 and a['goal_time_s'] <= a['time_s'] + 1e-12
    mass = load_rover('el_dorado_ii').total_mass
    g = float(np.linalg.norm(GRAVITY))
    assert a['cost_of_transport'] == pytest.approx(a['energy_J'] / (mass * g * a['progress_m']))
    wheels = [k[len('slip_mean_'):] for k in a if k.startswith('slip_mean_')]
    assert len(wheels) == 4
    assert a['slip_peak'] == max(a[f'slip_peak_{w}'] for w in wheels)
    assert a['slip_mean'] == pytest.approx(np.mean([a[f'slip_mean_{w}'] for w in wheels]))
    assert 0.0 <= a['peak_tilt_deg'] < 5.0
    assert a['progress_speed_m_s'] == pytest.approx(a['progress_m'] / a['time_s'])


def test_a_run_that_cannot_be_done_becomes_an_error_row(tmp_path):
    """A soil file that disappears after the spec was checked: that run is tried twice,
    then its row says why; the other run of the chunk is unaffected."""
    from terrasim_ros.paths import resolve_named
    from terrasim_ros.sweep.run import run_chunk
    soil = tmp_path / 'my_soil.yaml'
    soil.write_text(resolve_named('soils', 'toyoura_slope').read_text(), encoding='utf-8')
    data = {'rover': 'el_dorado_ii', 'soil': ['toyoura_slope', {'base': str(soil), 'label': 'mine'}],
            'terrain': {'slope_deg': 0}, 'duration': 0.2}
    runs = S.expand(S.load_sweep(write(tmp_path, data)))
    assert runs[1]['soil'] == str(soil.resolve())
    soil.unlink()
    good, bad = run_chunk(runs)
    assert good['status'] in ('success', 'failed') and good['error'] == ''
    assert good['time_s'] == pytest.approx(0.2)
    assert bad['status'] == 'error' and not bad['success']
    assert bad['error'].startswith('FileNotFoundError') and 'my_soil.yaml' in bad['error']
    assert bad['exec_attempts'] == 2
    assert bad['run_key'] == runs[1]['run_key']


def test_mobility_map_cells_pool_their_runs(tmp_path):
    from terrasim_ros.sweep.figures import cell_stats, draw_figures
    rows = []
    for i, (slope, ok, slip) in enumerate([(0.0, True, 0.1), (0.0, True, 0.3),
                                           (10.0, False, 0.9), (10.0, True, 0.5)]):
        rows.append({'run_index': i, 'status': 'success' if ok else 'failed', 'success': ok,
                     'slope_deg': slope, 'direction': 'uphill', 'soil_label': 'a',
                     'rough_seed': i % 2, 'slip_mean': slip, 'soil_cohesion': 100.0 + i})
    rows.append({'run_index': 4, 'status': 'error', 'success': False, 'slope_deg': 10.0,
                 'direction': 'uphill', 'soil_label': 'a', 'rough_seed': 0,
                 'slip_mean': None})
    good = [r for r in rows if r['status'] != 'error']
    assert cell_stats(good, 0.0, 'uphill', 'a') == (1.0, pytest.approx(0.2), 2)
    assert cell_stats(good, 10.0, 'uphill', 'a') == (0.5, pytest.approx(0.7), 2)
    assert cell_stats(good, 5.0, 'uphill', 'a')[2] == 0
    paths = draw_figures(rows, tmp_path)
    assert [p.name for p in paths] == ['mobility_map.png', 'distributions.png']
    assert all(p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' for p in paths)


@pytest.mark.slow
def test_a_run_needs_no_ros(tmp_path):
    """A worker runs rows without rclpy or any ROS message package."""
    path = write(tmp_path, {'rover': 'el_dorado_ii', 'soil': 'toyoura_slope',
                            'terrain': {'slope_deg': 3}, 'duration': 0.2})
    code = ('import sys\n'
            'from terrasim_ros.sweep.spec import load_sweep, expand\n'
            'from terrasim_ros.sweep.run import run_chunk\n'
            f'rows = run_chunk(expand(load_sweep({str(path)!r})))\n'
            'assert rows[0]["status"] != "error", rows[0]["error"]\n'
            'ros = sorted(m for m in sys.modules if m.startswith("rclpy") or '
            'm.split(".")[0].endswith("_msgs"))\n'
            'assert not ros, ros\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
