"""terrasim identify: recovers known parameters from the model's own steady output,
flags what the data cannot determine, writes a soil file load_soil accepts."""
import math

import numpy as np
import pytest
import yaml

from terrasim_ros.analysis.identify import (IdentifyError, Points, WheelGeometry, identify,
                                            load_csv, predict)
from terrasim_ros.core import terramechanics as tm
from terrasim_ros.core.rover import load_rover
from terrasim_ros.core.soil import load_soil

TRUTH = 'toyoura_flat'
FIT = ['K_s', 'n0', 'n1', 'c', 'phi', 'k']


def _geometry():
    return WheelGeometry.from_rover(load_rover('el_dorado_ii'))


def _bed(path, soil, geometry, *, skid=(0.0,), columns='slip,sinkage,F_N,F_DP,M_R,skid,F_S'):
    """Steady points of the model itself: loads 50-100 N, slip -0.3..0.8, at the
    steady-state sinkage (an independent brentq solve of F_N(z) = load)."""
    rows = []
    for beta in skid:
        for load in (50.0, 75.0, 100.0):
            for s in np.linspace(-0.3, 0.8, 10):
                z = tm.steady_state_sinkage(load=load, slip=float(s), soil=soil,
                                            **geometry.kwargs())
                rows.append((s, z, beta))
    a = np.array(rows)
    n = len(a)
    pts = Points(slip=a[:, 0], sinkage=a[:, 1], F_N=np.zeros(n), F_DP=np.zeros(n),
                 M_R=np.zeros(n), skid=a[:, 2], F_S=np.zeros(n), W_bar=np.full(n, np.nan))
    pts.W_bar = predict(Points(**{**pts.__dict__, 'W_bar': np.full(n, 75.0)}), geometry,
                        soil)['F_N']
    pr = predict(pts, geometry, soil)
    cols = columns.split(',')
    with open(path, 'w') as f:
        f.write('# model output, ' + TRUTH + '\n' + ','.join(cols + ['comment']) + '\n')
        for i in range(n):
            vals = {'slip': pts.slip[i], 'sinkage': pts.sinkage[i], 'F_N': pr['F_N'][i],
                    'F_DP': pr['F_DP'][i], 'M_R': pr['M_R'][i], 'skid': pts.skid[i],
                    'F_S': pr['F_S'][i]}
            f.write(','.join(repr(float(vals[c])) for c in cols) + ',x\n')
    return path


def _start_soil(tmp_path):
    """toyoura_flat with the fitted parameters moved far from their values."""
    data = yaml.safe_load(open(load_soil(TRUTH).source))
    data.update(name='start', K_s=0.6e6, n0=0.9, n1=0.3, cohesion=400.0,
                friction_angle_deg=30.0, k=0.02)
    p = tmp_path / 'start.yaml'
    p.write_text(yaml.safe_dump(data))
    return load_soil(p)


def test_recovers_the_model_parameters_from_its_own_output(tmp_path):
    g = _geometry()
    truth = load_soil(TRUTH)
    pts = load_csv(_bed(tmp_path / 'bed.csv', truth, g))
    res = identify(pts, g, _start_soil(tmp_path), FIT)
    assert res.undetermined == []
    want = {'K_s': truth.k_phi, 'n0': truth.n0, 'n1': truth.n1, 'cohesion': truth.cohesion,
            'friction_angle_deg': math.degrees(truth.friction_angle), 'k': truth.k}
    for name, v in want.items():
        assert res.values[name] == pytest.approx(v, rel=1e-3), name
    assert res.rms['F_DP'] < 1e-3 and res.rms['F_N'] < 1e-3
    assert res.corr.shape == (6, 6)
    np.testing.assert_allclose(np.diag(res.corr), 1.0)


def test_parameters_without_influence_are_reported_not_fitted(tmp_path):
    """k_y only acts through the side force of a skidding wheel: with skid = 0
    and no F_S column the data cannot determine it; it keeps the start value."""
    g = _geometry()
    truth = load_soil(TRUTH)
    pts = load_csv(_bed(tmp_path / 'bed.csv', truth, g, columns='slip,sinkage,F_N,F_DP'))
    start = _start_soil(tmp_path)
    res = identify(pts, g, start, ['n0', 'k', 'k_y'])
    assert 'k_y' in res.undetermined and 'k_y' not in res.fitted
    assert res.values['k_y'] == start.k_y
    assert any('k_y' in n and 'not determined' in n for n in res.notes)


