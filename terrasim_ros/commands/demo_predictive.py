"""``terrasim demo predictive``: the predictive display driven through a delayed link.

Runs, as separate processes (``make demo-predictive`` sets local-only DDS):

1. the simulator node in namespace ``/rover`` (the remote rover) on the true
   world of :mod:`terrasim_ros.predictive.course` (fine 0.05 m DEM, soil A);
2. two ``delay_relay`` nodes: uplink ``/operator/cmd_vel -> /rover/cmd_vel``
   and downlink ``/rover/{odom,joint_states,wheels/*} -> /operator/...``,
   each half the round trip (``--rtt``, default 2.56 s);
3. the ``predictor`` node in ``/operator`` with the operator's knowledge
   (0.25 m DEM, mis-estimated soil), on simulation time;

and, in this process, the scripted operator (cmd_vel at 10 Hz on the
simulation clock) and a recorder.  Afterwards it draws one figure (true path,
delayed telemetry, snapshots of the committed and predicted paths, the
envelope) into ``DIR/predictive.png`` and prints the table of
bench/predictive.py for the ticks the predictor managed.  ``--headless``
plays the same course without ROS (as the bench does).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

#: the course length of terrasim_ros.predictive.course.COURSE_SECONDS (kept here so that
#: building the CLI parser imports no engine)
COURSE_SECONDS = 40.0


def add_arguments(p) -> None:
    p.add_argument('--rtt', type=float, default=2.56, help='round trip (s), default 2.56')
    p.add_argument('--ensemble', type=int, default=4, help='ensemble members (default 4)')
    p.add_argument('--horizon', type=float, default=5.0, help='prediction horizon (s), default 5')
    p.add_argument('--seconds', type=float, default=COURSE_SECONDS, help='course length (s)')
    p.add_argument('--headless', action='store_true', help='no ROS: play the course in this process')


def write_world(out: Path) -> dict:
    """The course's files for the nodes: true and operator DEMs (.npz), operator soil (.yaml)."""
    from terrasim_ros.predictive import course
    from terrasim_ros.core.terrain import save_dem
    fine = course.true_dem()
    files = dict(true_dem=save_dem(fine, out / 'true_dem.npz'),
                 operator_dem=save_dem(course.coarse_dem(fine), out / 'operator_dem.npz'))
    s = course.operator_soil()
    soil = out / 'operator_soil.yaml'
    soil.write_text('\n'.join([
        f'name: {s.name}', 'description: the operator estimate of soil A (terrasim demo predictive)',
        'sources:', '  - "toyoura_slope with the errors of terrasim_ros.predictive.course.OPERATOR_SOIL_ERROR"',
        f'K_s: {s.k_phi!r}' if s.k_c == 0.0 else f'k_c: {s.k_c!r}\nk_phi: {s.k_phi!r}',
        f'n0: {s.n0!r}', f'n1: {s.n1!r}', f'cohesion: {s.cohesion!r}',
        f'friction_angle_deg: {math.degrees(s.friction_angle)!r}', f'k: {s.k!r}', f'k_y: {s.k_y!r}',
        f'density: {s.density!r}', f'c_P1: {s.c_P1!r}', f'c_P2: {s.c_P2!r}', f'c_P3: {s.c_P3!r}',
        f'c_M: {s.c_M!r}', '']))
    files['operator_soil'] = soil
    return files


