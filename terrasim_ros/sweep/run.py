"""One sweep run: a parameter dict (a row of :func:`~terrasim_ros.sweep.spec.expand`) ->
one row of metrics.  Headless, no ROS, no files written.

The run (all from the row, so it is deterministic given the row):

- terrain: an inclined plane of ``slope_deg`` whose uphill direction is
  ``direction_deg`` (CCW) from the rover's heading, plus (``rough_seed`` >=
  0) the seeded rough field of :func:`terrasim_ros.core.terrain.random_rough`
  (``rms_height_m``, ``correlation_length_m``) with its flat start disc at the
  start; 8 m x 8 m at 0.04 m, the start 1.5 m from the rear edge and centred
  across (x in [-1.5, 6.5], y in [-4, 4]);
- the rover is set down at rest at (0, 0), heading +x (the engine's own
  start pose, so the set-down happens once, in ``Simulator(...)``), then
  commanded the body twist ``(speed_m_s, turn_rad_s)`` for ``duration_s``;
- every ``1 / sample_rate_hz`` s a snapshot is taken (the samples the
  metrics use, as :func:`terrasim_ros.headless.summarize` sees them in a
  headless run's bag);
- it ends at the time limit, at the goal (``stop_at_goal``), when the base
  leaves the terrain, or at a :class:`~terrasim_ros.core.engine.SimulationError`.

Metrics (one row; SI units; NaN where undefined):

- ``progress_m``: for ``turn_rad_s == 0`` the displacement along the initial
  heading (signed; backward commands count backward travel as progress);
  otherwise the planar path length of the base; ``progress_speed_m_s`` =
  progress / time simulated;
- ``success``: progress reached ``goal_distance_m`` and the rover is not
  immobilised, ``status`` ``'success'`` or ``'failed'`` (physical) or
  ``'error'`` (the run itself could not be done), ``failure_reason``:
  ``''``, ``'immobilised'`` (mean progress speed over the last
  ``stall_window_s`` below ``stall_fraction`` x |commanded speed|),
  ``'goal not reached'``, ``'left the terrain'``, ``'simulation error: ...'``;
- per wheel ``<w>``: ``slip_mean_<w>``, ``slip_peak_<w>`` (largest |slip|),
  ``sinkage_mean_<w>_m``, ``sinkage_peak_<w>_m`` (0 out of contact), and
  over all wheels ``slip_mean``, ``slip_peak``, ``sinkage_mean_m``,
  ``sinkage_peak_m``;
- ``energy_J`` (positive motor work, the engine's ``energy_used``),
  ``cost_of_transport`` = energy / (m g progress) (NaN for progress <= 1 mm);
- ``peak_tilt_deg`` (angle of the body z axis from vertical, which includes
  the slope), ``peak_roll_deg``, ``peak_pitch_deg`` (largest |roll|, |pitch|);
- ``time_s`` simulated, ``steps``, ``goal_time_s`` (NaN if not reached);
- ``exec_*`` columns describe the execution, not the physics, and differ
  between executions: ``exec_wall_s``, ``exec_worker``, ``exec_attempts``.

A run the engine rejects (``SimulationError``) is a *failed* row with the
metrics of what it ran; any other exception is retried once here and then
becomes an *error* row (``error`` holds it).  ``run_chunk`` runs a batch (one
Dask task).
"""
from __future__ import annotations

import json
import math
import os
import socket
import time
import traceback
from functools import lru_cache

import numpy as np

__all__ = ['run_one', 'run_chunk', 'build_terrain', 'error_row', 'START', 'GRID']

#: Start pose (x, y, yaw) - the engine's default set-down pose.
START = (0.0, 0.0, 0.0)
#: Terrain grid: size (m), resolution (m), origin (m) of sample (0, 0).
GRID = {'size': (8.0, 8.0), 'resolution': 0.04, 'origin': (-1.5, -4.0)}


@lru_cache(maxsize=8)
def _rover(ref: str):
    from terrasim_ros.core.rover import load_rover
    return load_rover(ref)


@lru_cache(maxsize=8)
def _soil_data(ref: str):
    import yaml
    from terrasim_ros.paths import resolve_named
    path = resolve_named('soils', ref)
    return path, yaml.safe_load(path.read_text(encoding='utf-8'))


@lru_cache(maxsize=64)
def _soil(ref: str, overrides: str):
    from terrasim_ros.core.soil import soil_from_mapping
    path, data = _soil_data(ref)
    return soil_from_mapping({**data, **json.loads(overrides)}, source=path)