def test_cli_writes_a_soil_file_load_soil_accepts(tmp_path):
    from terrasim_ros.cli import main
    g = _geometry()
    bed = _bed(tmp_path / 'bed.csv', load_soil(TRUTH), g, skid=(0.0, 0.2))
    start = _start_soil(tmp_path)
    out = tmp_path / 'identified.yaml'
    assert main(['identify', str(bed), '--rover', 'el_dorado_ii', '--soil-init',
                 str(start.source), '--fit', 'K_s,n0,n1,c,phi,k,k_y', '--out', str(out)]) == 0
    soil = load_soil(out)
    assert soil.k_y == pytest.approx(load_soil(TRUTH).k_y, rel=1e-3)
    assert any('terrasim identify' in s for s in soil.sources)
    assert (tmp_path / 'identified_residuals.png').stat().st_size > 1000
    assert main(['identify', str(bed), '--rover', 'el_dorado_ii', '--soil-init', TRUTH,
                 '--fit', 'K_s,bogus']) == 1


def test_bad_csv_names_the_file_row_and_column(tmp_path):
    p = tmp_path / 'bad.csv'
    p.write_text('slip,sinkage,F_N\n0.1,0.01,50\n')
    with pytest.raises(IdentifyError, match='F_DP'):
        load_csv(p)
    p.write_text('slip,sinkage,F_N,F_DP\n0.1,0.01,50,3\n0.2,abc,50,4\n')
    with pytest.raises(IdentifyError, match='row 3: column sinkage'):
        load_csv(p)


def _noisy_bed(soil, geometry, seed, count=20):
    """The model's own steady points (as _bed) as 1 s means of `count` samples
    with the bench's sensor noise: forces 1 N, moment 0.05 N m, sinkage 1 mm per
    sample (so sqrt(count) less per point)."""
    rng = np.random.default_rng(seed)
    rows = []
    for load in (50.0, 75.0, 100.0):
        for s in np.linspace(-0.2, 0.6, 9):
            rows.append((s, tm.steady_state_sinkage(load=load, slip=float(s), soil=soil,
                                                    **geometry.kwargs())))
    a = np.array(rows)
    n = len(a)
    pts = Points(slip=a[:, 0], sinkage=a[:, 1], F_N=np.zeros(n), F_DP=np.zeros(n),
                 M_R=np.zeros(n), skid=np.zeros(n), F_S=np.full(n, np.nan),
                 W_bar=np.full(n, 75.0), count=np.full(n, float(count)))
    pr = predict(pts, geometry, soil)
    k = 1.0 / math.sqrt(count)
    pts.F_N = pr['F_N'] + rng.normal(0.0, k, n)
    pts.F_DP = pr['F_DP'] + rng.normal(0.0, k, n)
    pts.M_R = pr['M_R'] + rng.normal(0.0, 0.05 * k, n)
    pts.sinkage = pts.sinkage + rng.normal(0.0, 1e-3 * k, n)
    return pts


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_what_is_reported_determined_is_within_ten_percent_at_bench_noise(tmp_path, seed):
    """The honesty of the verdict: at the bench's noise (1 mm sinkage on 4-8 mm,
    where K_s and n0 trade off), every parameter reported determined is within
    10 % of the truth (the ones that are not are not reported), and the soil
    keeps the start values of the others when the data are consistent with them."""
    g = _geometry()
    truth = load_soil(TRUTH)
    want = {'K_s': truth.k_phi, 'n0': truth.n0, 'n1': truth.n1, 'cohesion': truth.cohesion,
            'friction_angle_deg': math.degrees(truth.friction_angle), 'k': truth.k}
    pts = _noisy_bed(truth, g, seed)
    start = _start_soil(tmp_path)
    res = identify(pts, g, start, FIT, sigma_sinkage=1e-3)
    assert res.fitted, res.notes
    for name in res.fitted:
        assert res.values[name] == pytest.approx(want[name], rel=0.10), (name, res.notes)
        assert res.se[name] <= 0.05 * abs(res.values[name]) * 1.0001
    for name in res.undetermined:
        assert res.rel_se[name] > 0.05 or name in ' '.join(res.notes)
        assert res.values[name] == res.initial[name]
    assert set(res.fitted) | set(res.undetermined) == set(res.names)