def figure(path: Path, *, true_xy, delayed_xy, snapshots, title: str) -> Path:
    """One figure: terrain contours, the true path, delayed telemetry, committed (dashed)
    and predicted (solid) paths of ``snapshots`` = [(committed (k, 2), path (k, 2),
    rings [(x, y, r)], effect (x, y, r))], their envelopes."""
    from terrasim_ros.predictive import course
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    dem = course.true_dem()
    h = np.asarray(dem.heights)
    x = dem.origin[0] + dem.resolution * np.arange(h.shape[1])
    y = dem.origin[1] + dem.resolution * np.arange(h.shape[0])
    fig, ax = plt.subplots(figsize=(9, 7))
    cs = ax.contourf(x, y, h, levels=20, cmap='Greys', alpha=0.5)
    fig.colorbar(cs, ax=ax, label='height (m)')
    true_xy, delayed_xy = np.asarray(true_xy), np.asarray(delayed_xy)
    ax.plot(true_xy[:, 0], true_xy[:, 1], 'k-', lw=2, label='true path (remote rover)')
    if len(delayed_xy):
        ax.plot(delayed_xy[:, 0], delayed_xy[:, 1], '.', color='tab:gray', ms=3, label='delayed telemetry')
    colors = plt.cm.viridis(np.linspace(0, 0.9, max(1, len(snapshots))))
    for k, ((com, pth, rings, eff), c) in enumerate(zip(snapshots, colors)):
        com, pth = np.asarray(com), np.asarray(pth)
        ax.plot(com[:, 0], com[:, 1], '--', color=c, lw=1.5, label='committed path' if k == 0 else None)
        ax.plot(pth[:, 0], pth[:, 1], '-', color=c, lw=1.5, label='predicted path' if k == 0 else None)
        for (cx, cy, r) in rings:
            ax.add_patch(plt.Circle((cx, cy), r, color=c, fill=False, lw=0.4, alpha=0.5))
        ax.add_patch(plt.Circle(eff[:2], eff[2], color=c, fill=True, alpha=0.35,
                                label='envelope at t_eff' if k == 0 else None))
    pts = [true_xy] + ([delayed_xy] if len(delayed_xy) else []) + \
        [np.asarray(a) for sn in snapshots for a in sn[:2] if len(a)]
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0) - 0.5, allp.max(axis=0) + 0.5
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect('equal')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_title(title)
    ax.legend(loc='upper left', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _snapshot_of(pred, every: int = 1):
    rings = [(p[0], p[1], r) for p, r in zip(pred.nominal[::every], pred.envelope_radius[::every])]
    e = pred.effect_pose
    return (pred.committed[:, :2], pred.path[:, :2], rings, (e[0], e[1], pred.envelope_radius[pred.i_eff]))


def print_table(s: dict) -> None:
    from terrasim_ros.predictive import course
    print(f"{'prediction at t_eff':34s} {'median error (m)':>16s}")
    print(f"{'(a) terramechanics predictor':34s} {s['err_model_m']:16.4f}")
    print(f"{'(b) kinematic dead reckoning':34s} {s['err_deadreckoning_m']:16.4f}")
    print(f"{'(c) delayed telemetry':34s} {s['err_delayed_m']:16.4f}")
    print(f"envelope coverage {s['envelope_coverage']:.3f}   predict_ms {s['predict_ms']:.1f}   "
          f"rtt {s['rtt_s']:g} s")
    print(course.result_line(s))


def run_headless(args, out: Path) -> int:
    from terrasim_ros.predictive import course
    truth, ticks, pred = course.run_headless(rtt=args.rtt, ensemble=args.ensemble, horizon=args.horizon,
                                             tick_every=4.0, t_end=args.seconds)
    true_xy = [np.asarray(s.base_position[:2]) for s in truth.snaps]
    delayed = [t.prediction.committed[0, :2] for t in ticks]
    snaps = [_snapshot_of(t.prediction, 5) for t in ticks[::max(1, len(ticks) // 4)]]
    f = figure(out / 'predictive.png', true_xy=true_xy, delayed_xy=delayed, snapshots=snaps,
               title=f'predictive display (headless), round trip {args.rtt:g} s')
    print(f'terrasim demo predictive: figure: {f}')
    print_table(course.summary(ticks, args.rtt))
    return 0


def run(args) -> int:
    out = Path(args.out if args.out != 'out/demo' else 'out/predictive').expanduser().resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.headless:
        return run_headless(args, out)
    from terrasim_ros.commands.demo_predictive_ros import run_nodes
    return run_nodes(args, out)
