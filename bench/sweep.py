"""Sweep benchmark: 64 runs of 10 s simulated, in one process, on 1 and on 2 Dask workers.

The runs: El-Dorado II on Toyoura slope sand, slopes 0, 2, 4, 6 deg uphill x
8 rough seeds x 2 speeds (0.04, 0.06 m/s), no goal stop (every run simulates
its full 10 s).  Measured in this one bench run:

- ``serial``: the 64 runs one after another in this process
  (:func:`terrasim_ros.sweep.run.run_one`), the reference;
- ``1 worker`` / ``2 workers``: :func:`terrasim_ros.sweep.execute.run_sweep`
  through a ``LocalCluster`` of that many one-thread worker processes, part
  files and table written as by ``terrasim sweep`` (figures off).  Each
  cluster is started and every worker warmed up (imports, compiled kernels
  loaded, one 0.1 s run) before the clock starts: those one-off costs are
  printed separately, not counted per run.

``overhead_per_run_ms`` = (wall_1worker - wall_serial) / 64: scheduling,
serialisation, part files, client set-up.  The process fails loudly if any
configuration did not simulate all 64 x 10 s.  Last line exactly::

    sweep runs=64 wall_1worker_s=<a> wall_2workers_s=<b> speedup=<a/b> overhead_per_run_ms=<c>

The CPU may be shared: the load average is printed before and after.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

from terrasim_ros.sweep.execute import local_cluster, run_sweep
from terrasim_ros.sweep.run import run_one, warm_up
from terrasim_ros.sweep.spec import expand, parse_sweep

RUNS = 64
SIM_TIME = 10.0
SPEC = {
    'name': 'bench_sweep',
    'rover': 'el_dorado_ii',
    'soil': 'toyoura_slope',
    'terrain': {'slope_deg': [0, 2, 4, 6], 'direction': 'uphill',
                'rough_seed': {'start': 0, 'stop': 7}},
    'command': {'speed': [0.04, 0.06]},
    'duration': SIM_TIME,
    'goal_distance': 100.0,
    'stop_at_goal': False,
}


def _check(rows, what):
    if len(rows) != RUNS:
        sys.exit(f'bench/sweep.py: {what}: {len(rows)} rows, expected {RUNS}')
    bad = [r for r in rows if r.get('status') == 'error'
           or abs(float(r.get('time_s') or 0.0) - SIM_TIME) > 1e-6]
    if bad:
        r = bad[0]
        sys.exit(f'bench/sweep.py: {what}: {len(bad)} runs did not simulate {SIM_TIME} s '
                 f'(first: run {r["run_index"]}, {r.get("time_s")} s, {r.get("status")}: '
                 f'{r.get("failure_reason") or r.get("error")})')
    return sum(float(r['time_s']) for r in rows)


def _on_cluster(spec, n):
    from dask.distributed import Client
    t0 = time.perf_counter()
    cluster = local_cluster(n, dashboard=None)
    with Client(cluster) as client:
        client.wait_for_workers(n)
        client.run(warm_up)
        setup = time.perf_counter() - t0
        with tempfile.TemporaryDirectory(prefix='terrasim_bench_sweep_') as out:
            t1 = time.perf_counter()
            res = run_sweep(spec, Path(out) / 'sweep', scheduler=cluster.scheduler_address,
                            progress=False, figures=False, echo=None)
            wall = time.perf_counter() - t1
    cluster.close()
    return wall, setup, res.rows


def main():
    spec = parse_sweep(SPEC, source='bench/sweep.py', text=repr(SPEC))
    runs = expand(spec)
    assert len(runs) == RUNS, len(runs)
    print(f'load average before: {os.getloadavg()[0]:.2f} (CPUs: {os.cpu_count()}; '
          'the machine may be shared)', flush=True)
    warm_up()
    t0 = time.perf_counter()
    serial_rows = [{**p, **run_one(p)} for p in runs]
    wall_serial = time.perf_counter() - t0
    sim = _check(serial_rows, 'serial')
    print(f'serial (one process): {wall_serial:.2f} s for {sim:.0f} s simulated '
          f'({sim / wall_serial:.1f} x real time)', flush=True)
    walls = {}
    for n in (1, 2):
        wall, setup, rows = _on_cluster(spec, n)
        _check(rows, f'{n} worker(s)')
        walls[n] = wall
        print(f'{n} worker(s): {wall:.2f} s (cluster start + warm-up {setup:.1f} s, '
              'not counted)', flush=True)
    print(f'load average after: {os.getloadavg()[0]:.2f}', flush=True)
    a, b = walls[1], walls[2]
    overhead = (a - wall_serial) / RUNS * 1000.0
    print(f'sweep runs={RUNS} wall_1worker_s={a:.2f} wall_2workers_s={b:.2f} '
          f'speedup={a / b:.2f} overhead_per_run_ms={overhead:.1f}')


if __name__ == '__main__':
    main()