@lru_cache(maxsize=16)
def build_terrain(slope_deg: float, direction_deg: float, rough_seed: int,
                  rms_height: float, correlation_length: float):
    """The run's DEM (see the module docstring); cached (DEMs are immutable)."""
    from terrasim_ros.core import terrain as T
    plane = T.incline(slope_deg, direction_deg + math.degrees(START[2]), through=START[:2],
                      **GRID)
    if rough_seed < 0:
        return plane
    rough = T.random_rough(int(rough_seed), rms_height=rms_height,
                           correlation_length=correlation_length, flat_center=START[:2],
                           **GRID)
    return T.DEM(np.asarray(plane.heights) + np.asarray(rough.heights), plane.origin,
                 plane.resolution,
                 source=f'slope:{slope_deg:g}:{direction_deg:g}+random:{rough_seed}:'
                        f'{rms_height:g}:{correlation_length:g}')


def run_one(params: dict) -> dict:
    """Run one sweep row; return its metrics (see the module docstring).

    Raises only for a run that cannot be done at all (bad parameters, missing
    files); a :class:`SimulationError` is a failed row.
    """
    from terrasim_ros.core.engine import DEFAULT_DT, SimulationError, Simulator
    from terrasim_ros.core.scenario import Inputs, Schedule, Segment, Scenario
    from terrasim_ros.headless import _SeriesBuilder, summarize
    wall0 = time.perf_counter()
    rover = _rover(params['rover'])
    soil = _soil(params['soil'], params['soil_overrides'])
    dem = build_terrain(float(params['slope_deg']), float(params['direction_deg']),
                        int(params['rough_seed']), float(params['rms_height_m']),
                        float(params['correlation_length_m']))
    dt = params.get('dt_s')
    dt = DEFAULT_DT if dt is None or (isinstance(dt, float) and math.isnan(dt)) else float(dt)
    speed, turn = float(params['speed_m_s']), float(params['turn_rad_s'])
    duration = float(params['duration_s'])
    goal = float(params['goal_distance_m'])
    total = max(1, int(round(duration / dt)))
    spp = max(1, int(round(1.0 / (float(params['sample_rate_hz']) * dt))))
    heading = np.array([math.cos(START[2]), math.sin(START[2])])

    def progress(xy, xy0, path_len):
        return float((xy - xy0) @ heading) * math.copysign(1.0, speed) if turn == 0.0 \
            else path_len

    series = _SeriesBuilder()
    failure = ''
    goal_time = math.nan
    sim = None
    try:
        sim = Simulator(rover, soil, dem, dt=dt)
        snap = sim.snapshot()
        series.add(snap)
        xy0 = np.array(snap.base_position[:2], dtype=float)
        last_xy, path_len = xy0.copy(), 0.0
        sim.set_body_twist(speed, turn)
        k = 0
        while k < total:
            n = min(spp, total - k)
            sim.step(n)
            k += n
            snap = sim.snapshot()
            series.add(snap)
            xy = np.array(snap.base_position[:2], dtype=float)
            path_len += float(np.hypot(*(xy - last_xy)))
            last_xy = xy
            if not bool(np.all(dem.contains(xy[0], xy[1]))):
                failure = 'left the terrain'
                break
            if math.isnan(goal_time) and progress(xy, xy0, path_len) >= goal:
                goal_time = float(snap.time)
                if params['stop_at_goal']:
                    break
    except SimulationError as exc:
        failure = f'simulation error: {exc}'
        if sim is None or not series.rows:
            return _failed_without_samples(params, failure, wall0)
        snap = sim.snapshot()
        if float(snap.time) > series.last_time():
            series.add(snap)
    s = series.build()
    scenario = Scenario(name=f'run_{params["run_index"]}', rover=params['rover'],
                        soil=params['soil'], terrain=dem.source, duration=duration,
                        inputs=Schedule((Segment(None, Inputs(body_twist=(speed, turn))),)),
                        dt=dt, publish_rate=float(params['sample_rate_hz']))
    summ = summarize(s, snap, scenario=scenario, dt=dt, steps=int(sim.steps), wall_time=0.0,
                     interrupted=False, error=failure or None, goal_reached=None,
                     message_count=0)
    t = s.time
    xy = s.base_position[:, :2]
    seg = np.hypot(*np.diff(xy, axis=0).T) if len(xy) > 1 else np.zeros(0)
    prog_series = ((xy - xy[0]) @ heading) * math.copysign(1.0, speed) if turn == 0.0 \
        else np.concatenate([[0.0], np.cumsum(seg)])
    prog = float(prog_series[-1])
    sim_time = float(t[-1])
    row = {'status': 'success', 'success': False, 'failure_reason': failure, 'error': ''}
    # immobilised: mean progress speed over the final window
    window = float(params['stall_window_s'])
    stalled = False
    if sim_time >= window and not failure and math.isnan(goal_time):
        j = int(np.searchsorted(t, sim_time - window - 1e-9))
        v_end = (prog_series[-1] - prog_series[j]) / max(t[-1] - t[j], 1e-9)
        stalled = v_end < float(params['stall_fraction']) * abs(speed)
    if not failure:
        if not math.isnan(goal_time):
            row['success'] = True
        else:
            failure = 'immobilised' if stalled else 'goal not reached'
    if failure:
        row['status'], row['failure_reason'] = 'failed', failure
    wheels = summ['wheels']
    for name, w in wheels.items():
        row[f'slip_mean_{name}'] = w['slip_mean']
        row[f'slip_peak_{name}'] = w['slip_peak']
        row[f'sinkage_mean_{name}_m'] = w['sinkage_mean']
        row[f'sinkage_peak_{name}_m'] = w['sinkage_peak']
    row['slip_mean'] = float(np.mean([w['slip_mean'] for w in wheels.values()]))
    row['slip_peak'] = float(max(w['slip_peak'] for w in wheels.values()))
    row['sinkage_mean_m'] = float(np.mean([w['sinkage_mean'] for w in wheels.values()]))
    row['sinkage_peak_m'] = float(max(w['sinkage_peak'] for w in wheels.values()))
    q = s.base_quaternion
    cos_tilt = np.clip(1.0 - 2.0 * (q[:, 0] ** 2 + q[:, 1] ** 2), -1.0, 1.0)
    energy = float(summ['energy_used'])
    weight = rover.total_mass * float(np.linalg.norm(sim.gravity))
    row.update({
        'progress_m': prog,
        'progress_speed_m_s': prog / sim_time if sim_time > 0 else math.nan,
        'energy_J': energy,
        'cost_of_transport': energy / (weight * prog) if prog > 1e-3 else math.nan,
        'peak_tilt_deg': float(np.degrees(np.max(np.arccos(cos_tilt)))),
        'peak_roll_deg': float(np.degrees(np.max(np.abs(s.rpy[:, 0])))),
        'peak_pitch_deg': float(np.degrees(np.max(np.abs(s.rpy[:, 1])))),
        'time_s': sim_time, 'steps': int(sim.steps), 'goal_time_s': goal_time,
    })
    row.update(_exec(wall0))
    return row


