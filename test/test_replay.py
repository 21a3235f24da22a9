"""terrasim replay: a terrasim bag replayed with its own rover, soil and terrain is
reproduced exactly (the engine is deterministic); another soil is not."""
import json

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytest.importorskip('rosbags.rosbag2')

from terrasim_ros.analysis.analyze import analyze_bag  # noqa: E402
from terrasim_ros.analysis.replay import replay_bag  # noqa: E402


@pytest.fixture(scope='module')
def quick_bag(tmp_path_factory):
    from terrasim_ros.core.scenario import load_scenario
    from terrasim_ros.headless import run_scenario
    out = tmp_path_factory.mktemp('replay') / 'quick'
    run_scenario(load_scenario('quick'), out, progress=False, plots=False)
    return out


def test_replay_with_the_recording_model_reproduces_the_bag(quick_bag, tmp_path):
    res = replay_bag(quick_bag, terrain='flat', soil='toyoura_flat', out_dir=tmp_path)
    m = res.metrics
    assert res.error is None and m['samples'] == m['samples_recorded'] == 51
    assert m['max_position_error'] < 1e-9
    assert m['max_abs_heading_error'] < 1e-9
    assert max(m['slip_rms_error'].values()) < 1e-9
    assert m['distance_recorded'] > 0.05
    assert json.loads((tmp_path / 'replay.json').read_text())['samples'] == 51
    assert (tmp_path / 'replay.png').stat().st_size > 1000
    # the simulated run's bag analyses like the original
    a = analyze_bag(tmp_path / 'sim_bag', terrain='flat', progress=False)
    b = analyze_bag(quick_bag, terrain='flat', progress=False)
    np.testing.assert_allclose(a.series['slip_wheel_1'], b.series['slip_wheel_1'], atol=1e-9)


def test_replay_with_another_soil_departs_from_the_bag(quick_bag, tmp_path):
    from terrasim_ros.cli import main
    assert main(['replay', str(quick_bag), '--terrain', 'flat', '--soil', 'dry_sand_lll',
                 '--out', str(tmp_path), '--no-bag']) == 0
    m = json.loads((tmp_path / 'replay.json').read_text())
    assert m['final_position_error'] > 1e-3
    assert max(m['slip_rms_error'].values()) > 1e-2
    assert not (tmp_path / 'sim_bag').exists()
