"""Honest input contracts (issue 13): files, YAML and numbers are what they claim to be."""
import struct
import zlib

import numpy as np
import pytest

from terrasim_ros.core.dem_io import BYTES_PER_CELL
from terrasim_ros.core.terrain import DEMDataError, load_dem


def _png(path, w, h, rows, *, depth=8):
    """A greyscale PNG whose header says ``w`` x ``h`` and whose zlib stream holds ``rows`` rows."""
    def chunk(kind, data):
        return (struct.pack('>I', len(data)) + kind + data
                + struct.pack('>I', zlib.crc32(kind + data) & 0xffffffff))
    line = b'\0' + bytes(w * depth // 8)
    png = (b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', w, h, depth, 0, 0, 0, 0))
           + chunk(b'IDAT', zlib.compress(line * rows)) + chunk(b'IEND', b''))
    path.write_bytes(png)
    side = path.with_suffix('.yaml')
    side.write_text(f'image: {path.name}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n'
                    'min_height: 0.0\nmax_height: 1.0\n')
    return side


@pytest.mark.parametrize('depth', [8, 16])
def test_truncated_png_is_invalid_data(tmp_path, depth):
    side = _png(tmp_path / 'short.png', 400, 400, 3, depth=depth)
    with pytest.raises(DEMDataError, match=r'truncated image.*3 of 400 rows'):
        load_dem(side)


def test_complete_png_of_the_same_header_loads(tmp_path):
    # the reference: the same writer with all rows present is accepted
    dem = load_dem(_png(tmp_path / 'full.png', 40, 30, 30))
    assert dem.shape == (30, 40) and np.all(dem.heights == 0.0)


def test_png_with_more_data_than_its_header_is_invalid(tmp_path):
    with pytest.raises(DEMDataError, match='longer than its header'):
        load_dem(_png(tmp_path / 'long.png', 40, 30, 31))


def test_memory_budget_is_checked_from_the_header_before_decoding(tmp_path):
    # 4000 x 4000 declared, 3 rows of data: the budget rejects it before any inflation
    side = _png(tmp_path / 'big.png', 4000, 4000, 3)
    budget = 4000 * 4000 * BYTES_PER_CELL - 1
    with pytest.raises(DEMDataError, match=f'over the memory budget max_bytes={budget}'):
        load_dem(side, max_bytes=budget)
    with pytest.raises(DEMDataError, match='truncated image'):   # within budget: the data check
        load_dem(side, max_bytes=budget + 1)


# ----------------------------------------------------------------------------- YAML

SCENARIO = """\
rover: el_dorado_ii
soil: toyoura_flat
terrain: flat
duration: {duration}
inputs:
  schedule:
    - body_twist: {{vx: 0.1, wz: 0.0}}
"""


def test_scenario_duplicate_key_error_is_one_line(tmp_path):
    from terrasim_ros.core.scenario import ScenarioError, load_scenario
    path = tmp_path / 'dup.yaml'
    path.write_text(SCENARIO.format(duration=4.0) + 'duration: 5\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    text = str(info.value)
    assert '\n' not in text and str(path) in text
    assert "duplicate key 'duration' on line 8 (first on line 4)" in text, text


def test_yaml_float_forms_are_floats_everywhere(tmp_path):
    from terrasim_ros.core.scenario import ScenarioError, load_scenario
    from terrasim_ros.core.yamlio import load_yaml
    data = load_yaml('a: 1.0e12\nb: 1e-3\nc: 1E6\nd: .5\ne: -2.\nf: 12\ng: .inf\nh: 1.0e+3\n')
    assert data == {'a': 1.0e12, 'b': 1e-3, 'c': 1e6, 'd': 0.5, 'e': -2.0, 'f': 12,
                    'g': float('inf'), 'h': 1e3}
    assert isinstance(data['f'], int) and isinstance(data['c'], float)
    path = tmp_path / 'short.yaml'
    path.write_text(SCENARIO.format(duration='4.0e0'))
    assert load_scenario(path).duration == 4.0
    path.write_text(SCENARIO.format(duration='1.0e12'))     # read as a number: the guard names itself
    with pytest.raises(ScenarioError, match=r'duration.*exceeds max_duration = 86400 s'):
        load_scenario(path)
    path.write_text(SCENARIO.format(duration='1.0e5') + 'max_duration: 2.0e5\n')
    assert load_scenario(path).duration == 1.0e5


def test_rover_yaml_duplicate_key_is_rejected(tmp_path):
    import shutil
    from terrasim_ros.core.rover import RoverFileError, load_rover
    from terrasim_ros.paths import config_dir
    src = config_dir() / 'rovers'
    shutil.copy(src / 'el_dorado_ii.urdf', tmp_path / 'el_dorado_ii.urdf')
    text = (src / 'el_dorado_ii.yaml').read_text()
    (tmp_path / 'ok.yaml').write_text(text)
    assert load_rover(tmp_path / 'ok.yaml').name == 'el_dorado_ii'     # the copy itself loads
    (tmp_path / 'dup.yaml').write_text(text + '\ndrive: skid_steer\n')
    with pytest.raises(RoverFileError, match="duplicate key 'drive' on line"):
        load_rover(tmp_path / 'dup.yaml')


def test_yaml_merge_keys_may_be_overridden():
    from terrasim_ros.core.yamlio import load_yaml
    data = load_yaml('base: &b {x: 1, y: 2}\nother:\n  <<: *b\n  y: 3\n')
    assert data['other'] == {'x': 1, 'y': 3}


def test_scenario_terrain_accepts_package_urls(tmp_path):
    from terrasim_ros.core.scenario import ScenarioError, load_scenario
    from terrasim_ros.core.terrain import terrain_from_spec
    from terrasim_ros.paths import config_dir
    url = 'package://terrasim_ros/config/terrains/bumps.asc'
    path = tmp_path / 'pkg.yaml'
    path.write_text(SCENARIO.format(duration=1.0).replace('terrain: flat', f'terrain: {url}'))
    sc = load_scenario(path)
    assert sc.terrain == str(config_dir() / 'terrains' / 'bumps.asc')
    assert np.array_equal(terrain_from_spec(sc.terrain).heights, terrain_from_spec(url).heights)
    path.write_text(SCENARIO.format(duration=1.0).replace(
        'terrain: flat', 'terrain: package://terrasim_ros/config/terrains/none.asc'))
    with pytest.raises(ScenarioError, match='terrain.*not found'):
        load_scenario(path)


# ----------------------------------------------------------------------------- commands, poses

@pytest.mark.parametrize('rover', ['el_dorado_ii', 'rocker_bogie_6w'])
def test_clamped_twist_saturates_every_wheel_like_the_unclamped_one(rover):
    """Clamping cmd_vel to twist_limits changes nothing the motors would not clip anyway."""
    import warnings
    from terrasim_ros.core.engine import Simulator
    from terrasim_ros.node_commands import clamp_twist, twist_limits
    sim = Simulator(rover, 'toyoura_flat', 'flat')
    m = sim.model
    max_speed = np.array([w.max_speed for w in m.wheels])
    limits = twist_limits(np.asarray(m.wheel_position_nominal)[:, :2], m.wheel_shearing_radius,
                          max_speed)
    for vx, wz in ((1e308, 0.0), (-1e308, 0.0), (0.0, 1e308), (1e308, -1e308), (5.0, 50.0)):
        (cx, cz), n = clamp_twist(vx, wz, *limits)
        assert n == int(abs(vx) > limits[0]) + int(abs(wz) > limits[1])
        with warnings.catch_warnings():
            warnings.simplefilter('error')        # no overflow on the clamped values
            sim.set_body_twist(cx, cz)
            # the wheel spin rates the twist maps to (set_body_twist ramps toward them)
            w, _ = sim.wheel_commands_for_twist(cx, cz)
        assert np.all(np.isfinite(w))
        # every wheel beyond its limit, with the sign the unclamped twist gives
        ref = (np.sign(vx) - np.sign(wz) * np.sign(np.asarray(m.wheel_position_nominal)[:, 1])
               * (abs(wz) > 0))
        sat = np.abs(w) >= max_speed - 1e-9
        assert np.all(sat | (np.abs(ref) < 1e-12)), (vx, wz, w)


def test_pose_bounds_in_scenarios(tmp_path):
    from terrasim_ros.core.scenario import ScenarioError, load_scenario
    path = tmp_path / 'pose.yaml'
    for pose, key in (('{x: 1.0e15}', 'initial_pose.x'), ('{y: -1.0e7}', 'initial_pose.y'),
                      ('{yaw: 1.0e308}', 'initial_pose.yaw')):
        path.write_text(SCENARIO.format(duration=1.0) + f'initial_pose: {pose}\n')
        with pytest.raises(ScenarioError) as info:
            load_scenario(path)
        assert info.value.key == key
    path.write_text(SCENARIO.format(duration=1.0) + 'initial_pose: {x: 1.0e5, yaw: 6.0}\n')
    assert load_scenario(path).initial_pose.x == 1.0e5
