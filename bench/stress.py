"""Seeded Monte-Carlo of random teleop-like drives (issue 8): does the engine stay up?

    python bench/stress.py [--runs 500] [--duration 20] [--seed 0] [--workers 2]

Each run is ``terrasim_ros.stress.random_drive(seed + i)``: both rovers, every
shipped soil, flat, rough and sloped terrain up to 25 deg (up, down, across),
segments of 1-4 s with stops, reversals, turns in place, arcs and command
gaps, as limited body twists or raw wheel-speed steps.  Prints one line per
failure and, last, exactly:

    stress runs=<n> sim_hours=<h> failures=<f> nonfinite=<k> dropouts=<d> max_fn_over_static=<x> max_stop_sinkage_jump_mm=<y>

``max_fn_over_static``: largest F_N / static F_N on flat ground under
body-twist commands (with the rover's command limits); ``max_stop_sinkage_jump_mm``:
largest sinkage change of any wheel over a stop on flat ground (2 s after the
stop command).  The line before it gives both for stops through the command
limits alone, out of a straight drive and out of a turn or an arc, against
issue 8's targets for a stop (F_N <= 1.5 static; sinkage change <= max(2 mm,
20 % of the static sinkage)), the largest dig-in over the same target
(sinkage beyond both the sinkage before the stop and the static sinkage:
a wheel unloaded while driving that returns to its static sinkage changes
its sinkage without digging in), and how many drives with such a stop
exceeded the sinkage target.  Exits 1 if any run failed or went
non-finite, 2 if no run ran.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time

from terrasim_ros.stress import random_drive, run_drive


def _one(args):
    seed, duration = args
    r = run_drive(random_drive(seed, duration=duration))
    d = r.drive
    return dict(seed=seed, rover=d.rover, soil=d.soil, terrain=d.terrain, failed=r.failed,
                nonfinite=r.nonfinite, dropouts=r.dropouts, fn=r.max_fn_over_static,
                jump=r.max_stop_sinkage_jump_mm, wlim=r.max_wheel_speed_over_limit, rest=r.max_rest_speed,
                retries=r.substep_retries, t=r.sim_time, mobility=r.mobility,
                stop_fn=r.limited_stop_fn_over_static, stop_jump=r.limited_stop_jump_over_target,
                stop_digin=r.limited_stop_digin_over_target)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=500)
    ap.add_argument('--duration', type=float, default=20.0)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--verbose', action='store_true', help='one line per run')
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    jobs = [(a.seed + i, a.duration) for i in range(a.runs)]
    if a.workers > 1:
        with mp.get_context('spawn').Pool(a.workers) as pool:
            rows = pool.map(_one, jobs, chunksize=1)
    else:
        rows = [_one(j) for j in jobs]
    if not rows:
        print('stress: no run ran', file=sys.stderr)
        return 2
    if a.verbose:
        for r in rows:
            print(f"run seed={r['seed']} {r['rover']} {r['soil']} {r['terrain']} fn={r['fn']:.2f} "
                  f"jump_mm={r['jump']:.1f} drop={r['dropouts']} wlim={r['wlim']:.2f} "
                  f"rest_v={r['rest']:.3f} retries={r['retries']} {r['mobility']}")
    fails = [r for r in rows if r['failed']]
    for r in fails:
        print(f"FAIL seed={r['seed']} {r['rover']} {r['soil']} {r['terrain']}: {r['failed']}")
    states = {}
    for r in rows:
        for k, v in r['mobility'].items():
            states[k] = states.get(k, 0) + v
    total = sum(states.values()) or 1
    print('mobility share of steps: ' + ' '.join(f'{k}={v / total:.3f}' for k, v in sorted(states.items())))
    print(f"substep_retries={sum(r['retries'] for r in rows)} max_wheel_speed_over_limit="
          f"{max(r['wlim'] for r in rows):.3f} max_rest_speed_m_s={max(r['rest'] for r in rows):.3f} "
          f"wall_s={time.perf_counter() - t0:.0f}")
    for kind in ('straight', 'turn'):
        print(f"limited stops on flat ground out of a {kind}: max_fn_over_static="
              f"{max(r['stop_fn'][kind] for r in rows):.3f} (target 1.5) "
              f"max_sinkage_jump_over_target={max(r['stop_jump'][kind] for r in rows):.3f} "
              f"(target 1: max(2 mm, 20 % of static sinkage)) "
              f"max_digin_over_target={max(r['stop_digin'][kind] for r in rows):.3f} "
              f"over_target={sum(r['stop_jump'][kind] > 1.0 for r in rows)}/"
              f"{sum(r['stop_fn'][kind] > 0.0 for r in rows)}")
    nonfinite = sum(r['nonfinite'] for r in rows)
    print(f"stress runs={len(rows)} sim_hours={sum(r['t'] for r in rows) / 3600:.3f} "
          f"failures={len(fails)} nonfinite={nonfinite} dropouts={sum(r['dropouts'] for r in rows)} "
          f"max_fn_over_static={max(r['fn'] for r in rows):.3f} "
          f"max_stop_sinkage_jump_mm={max(r['jump'] for r in rows):.2f}")
    return 1 if fails or nonfinite else 0


if __name__ == '__main__':
    sys.exit(main())