def _record(bag, wheel_speed, force, duration, soil=TRUTH):
    """A terrasim bag (20 Hz) of El-Dorado II on flat ``soil``, every wheel at
    ``wheel_speed`` rad/s, a horizontal ``force`` (N) on the body."""
    from terrasim_ros import ros_messages as rm
    from terrasim_ros.core.engine import Simulator
    from terrasim_ros.core.terrain import terrain_from_spec
    from terrasim_ros.rosbag import BagWriter
    rover = load_rover('el_dorado_ii')
    sim = Simulator(rover, load_soil(soil), terrain_from_spec('flat'))
    sim.reset(0.0, 0.0, 0.0)
    sim.set_wheel_speeds(np.full(rover.nw, wheel_speed))
    sim.set_external_force(np.array([force, 0.0, 0.0]))
    with BagWriter(bag) as w:
        rm.add_topics(w, [s for s in rm.topic_table(rover.wheel_names, include_tf=False)
                          if s.name != rm.DIAGNOSTICS])
        w.write_message(rm.ROBOT_DESCRIPTION, rm.string_message(rover.urdf_xml), 0)
        for _ in range(int(duration * 20) + 1):
            snap = sim.snapshot()
            for topic, msg in rm.snapshot_messages(snap, include_tf=False):
                w.write_message(topic, msg, rm.to_nanoseconds(snap.time))
            sim.step(10)
    return rover, bag


def test_bag_points_of_a_wheel_travelling_backward_are_in_its_travel_frame(tmp_path):
    """A rover reversing against a load: the windows' wrenches are mirrored into
    the wheels' travel frame, where the forward model predicts them (the raw
    body-frame drawbar pull has the opposite sign)."""
    pytest.importorskip('rosbags.rosbag2')
    from terrasim_ros.analysis.analyze import analyze_bag
    from terrasim_ros.analysis.identify import points_from_bag
    soil = load_soil(TRUTH)
    # the force resists the reversing rover; its slip-sinkage develops over
    # wheel travel (docs/engine.md, "Slip-sinkage"), so the windows start at 6 s
    rover, bag = _record(tmp_path / 'reverse', -1.0, 30.0, 9.0)
    series = analyze_bag(bag, terrain='flat', progress=False).series
    late = series['t'] >= 6.0
    for wname in rover.wheel_names:
        assert np.all(series[f'dir_{wname}'][late] == -1.0)
    raw_fdp = np.mean([series[f'fdp_{wn}'][late].mean() for wn in rover.wheel_names])
    pts = points_from_bag(bag, terrain='flat', t_min=6.0)
    assert len(pts) >= 8
    assert raw_fdp < -2.0 and np.all(pts.F_DP > 2.0) and np.all(pts.slip > 0.0)
    pr = predict(pts, _geometry(), soil)
    np.testing.assert_allclose(pts.F_DP, pr['F_DP'], atol=0.3)
    np.testing.assert_allclose(pts.M_R, pr['M_R'], atol=0.03)
    np.testing.assert_allclose(pts.F_N, pr['F_N'], atol=1.0)


def test_bag_windows_slower_than_the_engines_rest_regularisation_are_left_out(tmp_path):
    """dry_sand_lll against a 30 N load: a steady slip of 0.73 at a wheel-centre
    speed of 0.027 m/s, below 2 x the slip-regularising speed (0.04 m/s), where
    the engine blends its tangential forces toward static friction (its F_DP
    there exceeds the model's by 0.5-1 N); points_from_bag leaves such windows
    out unless told otherwise."""
    pytest.importorskip('rosbags.rosbag2')
    from terrasim_ros.analysis.identify import points_from_bag
    _, bag = _record(tmp_path / 'slow', 1.0, -30.0, 9.0, soil='dry_sand_lll')
    with pytest.raises(IdentifyError, match='no steady window'):
        points_from_bag(bag, terrain='flat', t_min=6.0)
    pts = points_from_bag(bag, terrain='flat', t_min=6.0, min_speed=0.0)
    assert len(pts) >= 8 and np.all(pts.slip > 0.6)
