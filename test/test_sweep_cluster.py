"""terrasim sweep on real Dask clusters, across processes, as users run it.

- a ``dask scheduler`` and two ``dask worker`` processes started here on
  127.0.0.1 (random ports; the scheduler writes its address to a scheduler
  file; no dashboards), always torn down;
- the same small sweep run by the CLI on its local cluster (the reference)
  and through ``--scheduler``: equal row for row (every column but the
  ``exec_*`` ones, which say where and how long a run took);
- a worker SIGKILLed mid-sweep: every run has exactly one row, equal to the
  reference;
- SIGINT to the CLI mid-sweep: exit 130, no table, complete parts only;
  ``--resume`` skips those and completes a table equal to the reference.

Runs are 1.5 s simulated each; every wait has a generous timeout and no
assertion depends on how fast anything ran.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from terrasim_ros.sweep import table as tbl

pytestmark = pytest.mark.slow

SPEC = {
    'name': 'cluster_test',
    'rover': 'el_dorado_ii',
    'soil': ['toyoura_slope', {'base': 'dry_sand_lll', 'label': 'sand_u',
                               'vary': {'friction_angle_deg': {'normal': [28, 2]}}}],
    'terrain': {'slope_deg': [0, 8], 'direction': ['uphill', 'across'],
                'rough_seed': [0]},
    'duration': 1.5,
    'goal_distance': 0.05,
}
N_RUNS = 2 * 2 * 2


def cli(*args):
    return [sys.executable, '-m', 'terrasim_ros.cli', 'sweep', *map(str, args)]


def run_cli(*args, timeout=900):
    proc = subprocess.run(cli(*args), capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def wait_for(cond, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


def n_parts(out):
    d = Path(out) / tbl.PARTS
    return len(list(d.glob('part-*.parquet'))) if d.is_dir() else 0


def stop(proc):
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=20)


@pytest.fixture(scope='module')
def spec_file(tmp_path_factory):
    path = tmp_path_factory.mktemp('spec') / 'cluster_test.yaml'
    path.write_text(yaml.safe_dump(SPEC), encoding='utf-8')
    return path


@pytest.fixture(scope='module')
def reference(spec_file, tmp_path_factory):
    """The sweep on the CLI's own local cluster (two worker processes)."""
    out = tmp_path_factory.mktemp('local') / 'out'
    proc = run_cli(spec_file, '--out', out, '--workers', 2, '--no-dashboard', '--no-progress')
    assert 'dashboard: disabled' in proc.stdout
    rows, meta = tbl.read_table(out)
    assert len(rows) == N_RUNS
    assert meta['runs'] == N_RUNS and meta['spec'] == spec_file.read_text()
    assert meta['versions']['client']['dask'] and len(meta['versions']['workers']) == 2
    assert (out / 'mobility_map.png').stat().st_size > 0
    assert (out / 'distributions.png').stat().st_size > 0
    return rows


class DaskCluster:
    """``dask scheduler`` + ``dask worker`` processes on 127.0.0.1."""

    def __init__(self, directory: Path):
        self.dir = directory
        self.file = directory / 'scheduler.json'
        self.procs = {}
        env = dict(os.environ, PYTHONUNBUFFERED='1')
        self.env = env
        self.scheduler = self._start('scheduler', [
            sys.executable, '-m', 'dask', 'scheduler', '--host', '127.0.0.1', '--port', '0',
            '--no-dashboard', '--scheduler-file', str(self.file)])
        wait_for(lambda: self.file.is_file() and self.file.stat().st_size > 0, 120,
                 'the scheduler file')
        wait_for(self._address_ready, 60, 'the scheduler address')

    def _address_ready(self):
        try:
            self.address = json.loads(self.file.read_text())['address']
            return self.address.startswith('tcp://127.0.0.1:')
        except (ValueError, KeyError):
            return False

    def _start(self, name, argv):
        log = open(self.dir / f'{name}.log', 'w')
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=self.env,
                                start_new_session=True)
        self.procs[name] = proc
        return proc

    def add_worker(self, name):
        # no nanny: SIGKILL of this process is the loss of a worker, not a restart
        return self._start(name, [
            sys.executable, '-m', 'dask', 'worker', '--scheduler-file', str(self.file),
            '--host', '127.0.0.1', '--nthreads', '1', '--nworkers', '1', '--no-nanny',
            '--no-dashboard', '--name', name, '--local-directory', str(self.dir / name)])

    def n_workers(self):
        from dask.distributed import Client
        with Client(self.address, timeout='30s') as c:
            return len(c.scheduler_info()['workers'])

    def close(self):
        for name, proc in reversed(list(self.procs.items())):
            stop(proc)

    def logs(self):
        return '\n'.join(f'--- {p.name}\n{p.read_text()[-3000:]}' for p in self.dir.glob('*.log'))


