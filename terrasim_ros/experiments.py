"""The paper's experiments (Ding et al. 2010, Sec. V) as sweeps of shipped scenarios.

``run_experiment(name, out_dir)`` is what ``terrasim experiment NAME --out DIR``
does.  ``name`` is ``drawbar_pull``, ``slope_climb`` or ``rough_terrain`` (the
scenario ``config/scenarios/<name>.yaml``, whose ``experiment`` section says
what to sweep) or a path to such a scenario file.

- **drawbar_pull** (group 1): flat Toyoura sand; for each resistance ``F`` of
  ``experiment.resistance`` (N) the scenario runs with every schedule segment
  whose external force is non-zero in the file given a force of magnitude
  ``F`` in the same direction (the counterweight pulls backward).  Steady
  values are means over ``t >= experiment.steady_from``.
- **slope_climb** (group 2): Toyoura slope parameters; for each angle of
  ``experiment.slopes_deg`` the terrain becomes ``slope:<deg>`` (rising along
  +x, :func:`terrasim_ros.core.terrain.terrain_from_spec`).
- **rough_terrain**: one run of the goal-seeking driver on the seeded random
  terrain; path, deviation from the straight start-goal line, slope angles
  under wheel 4, roll/pitch/yaw, the two differential joint angles q1, q2
  (q1 = -q2 checked), slip and normal forces.

Outputs in ``out_dir``: one bag directory per run under ``runs/`` (each with its
``summary.json``), ``<name>.csv`` (the table, one row per sweep value; for
rough_terrain the time series), ``<name>.json`` (table and derived checks)
and ``<name>.png`` (the figure).  Steady-state tables come from the recorded
samples (the same values the bags hold).
"""
from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from terrasim_ros.core.scenario import (EXPERIMENT_KINDS, GoalDriver, Inputs, Scenario,
                                        ScenarioError, Schedule, Segment, load_scenario)

__all__ = ['ExperimentResult', 'run_experiment', 'sweep', 'steady_state',
           'differential_pair', 'path_deviation', 'EXPERIMENT_KINDS']


@dataclass
class ExperimentResult:
    """``rows``: the table (list of dicts); ``checks``: derived quantities; paths of outputs."""

    name: str
    out_dir: Path
    rows: list
    checks: dict
    csv: Path
    json: Path
    figure: Path | None
    runs: list = field(default_factory=list)


# ----------------------------------------------------------------------------- sweeps

def _with_resistance(scenario: Scenario, force: float) -> Scenario:
    sched = scenario.inputs
    if not isinstance(sched, Schedule):
        raise ScenarioError(scenario.source, 'inputs', 'the drawbar_pull experiment needs '
                            'a schedule (segments with an external_force)')
    marked = [i for i, s in enumerate(sched.segments) if any(s.inputs.external_force)]
    if not marked:
        raise ScenarioError(scenario.source, 'inputs.schedule', 'no segment has a non-zero '
                            'external_force to mark where the resistance acts')
    segs = []
    for i, seg in enumerate(sched.segments):
        if i in marked:
            f = np.array(seg.inputs.external_force, dtype=float)
            f = f / np.linalg.norm(f) * force
            inp = Inputs(body_twist=seg.inputs.body_twist, wheel_speeds=seg.inputs.wheel_speeds,
                         steering=seg.inputs.steering,
                         external_force=tuple(float(v) for v in f))
            seg = Segment(seg.duration, inp)
        segs.append(seg)
    return scenario.with_changes(inputs=Schedule(tuple(segs)),
                                 name=f'{scenario.name}_{force:g}N')


def sweep(scenario: Scenario, values=None) -> list:
    """``[(value, Scenario)]`` of the sweep the scenario's ``experiment`` section describes.

    ``values`` overrides ``experiment.resistance`` / ``experiment.slopes_deg``.
    """
    spec = scenario.experiment
    if spec is None:
        raise ScenarioError(scenario.source, 'experiment', 'this scenario has no experiment '
                            'section')
    if spec.kind == 'rough_terrain':
        return [(None, scenario)]
    vals = tuple(float(v) for v in (values if values is not None else spec.values))
    if spec.kind == 'drawbar_pull':
        return [(v, _with_resistance(scenario, v)) for v in vals]
    return [(v, scenario.with_changes(terrain=f'slope:{v:g}', name=f'{scenario.name}_{v:g}deg'))
            for v in vals]


