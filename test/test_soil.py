"""Soil files: shipped values against the papers, and one test per validation error."""
import dataclasses
import math

import pytest
import yaml

from terrasim_ros.core.soil import Soil, SoilFileError, load_soil
from terrasim_ros.paths import config_dir

SHIPPED = ('toyoura_flat', 'toyoura_slope', 'dry_sand_lll', 'lunar_regolith', 'hit_lss1')

VALID = {
    'description': 'test soil',
    'sources': ['a source'],
    'K_s': 1.0e6,
    'n0': 0.7, 'n1': 0.5,
    'cohesion': 10.0,
    'friction_angle_deg': 30.0,
    'k': 0.01, 'k_y': 0.02,
    'density': 1500.0,
    'c_P1': -0.2, 'c_P2': 0.5, 'c_P3': -0.3, 'c_M': 0.3,
}


def write(tmp_path, data, name='soil.yaml'):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return path


def expect_error(tmp_path, data, field):
    path = write(tmp_path, data)
    with pytest.raises(SoilFileError) as info:
        load_soil(path)
    message = str(info.value)
    assert str(path) in message
    assert repr(field) in message or field in message
    return message


def test_shipped_soils_list_matches_config():
    assert sorted(p.stem for p in (config_dir() / 'soils').glob('*.yaml')) == sorted(SHIPPED)


@pytest.mark.parametrize('name', SHIPPED)
def test_shipped_soils_load_with_sources(name):
    soil = load_soil(name)
    assert soil.name == name
    assert soil.sources and all(len(s) > 20 for s in soil.sources)
    assert soil.source.name == f'{name}.yaml'


@pytest.mark.colcon
def test_toyoura_values_are_the_papers():
    flat = load_soil('toyoura_flat')
    slope = load_soil('toyoura_slope')
    for soil in (flat, slope):
        assert soil.modulus_given == 'K_s'
        assert soil.pressure_modulus(0.1) == 1796e3 and soil.pressure_modulus(0.3) == 1796e3
        assert soil.cohesion == 24.5
        assert soil.friction_angle == pytest.approx(math.radians(35.75), rel=1e-15)
        assert soil.k == pytest.approx(10.45e-3, rel=1e-15)
        assert soil.k_y == pytest.approx(19e-3, rel=1e-15)
        assert soil.n1 == 0.72
        assert soil.density > 0
    assert (slope.n0, slope.c_P1, slope.c_P2, slope.c_P3, slope.c_M) == (0.66, -0.379, 0.616, -0.448, 0.214)
    assert (flat.n0, flat.c_P1, flat.c_P2, flat.c_P3, flat.c_M) == (0.63, -0.276, 0.633, -0.304, 0.354)


def test_bekker_soils_form_ks_from_width():
    sand = load_soil('dry_sand_lll')
    assert sand.modulus_given == 'bekker'
    # Wong (2008): k_c = 0.99 kN/m^(n+1), k_phi = 1528.43 kN/m^(n+2)
    assert sand.pressure_modulus(0.2) == pytest.approx(990.0 / 0.2 + 1528.43e3, rel=1e-15)
    lunar = load_soil('lunar_regolith')
    assert lunar.pressure_modulus(0.1) == pytest.approx(1400.0 / 0.1 + 820e3, rel=1e-15)


def test_soil_is_frozen():
    soil = load_soil('toyoura_flat')
    with pytest.raises(dataclasses.FrozenInstanceError):
        soil.cohesion = 1.0


def test_valid_mapping_loads(tmp_path):
    soil = load_soil(write(tmp_path, VALID))
    assert isinstance(soil, Soil) and soil.name == 'soil' and soil.k_phi == 1.0e6 and soil.k_c == 0.0


def test_optional_corrections_default_to_zero(tmp_path):
    data = {k: v for k, v in VALID.items() if not k.startswith('c_')}
    soil = load_soil(write(tmp_path, data))
    assert (soil.c_P1, soil.c_P2, soil.c_P3, soil.c_M) == (0.0, 0.0, 0.0, 0.0)


def test_unknown_name_is_file_not_found():
    with pytest.raises(FileNotFoundError, match='no_such_soil'):
        load_soil('no_such_soil')


def test_missing_path_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_soil(tmp_path / 'absent' / 'x.yaml')


def test_invalid_yaml(tmp_path):
    path = write(tmp_path, 'k: [1, 2\n')
    with pytest.raises(SoilFileError, match='invalid YAML') as info:
        load_soil(path)
    assert str(path) in str(info.value)


def test_top_level_not_a_mapping(tmp_path):
    path = write(tmp_path, '- 1\n- 2\n')
    with pytest.raises(SoilFileError, match='mapping'):
        load_soil(path)


def test_unknown_key(tmp_path):
    expect_error(tmp_path, {**VALID, 'kphi': 3.0}, 'kphi')


@pytest.mark.parametrize('field', ['description', 'sources', 'n0', 'n1', 'cohesion',
                                   'friction_angle_deg', 'k', 'k_y', 'density'])
