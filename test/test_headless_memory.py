"""Bounded memory of headless runs (issue 13): streamed samples, incremental summary."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from terrasim_ros import headless  # noqa: E402
from terrasim_ros.core.scenario import load_scenario  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def test_incremental_summary_equals_the_numpy_summary_of_the_series(tmp_path):
    result = headless.run_scenario(load_scenario('quick'), tmp_path / 'bag', progress=False,
                                   plots=False, keep_series=True)
    s = result.summary
    ref = headless.summarize(result.series, result.final, scenario=result.scenario,
                             dt=s['dt'], steps=s['steps'], wall_time=s['wall_time'],
                             interrupted=False, error=None, goal_reached=s['goal_reached'],
                             message_count=s['messages'])
    assert s['samples'] == ref['samples'] == len(result.series.time) > 10
    assert s['distance'] == pytest.approx(ref['distance'], rel=1e-12)
    assert s['displacement'] == pytest.approx(ref['displacement'], rel=1e-12, abs=1e-15)
    for wheel, values in ref['wheels'].items():
        for key, v in values.items():
            assert s['wheels'][wheel][key] == pytest.approx(v, rel=1e-12, abs=1e-15), (wheel, key)
    streamed = headless.run_scenario(load_scenario('quick'), tmp_path / 'bag2', progress=False,
                                     plots=False, keep_series=False)
    assert streamed.series is None
    for key in ('samples', 'distance', 'displacement', 'wheels', 'final_pose', 'messages'):
        assert streamed.summary[key] == s[key], key


def _peak_rss(tmp_path, ros_env, duration, name):
    text = (REPO / 'config' / 'scenarios' / 'quick.yaml').read_text()
    scn = tmp_path / f'{name}.yaml'
    scn.write_text(text.replace('duration: 1.0', f'duration: {duration}'))
    out = tmp_path / name
    proc = subprocess.Popen([sys.executable, '-m', 'terrasim_ros.cli', 'run', str(scn), '--out',
                             str(out), '--no-plots', '--no-progress', '--publish-rate', '200'],
                            env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    assert proc.returncode == 0, proc.stderr.read().decode()[-2000:]
    samples = json.loads((out / 'summary.json').read_text())['samples']
    return usage.ru_maxrss * 1024, samples


@pytest.mark.slow
def test_peak_memory_does_not_grow_with_the_duration(tmp_path, ros_env):
    """5 s vs 25 s at 200 samples/s: 4000 more samples.  Keeping them (the old
    design, about 7.3 kB each) would add about 29 MB; streaming adds nothing
    but noise (a few MB allowed)."""
    short, n_short = _peak_rss(tmp_path, ros_env, 5.0, 'short')
    long, n_long = _peak_rss(tmp_path, ros_env, 25.0, 'long')
    assert n_long - n_short >= 3900
    assert long - short < 8 * 2**20, (short, long)