# ----------------------------------------------------------------------------- analysis

def steady_state(series, t0: float) -> dict:
    """Means over the samples with ``time >= t0`` (s): per wheel arrays (nw,) and totals.

    Keys: slip, sinkage (m), drawbar_pull (N), normal_force (N), skid (rad),
    slip_std (scatter of slip in the window), and scalars slip_mean,
    sinkage_mean, drawbar_pull_total, normal_force_total, speed (m/s, mean
    forward speed: base velocity along the heading, signed), samples.
    """
    m = series.window(t0)
    if np.count_nonzero(m) < 2:
        raise ValueError(f'fewer than 2 samples after t = {t0} s (run ended at '
                         f'{series.time[-1]:.3f} s)')
    slip = series.slip[m].mean(axis=0)
    sink = np.maximum(series.sinkage[m], 0.0).mean(axis=0)
    dp = series.drawbar_pull[m].mean(axis=0)
    fn = series.normal_forces[m].mean(axis=0)
    yaw = series.rpy[m, 2]
    v = series.base_linear_velocity[m]
    speed = float(np.mean(v[:, 0] * np.cos(yaw) + v[:, 1] * np.sin(yaw)))
    return {
        'slip': slip, 'sinkage': sink, 'drawbar_pull': dp, 'normal_force': fn,
        'skid': series.skid[m].mean(axis=0), 'slip_std': series.slip[m].std(axis=0),
        'slip_mean': float(slip.mean()), 'sinkage_mean': float(sink.mean()),
        'drawbar_pull_total': float(dp.sum()), 'normal_force_total': float(fn.sum()),
        'speed': speed, 'samples': int(np.count_nonzero(m)),
    }


def differential_pair(model) -> tuple:
    """Names ``(q1, q2)`` of the two full joints driven by one reduced coordinate (the
    differential), or None.  From the coupling matrix ``G`` of the rover model."""
    G = np.asarray(model.coupling)
    for col in range(G.shape[1]):
        rows = np.flatnonzero(np.abs(G[:, col]) > 0)
        if len(rows) == 2:
            return model.joint_names[rows[0]], model.joint_names[rows[1]]
    return None


def path_deviation(xy: np.ndarray, start, goal) -> np.ndarray:
    """Signed distance (m, left positive) of points ``xy`` (n, 2) from the line start->goal."""
    a = np.asarray(start, dtype=float)
    d = np.asarray(goal, dtype=float) - a
    d = d / np.linalg.norm(d)
    rel = np.asarray(xy, dtype=float) - a
    return d[0] * rel[:, 1] - d[1] * rel[:, 0]


def reference_slip(model, soil, normal_forces, demand: float, *, gravity: float) -> float:
    """Independent steady-state slip (-): the common slip at which the wheels of
    ``model`` at the normal forces ``normal_forces`` (nw,) N give a summed drawbar
    pull equal to ``demand`` (N): each wheel's sinkage from
    ``terramechanics.steady_state_sinkage`` at its load, its drawbar pull from
    ``wheel_soil_forces`` (W_bar = the mean load), the slip by brentq.  It shares
    Eq. 16 with the engine but none of the dynamics, contact geometry, plastic
    soil, transient slip or controllers.  NaN where the demand is not reachable."""
    from scipy.optimize import brentq
    from terrasim_ros.core import terramechanics as tm
    loads = np.asarray(normal_forces, dtype=float)
    w_bar = float(loads.mean())
    geom = [dict(radius=w.radius, width=w.width, lug_height=w.lug_height,
                 shearing_radius=w.shearing_radius, deformation_radius=w.deformation_radius)
            for w in model.wheels]

    def total(slip):
        out = 0.0
        for load, g in zip(loads, geom):
            z = tm.steady_state_sinkage(load=float(load), slip=slip, soil=soil, **g)
            f = tm.wheel_soil_forces(sinkage=np.array([z]), slip=np.array([slip]),
                                     skid=np.zeros(1), soil=soil, mean_normal_force=w_bar,
                                     gravity=gravity, **g)
            out += float(f.drawbar_pull[0])
        return out - demand
    for hi in (0.9, 0.8, 0.7, 0.6, 0.5):     # the model's sinkage may have no solution near s = 1
        try:
            return float(brentq(total, -0.3, hi, xtol=1e-7))
        except ValueError:
            continue
    return float('nan')