def _exec(wall0: float, attempts: int = 1) -> dict:
    return {'exec_wall_s': time.perf_counter() - wall0,
            'exec_worker': f'{socket.gethostname()}:{os.getpid()}',
            'exec_attempts': attempts}


def _failed_without_samples(params, failure, wall0) -> dict:
    row = {'status': 'failed', 'success': False, 'failure_reason': failure, 'error': '',
           'time_s': 0.0, 'steps': 0}
    row.update(_exec(wall0))
    return row


def error_row(params: dict, error: str, *, attempts: int) -> dict:
    """The row of a run that could not be done: ``status='error'``, ``error`` = the reason."""
    row = {'status': 'error', 'success': False, 'failure_reason': 'error', 'error': error}
    row.update(_exec(time.perf_counter(), attempts))
    row['exec_wall_s'] = math.nan
    return row


def run_chunk(chunk: list) -> list:
    """Run a batch of parameter dicts; return ``[params | metrics]`` rows (one Dask task).

    A run raising anything but a SimulationError is tried once more; a second
    failure gives an :func:`error_row`.
    """
    rows = []
    for params in chunk:
        metrics = None
        for attempt in (1, 2):
            try:
                metrics = run_one(params)
                metrics['exec_attempts'] = attempt
                break
            except Exception as exc:  # noqa: BLE001 - becomes the row's error
                frame = traceback.extract_tb(exc.__traceback__)[-1]
                last = (f'{type(exc).__name__}: {exc} '
                        f'(at {os.path.basename(frame.filename)}:{frame.lineno})')
        if metrics is None:
            metrics = error_row(params, last, attempts=2)
        rows.append({**params, **metrics})
    return rows


def warm_up() -> str:
    """Import and compile what a run needs (a 0.1 s run on flat ground); returns the pid.

    Called once per worker before timing in ``bench/sweep.py``."""
    from terrasim_ros.sweep.spec import run_key
    p = {'run_index': -1, 'rover': 'el_dorado_ii', 'soil': 'toyoura_flat',
         'soil_overrides': '{}', 'slope_deg': 0.0, 'direction_deg': 0.0, 'rough_seed': -1,
         'rms_height_m': 0.0, 'correlation_length_m': 0.5, 'speed_m_s': 0.05,
         'turn_rad_s': 0.0, 'duration_s': 0.1, 'goal_distance_m': 1.0, 'stop_at_goal': True,
         'dt_s': math.nan, 'sample_rate_hz': 20.0, 'stall_window_s': 3.0,
         'stall_fraction': 0.1}
    p['run_key'] = run_key(p)
    run_one(p)
    return f'{socket.gethostname()}:{os.getpid()}'
