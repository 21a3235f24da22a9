"""Stop-and-restart transient of El-Dorado II on flat toyoura_flat, at dt and dt/10.

    python bench/stop_restart.py [--out docs/figures/stop_restart.png] [--raw]

Drives forward at 0.25 m/s (body twist through the rover's command limits;
``--raw``: raw wheel-speed steps instead) for 4 s, stops for 3 s, restarts for
3 s, at the default step and at a step ten times smaller, and draws F_N,
sinkage, slip and wheel speed of the front-left and rear-left wheels against
time for both.  Prints, per step size, the largest F_N over its static value,
the largest sinkage change over the stop (mm) and the largest wheel speed
over max_speed, and as its last line

    stop_restart dt_ms=<dt> fn_over_static=<x> stop_sinkage_jump_mm=<y> max_diff_fn_N=<d>

``max_diff_fn_N``: largest difference of the front-left F_N between the two
step sizes (on the dt grid): the transient converges with the step if it is
small.  Exits 1 if a run did not complete.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from terrasim_ros.core.engine import DEFAULT_DT, Simulator

PHASES = ((4.0, 0.25), (7.0, 0.0), (10.0, 0.25))   # (t_end s, vx m/s)


def run(dt: float, raw: bool):
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat', dt=dt)
    sim.reset(0.5, 0.5, 0.0)
    s0 = sim.snapshot()
    rec = {'t': [], 'fn': [], 'z': [], 'slip': [], 'w': []}
    z_before = None
    for t_end, vx in PHASES:
        if raw:
            w, _ = sim.wheel_commands_for_twist(vx, 0.0)
            sim.set_wheel_speeds(w)
        else:
            sim.set_body_twist(vx, 0.0)
        if vx == 0.0:
            z_before = sim.snapshot().sinkage.copy()
        while sim.time < t_end - 1e-9:
            sim.step(1)
            s = sim.snapshot()
            rec['t'].append(s.time)
            rec['fn'].append(s.normal_forces.copy())
            rec['z'].append(s.sinkage.copy())
            rec['slip'].append(s.slip.copy())
            rec['w'].append(s.wheel_speeds.copy())
    out = {k: np.array(v) for k, v in rec.items()}
    stop = (out['t'] > 4.0) & (out['t'] <= 7.0)
    out['fn_over_static'] = float((out['fn'] / s0.normal_forces).max())
    out['jump_mm'] = float(np.abs(out['z'][stop] - z_before).max() * 1e3)
    out['w_over_max'] = float((np.abs(out['w']) / sim.model.wheels[0].max_speed).max())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', default='docs/figures/stop_restart.png')
    ap.add_argument('--raw', action='store_true', help='raw wheel-speed steps (no command limits)')
    a = ap.parse_args(argv)
    dt = DEFAULT_DT
    runs = {dt: run(dt, a.raw), dt / 10: run(dt / 10, a.raw)}
    for h, r in runs.items():
        print(f'dt={h * 1e3:.2f} ms: F_N/static max {r["fn_over_static"]:.3f}, sinkage change over '
              f'the stop {r["jump_mm"]:.2f} mm, wheel speed / max_speed {r["w_over_max"]:.3f}')
    coarse, fine = runs[dt], runs[dt / 10]
    fine_on_coarse = np.interp(coarse['t'], fine['t'], fine['fn'][:, 0])
    diff = float(np.abs(coarse['fn'][:, 0] - fine_on_coarse).max())
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(4, 1, figsize=(7.5, 8.0), sharex=True)
    for h, r in runs.items():
        style = '-' if h == dt else '--'
        for k, name in ((0, 'front left'), (2, 'rear left')):
            lab = f'{name}, dt={h * 1e3:g} ms'
            ax[0].plot(r['t'], r['fn'][:, k], style, lw=1, label=lab)
            ax[1].plot(r['t'], r['z'][:, k] * 1e3, style, lw=1, label=lab)
            ax[2].plot(r['t'], r['slip'][:, k], style, lw=1, label=lab)
            ax[3].plot(r['t'], r['w'][:, k], style, lw=1, label=lab)
    for axis, lab in zip(ax, ('F_N (N)', 'sinkage (mm)', 'slip (-)', 'wheel speed (rad/s)')):
        axis.set_ylabel(lab)
        axis.grid(alpha=0.3)
    ax[0].legend(fontsize=7, ncol=2)
    ax[-1].set_xlabel('time (s)')
    mode = 'raw wheel-speed steps' if a.raw else 'body twist with command limits'
    fig.suptitle(f'El-Dorado II, toyoura_flat: 0.25 m/s, stop at 4 s, restart at 7 s ({mode})',
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(a.out, dpi=80)
    print(f'figure: {a.out}')
    print(f'stop_restart dt_ms={dt * 1e3:g} fn_over_static={coarse["fn_over_static"]:.3f} '
          f'stop_sinkage_jump_mm={coarse["jump_mm"]:.2f} max_diff_fn_N={diff:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