# ----------------------------------------------------------------------------- tables

def _sweep_row(kind: str, value: float, ss: dict, wheels, summary: dict) -> dict:
    row = {('resistance_N' if kind == 'drawbar_pull' else 'slope_deg'): value,
           'slip_mean': ss['slip_mean'], 'sinkage_mean_m': ss['sinkage_mean'],
           'drawbar_pull_total_N': ss['drawbar_pull_total'],
           'normal_force_total_N': ss['normal_force_total'], 'speed_m_s': ss['speed']}
    for i, w in enumerate(wheels):
        row[f'slip_{w}'] = float(ss['slip'][i])
        row[f'sinkage_{w}_m'] = float(ss['sinkage'][i])
        row[f'drawbar_pull_{w}_N'] = float(ss['drawbar_pull'][i])
        row[f'normal_force_{w}_N'] = float(ss['normal_force'][i])
    row['energy_J'] = summary['energy_used']
    return row


def _write_csv(path: Path, rows: list) -> None:
    with open(path, 'w', newline='', encoding='utf-8') as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f'{v:.6g}' if isinstance(v, float) else v) for k, v in r.items()})


def format_table(kind: str, rows: list) -> str:
    """A short fixed-width text table of a sweep (what the command prints)."""
    key = 'resistance_N' if kind == 'drawbar_pull' else 'slope_deg'
    head = 'resistance N' if kind == 'drawbar_pull' else 'slope deg'
    wheels = [k[len('slip_'):] for k in rows[0] if k.startswith('slip_') and k != 'slip_mean']
    cols = [head, 'slip', 'ref. slip', 'sinkage mm', 'sum DP N', 'sum FN N', 'speed m/s'] + \
        [f'slip {w}' for w in wheels]
    lines = ['  '.join(f'{c:>12}' for c in cols)]
    for r in rows:
        vals = [r[key], r['slip_mean'], r.get('reference_slip', float('nan')),
                1000 * r['sinkage_mean_m'], r['drawbar_pull_total_N'],
                r['normal_force_total_N'], r['speed_m_s']] + [r[f'slip_{w}'] for w in wheels]
        lines.append('  '.join(f'{v:12.4f}' for v in vals))
    return '\n'.join(lines)


# ----------------------------------------------------------------------------- figures

