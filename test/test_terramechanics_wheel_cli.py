"""The ``terrasim wheel`` tool: output consistent with the model, plot written, errors."""
import math

import numpy as np
import pytest

from terrasim_ros.cli import main
from terrasim_ros.core.soil import load_soil
from terrasim_ros.core.terramechanics import wheel_soil_forces

GEOM_ARGS = ['--radius', '0.09', '--width', '0.11', '--lug-height', '0.005']


def rows(text):
    out = []
    for line in text.splitlines():
        parts = line.split()
        try:
            out.append([float(p) for p in parts])
        except ValueError:
            continue
    return out


def test_table_is_steady_state(capsys):
    code = main(['wheel', '--soil', 'toyoura_flat', '--load', '60', '--slips', '0,0.2,0.5',
                 '--skids', '0,10', *GEOM_ARGS])
    assert code == 0
    table = rows(capsys.readouterr().out)
    assert [r[0] for r in table] == [0.0, 0.2, 0.5]
    soil = load_soil('toyoura_flat')
    for s, z_mm, theta1_deg, f_dp, f_dp_w, m_r, fs0, fs10 in table:
        f = wheel_soil_forces(sinkage=np.array([z_mm / 1e3] * 2), slip=np.array([s] * 2),
                              skid=np.radians([0.0, 10.0]), radius=0.09, width=0.11,
                              lug_height=0.005, shearing_radius=0.0925, deformation_radius=0.0925,
                              soil=soil, mean_normal_force=60.0)
        # printed to 3 decimals in mm: the load is carried to that resolution
        assert f.normal[0] == pytest.approx(60.0, rel=2e-3)
        assert theta1_deg == pytest.approx(math.degrees(math.acos(1 - z_mm / 1e3 / 0.09)), abs=2e-3)
        assert f_dp == pytest.approx(f.drawbar_pull[0], rel=5e-3, abs=5e-3)
        assert f_dp_w == pytest.approx(f_dp / 60.0, abs=1e-4)
        assert m_r == pytest.approx(f.resistance_moment[0], rel=5e-3)
        assert fs0 == 0.0 and fs10 < 0
    # slip-sinkage: sinkage grows with slip
    assert table[0][1] < table[1][1] < table[2][1]


def test_rover_first_wheel_and_plot(tmp_path, capsys):
    rover = pytest.importorskip('terrasim_ros.core.rover')
    model = rover.load_rover('el_dorado_ii')
    png = tmp_path / 'wheel.png'
    code = main(['wheel', '--soil', 'toyoura_flat', '--rover', 'el_dorado_ii', '--load', '50',
                 '--slips', '0,0.3', '--plot', str(png)])
    out = capsys.readouterr().out
    assert code == 0
    assert f'r = {model.wheels[0].radius:g} m' in out and 'plot written' in out
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 10_000


def test_default_load_is_weight_per_wheel(capsys):
    rover = pytest.importorskip('terrasim_ros.core.rover')
    model = rover.load_rover('el_dorado_ii')
    assert main(['wheel', '--rover', 'el_dorado_ii', '--slips', '0.1']) == 0
    from terrasim_ros.core.dynamics import GRAVITY   # the default is the engine's g
    weight = model.total_mass * abs(GRAVITY[2]) / len(model.wheels)
    assert f'load W = {weight:.6g} N' in capsys.readouterr().out


def test_load_beyond_capacity_is_reported(capsys):
    code = main(['wheel', '--load', '1e6', '--slips', '0,0.5', *GEOM_ARGS])
    captured = capsys.readouterr()
    assert code == 1
    assert captured.out.count('load exceeds the capacity') == 2


def test_missing_geometry_is_an_error(capsys):
    assert main(['wheel', '--load', '50', '--width', '0.1']) == 1
    assert '--radius is required' in capsys.readouterr().err


def test_missing_load_is_an_error(capsys):
    assert main(['wheel', *GEOM_ARGS]) == 1
    assert '--load is required' in capsys.readouterr().err


def test_bad_slip_list_is_an_error(capsys):
    with pytest.raises(SystemExit):
        main(['wheel', '--load', '50', '--slips', '0,abc', *GEOM_ARGS])
    assert main(['wheel', '--load', '50', '--slips', '0,1.5', *GEOM_ARGS]) == 1
    assert '--slips' in capsys.readouterr().err


def test_unknown_soil_is_an_error(capsys):
    assert main(['wheel', '--soil', 'no_such_soil', '--load', '50', *GEOM_ARGS]) == 1
    assert 'no_such_soil' in capsys.readouterr().err
