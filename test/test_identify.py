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
