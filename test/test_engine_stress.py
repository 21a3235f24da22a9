"""Random teleop-like drives (issue 8): the engine stays up where users go.

A seeded 40-run variant of bench/stress.py (both rovers, every soil, flat,
rough and sloped terrain up to 25 deg up, down and across, stops, reversals,
turns in place, arcs, command gaps, limited twists and raw wheel-speed steps).
"""
from __future__ import annotations

import multiprocessing as mp

import numpy as np
import pytest

from terrasim_ros.stress import SOILS, ROVERS, random_drive, run_drive


def _run(seed):
    r = run_drive(random_drive(seed, duration=20.0))
    return (seed, r.failed, r.nonfinite, r.dropouts, r.max_fn_over_static,
            r.max_stop_sinkage_jump_mm, r.sim_time)


def test_random_drives_cover_both_rovers_every_soil_and_slopes():
    drives = [random_drive(s) for s in range(40)]
    assert {d.rover for d in drives} == set(ROVERS)
    assert {d.soil for d in drives} == set(SOILS)
    slopes = [float(d.terrain.split(':')[1]) for d in drives if d.terrain.startswith('slope:')]
    assert slopes and max(slopes) > 20.0
    segs = [s for d in drives for s in d.segments]
    assert any(v == 0 and w == 0 for _, v, w, _ in segs)          # stops
    assert any(v < 0 for _, v, _, _ in segs)                      # reversing
    assert any(v == 0 and w != 0 for _, v, w, _ in segs)          # turns in place
    assert any(raw for _, _, _, raw in segs) and not all(raw for _, _, _, raw in segs)


@pytest.mark.slow
def test_forty_random_drives_stay_up():
    with mp.get_context('spawn').Pool(2) as pool:
        rows = pool.map(_run, range(40), chunksize=1)
    failed = [(s, f) for s, f, *_ in rows if f]
    assert not failed, failed
    assert sum(r[2] for r in rows) == 0                 # never a non-finite snapshot
    # no single-step F_N dropout with sinkage present (seeds 34 and 35 had one
    # each before the active-set re-solve, the continuous plastic law and the
    # uncut normal force: docs/engine.md, "Plastic soil")
    assert [(r[0], r[3]) for r in rows if r[3]] == []
    assert all(abs(r[6] - 20.0) < 1e-6 for r in rows)   # every drive ran to its end