def test_missing_required_field(tmp_path, field):
    data = dict(VALID)
    del data[field]
    assert 'missing' in expect_error(tmp_path, data, field)


def test_non_number(tmp_path):
    expect_error(tmp_path, {**VALID, 'cohesion': '24.5 Pa'}, 'cohesion')


def test_boolean_is_not_a_number(tmp_path):
    expect_error(tmp_path, {**VALID, 'k': True}, 'k')


def test_non_finite(tmp_path):
    expect_error(tmp_path, {**VALID, 'density': float('inf')}, 'density')


def test_nan(tmp_path):
    expect_error(tmp_path, {**VALID, 'n1': float('nan')}, 'n1')


def test_sources_empty(tmp_path):
    expect_error(tmp_path, {**VALID, 'sources': []}, 'sources')


def test_description_not_string(tmp_path):
    expect_error(tmp_path, {**VALID, 'description': 3}, 'description')


def test_name_not_string(tmp_path):
    expect_error(tmp_path, {**VALID, 'name': 7}, 'name')


def test_both_ks_and_bekker(tmp_path):
    expect_error(tmp_path, {**VALID, 'k_c': 1.0, 'k_phi': 2.0}, 'K_s')


def test_neither_ks_nor_bekker(tmp_path):
    data = dict(VALID)
    del data['K_s']
    expect_error(tmp_path, data, 'k_c')


def test_only_half_of_bekker_pair(tmp_path):
    data = dict(VALID)
    del data['K_s']
    expect_error(tmp_path, {**data, 'k_c': 100.0}, 'k_phi')


def test_ks_not_positive(tmp_path):
    expect_error(tmp_path, {**VALID, 'K_s': 0.0}, 'K_s')


def test_kc_negative(tmp_path):
    data = {k: v for k, v in VALID.items() if k != 'K_s'}
    expect_error(tmp_path, {**data, 'k_c': -1.0, 'k_phi': 1e6}, 'k_c')


def test_kphi_negative(tmp_path):
    data = {k: v for k, v in VALID.items() if k != 'K_s'}
    expect_error(tmp_path, {**data, 'k_c': 1.0, 'k_phi': -1e6}, 'k_phi')


def test_bekker_both_zero(tmp_path):
    data = {k: v for k, v in VALID.items() if k != 'K_s'}
    expect_error(tmp_path, {**data, 'k_c': 0.0, 'k_phi': 0.0}, 'k_phi')


def test_n0_not_positive(tmp_path):
    expect_error(tmp_path, {**VALID, 'n0': 0.0}, 'n0')


def test_exponent_negative_at_full_slip(tmp_path):
    expect_error(tmp_path, {**VALID, 'n0': 0.5, 'n1': -0.6}, 'n1')


def test_cohesion_negative(tmp_path):
    expect_error(tmp_path, {**VALID, 'cohesion': -1.0}, 'cohesion')


@pytest.mark.parametrize('angle', [0.0, 90.0, -10.0, 120.0])
def test_friction_angle_out_of_range(tmp_path, angle):
    assert '(0, 90)' in expect_error(tmp_path, {**VALID, 'friction_angle_deg': angle},
                                     'friction_angle_deg')


def test_shear_modulus_not_positive(tmp_path):
    expect_error(tmp_path, {**VALID, 'k': 0.0}, 'k')


def test_lateral_shear_modulus_not_positive(tmp_path):
    expect_error(tmp_path, {**VALID, 'k_y': -0.01}, 'k_y')


def test_density_not_positive(tmp_path):
    expect_error(tmp_path, {**VALID, 'density': 0.0}, 'density')


def test_drawbar_factor_not_positive_over_slip_range(tmp_path):
    expect_error(tmp_path, {**VALID, 'c_P1': -0.5, 'c_P2': 0.6}, 'c_P2')


def test_c_p3_out_of_range(tmp_path):
    expect_error(tmp_path, {**VALID, 'c_P3': 1.0}, 'c_P3')


def test_c_m_out_of_range(tmp_path):
    expect_error(tmp_path, {**VALID, 'c_M': -1.5}, 'c_M')


def test_yaml_exponent_without_sign_is_a_float(tmp_path):
    # PyYAML's YAML 1.1 resolver reads 1796.0e3 as a string; the shared loader
    # (core/yamlio.py) reads it as YAML 1.2 and ROS parameter files do
    base = yaml.safe_dump({**VALID, 'K_s': 1.0})
    a = load_soil(write(tmp_path, base.replace('K_s: 1.0', 'K_s: 1796.0e3'), 'a.yaml'))
    b = load_soil(write(tmp_path, base.replace('K_s: 1.0', 'K_s: 1796000.0'), 'b.yaml'))
    assert a == dataclasses.replace(b, source=a.source, name=a.name)


def test_duplicate_key_is_rejected_naming_both_lines(tmp_path):
    text = yaml.safe_dump(VALID) + 'K_s: 2.0\n'
    with pytest.raises(SoilFileError, match=r"duplicate key 'K_s' on line \d+ \(first on line \d+\)"):
        load_soil(write(tmp_path, text))