def _sweep_figure(path: Path, kind: str, rows: list, wheels, *, mass: float, gravity: float):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    key = 'resistance_N' if kind == 'drawbar_pull' else 'slope_deg'
    xlabel = 'resistance (N)' if kind == 'drawbar_pull' else 'slope (deg)'
    x = np.array([r[key] for r in rows])
    fig, ax = plt.subplots(2, 2, figsize=(9, 7), constrained_layout=True)
    for w in wheels:
        ax[0, 0].plot(x, [r[f'slip_{w}'] for r in rows], 'o-', ms=4, label=w)
        ax[0, 1].plot([r[f'slip_{w}'] for r in rows],
                      [1000 * r[f'sinkage_{w}_m'] for r in rows], 'o-', ms=4, label=w)
        ax[1, 0].plot([r[f'slip_{w}'] for r in rows],
                      [r[f'drawbar_pull_{w}_N'] for r in rows], 'o-', ms=4, label=w)
        ax[1, 1].plot(x, [r[f'normal_force_{w}_N'] for r in rows], 'o-', ms=4, label=w)
    ax[0, 0].set(xlabel=xlabel, ylabel='steady slip ratio', title='slip')
    ax[0, 1].set(xlabel='steady slip ratio', ylabel='sinkage (mm)', title='slip-sinkage')
    ax[1, 0].set(xlabel='steady slip ratio', ylabel='drawbar pull per wheel (N)',
                 title='drawbar pull')
    ax[1, 1].set(xlabel=xlabel, ylabel='normal force per wheel (N)', title='normal force')
    # the force balance the steady state must satisfy, per wheel (total / nw)
    nw = len(wheels)
    if kind == 'drawbar_pull':
        ref = x / nw
        ax[1, 0].plot([r['slip_mean'] for r in rows], ref, 'k--', lw=1,
                      label='resistance / wheels')
    else:
        ref = mass * gravity * np.sin(np.radians(x)) / nw
        ax[1, 0].plot([r['slip_mean'] for r in rows], ref, 'k--', lw=1,
                      label='m g sin(slope) / wheels')
        ax[1, 1].plot(x, mass * gravity * np.cos(np.radians(x)) / nw, 'k--', lw=1,
                      label='m g cos(slope) / wheels')
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f'{kind.replace("_", " ")}: steady state per wheel (El-Dorado II model)')
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _rough_figure(path: Path, data: dict, dem, start, goal, wheel4: str, pair):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    t = data['time']
    fig, ax = plt.subplots(3, 2, figsize=(10, 10), constrained_layout=True)
    x0, y0 = dem.origin
    ny, nx = np.asarray(dem.heights).shape
    ext = (x0, x0 + (nx - 1) * dem.resolution, y0, y0 + (ny - 1) * dem.resolution)
    im = ax[0, 0].imshow(np.asarray(dem.heights), origin='lower', extent=ext, cmap='terrain')
    fig.colorbar(im, ax=ax[0, 0], label='height (m)')
    ax[0, 0].plot([start[0], goal[0]], [start[1], goal[1]], 'k--', lw=1, label='straight line')
    ax[0, 0].plot(data['x'], data['y'], 'r-', lw=1.5, label='path')
    ax[0, 0].plot(*goal, 'k*', ms=10)
    ax[0, 0].set(xlabel='x (m)', ylabel='y (m)', title='path over the DEM')
    ax[0, 0].legend(fontsize=7)
    ax[0, 1].plot(t, np.degrees(data['theta_cl']), label=r'$\theta_{cl}$')
    ax[0, 1].plot(t, np.degrees(data['theta_cr']), label=r'$\theta_{cr}$')
    ax[0, 1].set(xlabel='t (s)', ylabel='deg', title=f'slope angles under {wheel4}')
    ax[1, 0].plot(t, np.degrees(data['roll']), label='roll')
    ax[1, 0].plot(t, np.degrees(data['pitch']), label='pitch')
    ax[1, 0].plot(t, np.degrees(data['yaw']), label='yaw')
    ax[1, 0].set(xlabel='t (s)', ylabel='deg', title='body roll, pitch, yaw')
    if pair is not None:
        ax[1, 1].plot(t, np.degrees(data['q1']), label=f'q1 ({pair[0]})')
        ax[1, 1].plot(t, np.degrees(data['q2']), '--', label=f'q2 ({pair[1]})')
    ax[1, 1].set(xlabel='t (s)', ylabel='deg', title='differential joints q1, q2')
    for i, w in enumerate(data['wheels']):
        ax[2, 0].plot(t, data['slip'][:, i], lw=1, label=w)
        ax[2, 1].plot(t, data['normal'][:, i], lw=1, label=w)
    ax[2, 0].set(xlabel='t (s)', ylabel='slip ratio', title='slip ratios')
    ax[2, 0].set_ylim(-1, 1)
    ax[2, 1].set(xlabel='t (s)', ylabel='N', title='normal forces')
    for a in ax.flat:
        a.grid(alpha=0.3)
        if a is not ax[0, 0]:
            a.legend(fontsize=7)
    fig.suptitle('rough terrain: El-Dorado II model from (0.5, 0.5) toward (5, 5)')
    fig.savefig(path, dpi=80)
    plt.close(fig)


