"""Interrupts at any instant of ``terrasim run`` (issue 13), under CPU load.

Busy processes occupy every core while SIGINT or SIGTERM is sent to a
``terrasim run`` child at many instants: during start-up, set-up, the steps and
bag writes, the summary and the plots.  Whatever the instant, either nothing
was started (the signal came before the run began: no bag directory) or the
bag, metadata.yaml and summary.json are complete and consistent with each
other.  No timing assertions: the instants only spread the signals out.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from mcap.reader import make_reader  # noqa: E402

from terrasim_ros.rosbag import read_metadata  # noqa: E402

pytestmark = [pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def cpu_load():
    """One busy process per core for the module's tests."""
    procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
             for _ in range(os.cpu_count() or 1)]
    yield len(procs)
    for p in procs:
        p.kill()
        p.wait()


def _check_consistent(out: Path, code: int, sig):
    if not out.exists():            # the signal came before the run began (even before
        assert code in (1, 130, 143, -sig), code   # Python's start-up: 1, 'init_import_site')
        return 'before'
    assert code in (130, 143, 0), code
    meta = read_metadata(out)
    summary = json.loads((out / 'summary.json').read_text())
    files = sorted(out.glob('*.mcap'))
    assert len(files) == 1
    with open(files[0], 'rb') as f:
        reader = make_reader(f)
        stats = reader.get_summary().statistics       # the file has its footer
        odom_ids = {c.id for c in reader.get_summary().channels.values() if c.topic == '/odom'}
        odom_times = [m.log_time for _, ch, m in reader.iter_messages() if ch.id in odom_ids]
    assert stats.message_count == meta['message_count'] == summary['messages']
    assert len(odom_times) == summary['samples'] >= 1
    assert odom_times[-1] == round(summary['duration'] * 1e9)
    for rel in summary['plots']:
        assert (out / rel).is_file()
    if code == 0:
        assert summary['interrupted'] is False
        return 'finished'
    assert summary['interrupted'] is True
    assert summary['signal'] == signal.Signals(sig).name
    assert code == (130 if sig == signal.SIGINT else 143)
    assert summary['plots'] == []
    return 'interrupted'


def _mcap_size(out):
    files = list(out.glob('*.mcap')) if out.exists() else []
    return files[0].stat().st_size if files else 0


def _grown(out, state, nbytes):
    """True once the bag is ``nbytes`` past its size when first seen (set-up writes)."""
    size = _mcap_size(out)
    if size and 'first' not in state:
        state['first'] = size
    return 'first' in state and size > state['first'] + nbytes


#: When to send the signal: (scenario duration s, name, condition(out, state)).
#: Conditions follow the run's own progress, so the instants are the same
#: phases however slow the machine is.
INSTANTS = [
    (600.0, 'at start-up', lambda out, st: True),
    (600.0, 'during imports', lambda out, st: time.monotonic() - st['t0'] > 1.0),
    (600.0, 'as the bag appears', lambda out, st: out.exists()),
    (600.0, 'at the first bag bytes', lambda out, st: _mcap_size(out) > 0),
    (600.0, 'during the first steps', lambda out, st: _grown(out, st, 20_000)),
    (600.0, 'after many steps', lambda out, st: _grown(out, st, 400_000)),
    (1.0, 'while the summary is written', lambda out, st: (out / 'summary.json.tmp').exists()
        or (out / 'summary.json').exists()),
    (1.0, 'during the plots', lambda out, st: (out / 'plots').exists()),
]


def test_interrupts_at_many_instants_under_load(tmp_path, ros_env, cpu_load):
    text = (REPO / 'config' / 'scenarios' / 'quick.yaml').read_text()
    outcomes = []
    for i, (duration, instant, condition) in enumerate(INSTANTS):
        sig = (signal.SIGINT, signal.SIGTERM)[i % 2]     # both signals, every phase pair
        scn = tmp_path / f'run{i}.yaml'
        scn.write_text(text.replace('duration: 1.0', f'duration: {duration}'))
        out = tmp_path / f'bag{i}'
        args = [sys.executable, '-m', 'terrasim_ros.cli', 'run', str(scn), '--out', str(out),
                '--no-progress'] + (['--no-plots'] if duration > 100 else [])
        proc = subprocess.Popen(args, env=ros_env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE)
        state = {'t0': time.monotonic()}
        try:
            deadline = time.monotonic() + 300
            while proc.poll() is None and not condition(out, state) \
                    and time.monotonic() < deadline:
                time.sleep(0.005)
            if proc.poll() is None:
                proc.send_signal(sig)
            _, err = proc.communicate(timeout=300)
        finally:
            if proc.poll() is None:
                proc.kill()
        try:
            outcomes.append((instant, _check_consistent(out, proc.returncode, sig)))
        except AssertionError as exc:
            raise AssertionError(f'{signal.Signals(sig).name} {instant} (duration {duration} s): '
                                 f'{exc}\n{err.decode(errors="replace")[-3000:]}') from None
    # the phases were really hit: the stepping runs were interrupted, not finished
    assert all(o == 'interrupted' for _, o in outcomes[4:6]), outcomes
