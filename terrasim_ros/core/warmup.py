"""Compile (and cache) the engine's numba kernels ahead of first use.

``python -m terrasim_ros.core.warmup`` steps both shipped rovers through the
compiled step (``Simulator.step``) and a two-rollout ``BatchSimulator``, so
that numba compiles every kernel for the argument types the engine uses and
writes them to its cache (``__pycache__`` next to the modules, else
``NUMBA_CACHE_DIR`` or the user cache; see ``core._numba``).  ``make install``
runs it, so the first simulation, test or node start does not pay the
compilation (about a minute on a 2-core machine; cached runs need well under
a second).  Prints the wall time of each stage; exits 1 if a stage fails.
"""
from __future__ import annotations

import sys
import time


def main() -> int:
    from terrasim_ros.core._numba import HAVE_NUMBA
    from terrasim_ros.core.batch import BatchSimulator
    from terrasim_ros.core.engine import Simulator
    if not HAVE_NUMBA:
        print('warmup: numba is not installed: the engine runs its plain-Python path')
        return 0
    t_all = time.perf_counter()
    for rover in ('el_dorado_ii', 'rocker_bogie_6w'):
        t0 = time.perf_counter()
        sim = Simulator(rover, 'toyoura_flat', 'random:1', settle_time=0.2)
        sim.set_body_twist(0.1, 0.2)
        sim.step(5)
        sim.snapshot()
        print(f'warmup: {rover}: {time.perf_counter() - t0:.1f} s', flush=True)
    t0 = time.perf_counter()
    b = BatchSimulator('el_dorado_ii', 'toyoura_flat', 'flat', 2, settle_time=0.2)
    b.set_command_schedules([(0.0, 0.1, 0.0)])
    b.run(0.02, sample_dt=0.01)
    print(f'warmup: batch: {time.perf_counter() - t0:.1f} s', flush=True)
    print(f'warmup: kernels compiled and cached in {time.perf_counter() - t_all:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