# ----------------------------------------------------------------------------- the command

def run_experiment(name, out_dir, *, values=None, duration: float | None = None,
                   progress='auto', plots_per_run: bool = False,
                   echo: Callable[[str], None] | None = print) -> ExperimentResult:
    """Run the whole experiment ``name`` (a kind or a scenario path) into ``out_dir``.

    ``values`` overrides the sweep values; ``duration`` the run duration (s)
    (a shorter run keeps ``steady_from`` if it still fits, else uses the
    second half); ``plots_per_run`` draws each run's bag plots (the rough
    terrain run always gets them).  ``echo`` prints progress lines and the
    table (None: silent).
    """
    from terrasim_ros.core.engine import GRAVITY
    from terrasim_ros.headless import load_model, run_scenario
    say = echo or (lambda _s: None)
    scenario = load_scenario(name)
    if scenario.experiment is None:
        raise ScenarioError(scenario.source, 'experiment', 'no experiment section; '
                            f'known experiments: {", ".join(EXPERIMENT_KINDS)}')
    if duration is not None:
        scenario = scenario.with_changes(duration=float(duration))
    kind = scenario.experiment.kind
    out = Path(out_dir).expanduser().resolve()
    out.mkdir(parents=True, exist_ok=True)
    runs_dir = out / 'runs'
    t0 = scenario.experiment.steady_from
    if t0 is not None and t0 >= scenario.duration:
        t0 = 0.5 * scenario.duration
    rover = load_model(scenario)[0]
    gravity = float(np.linalg.norm(GRAVITY))
    results = []
    rows = []
    for value, sc in sweep(scenario, values):
        label = sc.name
        say(f'{kind}: running {label} ({sc.duration:g} s simulated)')
        res = run_scenario(sc, runs_dir / label, progress=progress,
                           plots=plots_per_run or kind == 'rough_terrain')
        results.append(res)
        if kind != 'rough_terrain':
            ss = steady_state(res.series, t0)
            row = _sweep_row(kind, value, ss, res.series.wheel_names, res.summary)
            demand = (float(value) if kind == 'drawbar_pull' else
                      rover.total_mass * gravity * math.sin(math.radians(float(value))))
            row['reference_slip'] = reference_slip(rover, load_model(sc)[1], ss['normal_force'],
                                                   demand, gravity=gravity)
            rows.append(row)
    csv_path, json_path, fig_path = out / f'{kind}.csv', out / f'{kind}.json', out / f'{kind}.png'
    if kind == 'rough_terrain':
        return _finish_rough(scenario, results[0], out, csv_path, json_path, fig_path, say,
                             rover)
    _write_csv(csv_path, rows)
    wheels = results[0].series.wheel_names
    _sweep_figure(fig_path, kind, rows, wheels, mass=rover.total_mass, gravity=gravity)
    key = 'resistance_N' if kind == 'drawbar_pull' else 'slope_deg'
    slips = [r['slip_mean'] for r in rows]
    checks = {
        'steady_from_s': t0,
        'slip_increases': bool(all(b > a for a, b in zip(slips, slips[1:]))),
        'rover_mass_kg': rover.total_mass,
    }
    if kind == 'drawbar_pull':
        checks['drawbar_pull_balance_N'] = [r['drawbar_pull_total_N'] - r[key] for r in rows]
    else:
        checks['drawbar_pull_balance_N'] = [
            r['drawbar_pull_total_N'] - rover.total_mass * gravity * math.sin(math.radians(r[key]))
            for r in rows]
        checks['normal_force_balance_N'] = [
            r['normal_force_total_N'] - rover.total_mass * gravity * math.cos(math.radians(r[key]))
            for r in rows]
    _dump_json(json_path, {'experiment': kind, 'scenario': scenario.source, 'rows': rows,
                           'checks': checks})
    say(format_table(kind, rows))
    say(f'table: {csv_path}\nfigure: {fig_path}')
    return ExperimentResult(kind, out, rows, checks, csv_path, json_path, fig_path, results)