@pytest.fixture
def cluster(tmp_path):
    c = DaskCluster(tmp_path)
    try:
        c.add_worker('w1')
        c.add_worker('w2')
        wait_for(lambda: c.n_workers() == 2, 120, 'two workers')
        yield c
    finally:
        c.close()
    for proc in c.procs.values():
        assert proc.poll() is not None


def assert_same_rows(rows, reference):
    assert [r['run_index'] for r in rows] == list(range(N_RUNS))
    assert len({r['run_key'] for r in rows}) == N_RUNS
    got, want = tbl.comparable_rows(rows), tbl.comparable_rows(reference)
    for g, w in zip(got, want):
        assert g == w, (g['run_index'], g.get('error'), w.get('error'), {k: (g.get(k), w.get(k)) for k in set(g) | set(w)
                                         if g.get(k) != w.get(k)})


def test_distributed_equals_local(spec_file, reference, cluster, tmp_path):
    out = tmp_path / 'dist'
    proc = run_cli(spec_file, '--out', out, '--scheduler', cluster.address, '--no-progress')
    assert f'scheduler {cluster.address}' in proc.stdout
    rows, meta = tbl.read_table(out)
    assert meta['scheduler'] == cluster.address
    assert_same_rows(rows, reference)
    workers = {r['exec_worker'] for r in rows}
    local_workers = {r['exec_worker'] for r in reference}
    assert workers.isdisjoint(local_workers)       # really ran elsewhere
    statuses = {r['status'] for r in rows}
    assert statuses <= {'success', 'failed'}


def test_worker_killed_mid_sweep(spec_file, reference, cluster, tmp_path):
    out = tmp_path / 'kill'
    proc = subprocess.Popen(cli(spec_file, '--out', out, '--scheduler', cluster.address,
                                '--chunk-size', 1, '--no-progress'),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for(lambda: n_parts(out) >= 1 or proc.poll() is not None, 600, 'a first part')
        done_at_kill = n_parts(out)
        victim = cluster.procs['w1']
        victim.send_signal(signal.SIGKILL)
        assert victim.wait(timeout=30) == -signal.SIGKILL
        assert done_at_kill < N_RUNS, 'the sweep ended before the worker was killed'
        text, _ = proc.communicate(timeout=900)
    finally:
        stop(proc)
    assert proc.returncode == 0, text + cluster.logs()
    rows, _ = tbl.read_table(out)
    assert_same_rows(rows, reference)
    # the part files hold each run exactly once as well
    import pyarrow.parquet as pq
    keys = [k for p in (out / tbl.PARTS).glob('part-*.parquet')
            for k in pq.read_table(p, columns=['run_key']).column('run_key').to_pylist()]
    assert sorted(keys) == sorted(r['run_key'] for r in reference)


def test_resume_after_ctrl_c(spec_file, reference, tmp_path):
    out = tmp_path / 'resume'
    proc = subprocess.Popen(cli(spec_file, '--out', out, '--workers', 1, '--chunk-size', 1,
                                '--no-dashboard', '--no-progress'),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for(lambda: n_parts(out) >= 2 or proc.poll() is not None, 600, 'two parts')
        assert proc.poll() is None, 'the sweep ended before Ctrl-C'
        proc.send_signal(signal.SIGINT)
        text, _ = proc.communicate(timeout=300)
    finally:
        stop(proc)
    assert proc.returncode == 130, text
    assert 'run again with --resume' in text
    assert not (out / tbl.TABLE).exists()
    before = tbl.read_parts(out)
    assert 2 <= len(before) < N_RUNS
    assert not list((out / tbl.PARTS).glob('.*.tmp'))     # no half-written part
    # without --resume the directory is refused
    refused = subprocess.run(cli(spec_file, '--out', out, '--workers', 1, '--no-dashboard'),
                             capture_output=True, text=True, timeout=300)
    assert refused.returncode == 1 and '--resume' in refused.stderr
    done = run_cli(spec_file, '--out', out, '--workers', 1, '--no-dashboard', '--no-progress',
                   '--resume')
    assert f'{len(before)} already in' in done.stdout
    assert f'{N_RUNS - len(before)} to run' in done.stdout
    rows, _ = tbl.read_table(out)
    assert_same_rows(rows, reference)
    kept = {r['run_key']: r['exec_worker'] for r in before}
    assert all(r['exec_worker'] == kept[r['run_key']] for r in rows if r['run_key'] in kept)


def test_resume_refuses_another_sweep(spec_file, reference, tmp_path):
    out = tmp_path / 'other'
    other = tmp_path / 'other.yaml'
    other.write_text(yaml.safe_dump({**SPEC, 'duration': 1.0}), encoding='utf-8')
    (out / tbl.PARTS).mkdir(parents=True)
    (out / tbl.SPEC_RECORD).write_text(json.dumps({'fingerprint': 'x', 'runs': 3,
                                                   'spec_source': 'a.yaml'}))
    proc = subprocess.run(cli(other, '--out', out, '--workers', 1, '--resume',
                              '--no-dashboard'), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1
    assert 'holds another sweep' in proc.stderr