def _finish_rough(scenario, res, out, csv_path, json_path, fig_path, say, rover):
    from terrasim_ros.headless import load_model
    s = res.series
    driver = scenario.inputs
    start = (scenario.initial_pose.x, scenario.initial_pose.y)
    goal = driver.goal if isinstance(driver, GoalDriver) else tuple(s.base_position[-1, :2])
    dev = path_deviation(s.base_position[:, :2], start, goal)
    wheels = s.wheel_names
    w4 = 'wheel_4' if 'wheel_4' in wheels else wheels[-1]
    i4 = wheels.index(w4)
    pair = differential_pair(rover)
    q1 = s.joint(pair[0]) if pair else np.zeros_like(s.time)
    q2 = s.joint(pair[1]) if pair else np.zeros_like(s.time)
    data = {'time': s.time, 'x': s.base_position[:, 0], 'y': s.base_position[:, 1],
            'z': s.base_position[:, 2], 'deviation': dev,
            'theta_cl': s.theta_cl[:, i4], 'theta_cr': s.theta_cr[:, i4],
            'roll': s.rpy[:, 0], 'pitch': s.rpy[:, 1], 'yaw': np.unwrap(s.rpy[:, 2]),
            'q1': q1, 'q2': q2, 'slip': s.slip, 'normal': s.normal_forces, 'wheels': wheels}
    cols = ['time', 'x', 'y', 'z', 'deviation', 'theta_cl', 'theta_cr', 'roll', 'pitch', 'yaw',
            'q1', 'q2']
    rows = []
    for k in range(len(s.time)):
        r = {c: float(data[c][k]) for c in cols}
        for i, w in enumerate(wheels):
            r[f'slip_{w}'] = float(s.slip[k, i])
            r[f'normal_force_{w}_N'] = float(s.normal_forces[k, i])
        rows.append(r)
    _write_csv(csv_path, rows)
    dem = load_model(scenario)[2]
    _rough_figure(fig_path, data, dem, start, goal, w4, pair)
    final = s.base_position[-1, :2]
    checks = {
        'goal': list(goal), 'start': list(start),
        'goal_reached': res.summary['goal_reached'],
        'final_distance_to_goal_m': float(np.hypot(*(np.asarray(goal) - final))),
        'max_abs_deviation_m': float(np.max(np.abs(dev))),
        'final_deviation_m': float(dev[-1]),
        'path_length_m': res.summary['distance'],
        'straight_line_m': float(np.hypot(*(np.asarray(goal) - np.asarray(start)))),
        'differential_joints': list(pair) if pair else None,
        'max_abs_q1_plus_q2_rad': float(np.max(np.abs(q1 + q2))),
        'max_abs_q1_rad': float(np.max(np.abs(q1))),
        'theta_cl_range_deg': [float(np.degrees(data['theta_cl'].min())),
                               float(np.degrees(data['theta_cl'].max()))],
        'theta_cr_range_deg': [float(np.degrees(data['theta_cr'].min())),
                               float(np.degrees(data['theta_cr'].max()))],
        'roll_range_deg': [float(np.degrees(data['roll'].min())),
                           float(np.degrees(data['roll'].max()))],
        'pitch_range_deg': [float(np.degrees(data['pitch'].min())),
                            float(np.degrees(data['pitch'].max()))],
        'duration_s': float(s.time[-1]),
    }
    _dump_json(json_path, {'experiment': 'rough_terrain', 'scenario': scenario.source,
                           'checks': checks, 'run': str(res.out_dir)})
    for k, v in checks.items():
        say(f'{k}: {v}')
    say(f'time series: {csv_path}\nfigure: {fig_path}\nbag: {res.out_dir}')
    return ExperimentResult('rough_terrain', out, rows, checks, csv_path, json_path, fig_path,
                            [res])


def _dump_json(path: Path, data) -> None:
    def conv(o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, (np.floating, np.integer)):
            return o.item()
        raise TypeError(type(o))
    path.write_text(json.dumps(data, indent=2, default=conv) + '\n', encoding='utf-8')
