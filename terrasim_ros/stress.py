"""Random teleop-like drives for stress-testing the engine (no ROS).

:func:`random_drive` draws one seeded drive as a user at a joystick makes
them: a rover, a soil, a terrain (flat, rough, or a slope up to 25 deg
facing up, down or across it), and a command schedule of segments held 1-4 s
(stops, forward, reverse, turns in place, arcs, reversals), sent either as a
body twist (through the rover's command limits) or as raw wheel-speed
arrays (steps), with command gaps (the node stops the rover when cmd_vel
times out, then the commands resume).  :func:`run_drive` runs it headless
and measures what bench/stress.py and test/test_engine_stress.py report.

Units: SI.  Everything is deterministic given the seed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from terrasim_ros.core.engine import SimulationError, Simulator

__all__ = ['ROVERS', 'SOILS', 'Drive', 'DriveResult', 'random_drive', 'command', 'run_drive']

ROVERS = ('el_dorado_ii', 'rocker_bogie_6w')
SOILS = ('toyoura_flat', 'toyoura_slope', 'dry_sand_lll', 'hit_lss1', 'lunar_regolith')
_SPEED = {'el_dorado_ii': (0.25, 0.6), 'rocker_bogie_6w': (0.12, 0.4)}   # |vx| m/s, |wz| rad/s


@dataclass
class Drive:
    """One drive: ``segments`` is a list of ``(t_end s, vx m/s, wz rad/s, raw bool)``."""
    seed: int
    rover: str
    soil: str
    terrain: str
    yaw: float
    segments: list = field(default_factory=list)


@dataclass
class DriveResult:
    """What one drive showed (see :func:`run_drive`)."""
    drive: Drive
    failed: str = ''               # SimulationError message, '' if none
    nonfinite: int = 0             # snapshots with a non-finite field
    dropouts: int = 0              # single-step F_N dropouts with sinkage present
    max_fn_over_static: float = 0.0    # flat terrain, body-twist commands only
    max_stop_sinkage_jump_mm: float = 0.0  # flat terrain: sinkage change over a stop
    # flat terrain, stops through the command limits (issue 8's stop criteria):
    # max F_N / static F_N, and max sinkage change / max(2 mm, 20 % static sinkage);
    # straight: out of a straight drive (wz = 0), turn: out of a turn or an arc
    limited_stop_fn_over_static: dict = field(default_factory=lambda: {'straight': 0.0, 'turn': 0.0})
    limited_stop_jump_over_target: dict = field(default_factory=lambda: {'straight': 0.0, 'turn': 0.0})
    # the same stops: dig-in, i.e. how much deeper a wheel sank than both its
    # sinkage before the stop and its static sinkage after the set-down, / the same target
    # (a wheel unloaded while driving that returns to its static sinkage at rest
    # changes its sinkage without digging in)
    limited_stop_digin_over_target: dict = field(default_factory=lambda: {'straight': 0.0, 'turn': 0.0})
    max_wheel_speed_over_limit: float = 0.0  # max |w| / max_speed
    max_rest_speed: float = 0.0    # flat terrain: |v| + 0.35 m |yaw rate| (m/s) from 1.5 s after a stop command
    substep_retries: int = 0
    sim_time: float = 0.0
    mobility: dict = field(default_factory=dict)


def random_drive(seed: int, *, duration: float = 20.0) -> Drive:
    """A seeded random drive of ``duration`` s (see the module docstring)."""
    rng = np.random.default_rng(seed)
    rover = ROVERS[int(rng.integers(len(ROVERS)))]
    soil = SOILS[int(rng.integers(len(SOILS)))]
    kind = rng.choice(['flat', 'rough', 'slope'], p=[0.3, 0.3, 0.4])
    yaw = float(rng.uniform(-math.pi, math.pi))
    if kind == 'flat':
        terrain = 'flat'
    elif kind == 'rough':
        terrain = f'random:{int(rng.integers(0, 20))}'
    else:
        terrain = f'slope:{float(rng.uniform(2.0, 25.0)):.1f}'
        yaw = float(rng.choice([0.0, math.pi, 0.5 * math.pi, -0.5 * math.pi])) + float(rng.normal(0, 0.2))
    vmax, wmax = _SPEED[rover]
    t = 0.0
    segs = []
    raw = bool(rng.random() < 0.3)
    while t < duration:
        t = min(duration, t + float(rng.uniform(1.0, 4.0)))
        kind = rng.choice(['stop', 'forward', 'reverse', 'turn', 'arc', 'gap'],
                          p=[0.2, 0.25, 0.15, 0.15, 0.15, 0.1])
        vx = {'stop': 0.0, 'gap': 0.0, 'forward': rng.uniform(0.3, 1.0) * vmax,
              'reverse': -rng.uniform(0.3, 1.0) * vmax, 'turn': 0.0,
              'arc': rng.uniform(-1.0, 1.0) * vmax}[kind]
        wz = {'turn': rng.uniform(-1.0, 1.0) * wmax, 'arc': rng.uniform(-1.0, 1.0) * wmax}.get(kind, 0.0)
        segs.append((t, float(vx), float(wz), raw))
    return Drive(seed=seed, rover=rover, soil=soil, terrain=terrain, yaw=yaw, segments=segs)


def command(sim, vx: float, wz: float, raw: bool) -> None:
    """Send one segment's command: the body twist ``(vx m/s, wz rad/s)``, through the
    command limits, or (``raw``) its zero-slip wheel speeds and steering angles as
    raw arrays (steps that bypass the limits)."""
    if raw:
        w, a = sim.wheel_commands_for_twist(vx, wz)
        sim.set_wheel_speeds(w)
        if sim.ns:
            sim.set_steering(a)
    else:
        sim.set_body_twist(vx, wz)


def run_drive(drive: Drive, *, dt: float = None, record=None) -> DriveResult:
    """Run ``drive`` headless.  ``record`` (optional callable) gets every snapshot."""
    kw = {} if dt is None else {'dt': dt}
    sim = Simulator(drive.rover, drive.soil, drive.terrain, **kw)
    sim.reset(0.5, 0.5, drive.yaw)
    res = DriveResult(drive=drive)
    s0 = sim.snapshot()
    static = np.maximum(s0.normal_forces, 1e-9)
    jump_target = max(2e-3, 0.2 * float(s0.sinkage.max()))
    flat = drive.terrain == 'flat'
    max_speed = np.array([w.max_speed for w in sim.model.wheels])
    hist = []          # (fn, sinkage) of the last 3 steps, for dropout detection
    stop_ref = None    # sinkage just before a stop on flat ground, and the stop's end time
    rest_from = None   # time from which a stopped rover on flat ground must be at rest
    prev_cmd = None
    counts = {}
    try:
        for (t_end, vx, wz, raw) in drive.segments:
            command(sim, vx, wz, raw)
            moving_before = prev_cmd is not None and (prev_cmd[0] != 0.0 or prev_cmd[1] != 0.0)
            if flat and moving_before and vx == 0.0 and wz == 0.0:
                stop_ref = (sim.snapshot().sinkage.copy(), min(t_end, sim.time + 2.0),
                            'straight' if prev_cmd[1] == 0.0 else 'turn')
            rest_from = sim.time + 1.5 if flat and vx == 0.0 and wz == 0.0 else None
            prev_cmd = (vx, wz)
            while sim.time < t_end - 1e-9:
                sim.step(1)
                s = sim.snapshot()
                if record is not None:
                    record(s)
                fields = (s.base_position, s.base_linear_velocity, s.normal_forces, s.sinkage,
                          s.wheel_speeds, s.wheel_wrenches)
                if not all(np.all(np.isfinite(f)) for f in fields):
                    res.nonfinite += 1
                counts[s.mobility] = counts.get(s.mobility, 0) + 1
                hist.append((s.normal_forces.copy(), s.sinkage.copy()))
                if len(hist) > 3:
                    hist.pop(0)
                if len(hist) == 3:
                    (fa, _), (fb, zb), (fc, _) = hist
                    drop = (fb == 0.0) & (fa > 0.25 * static) & (fc > 0.25 * static) & (zb > 0.0)
                    res.dropouts += int(drop.sum())
                if flat and not raw:
                    res.max_fn_over_static = max(res.max_fn_over_static,
                                                 float((s.normal_forces / static).max()))
                res.max_wheel_speed_over_limit = max(res.max_wheel_speed_over_limit,
                                                     float((np.abs(s.wheel_speeds) / max_speed).max()))
                if rest_from is not None and s.time >= rest_from:
                    res.max_rest_speed = max(res.max_rest_speed, float(
                        np.linalg.norm(s.base_linear_velocity) + 0.35 * abs(s.base_angular_velocity[2])))
                if stop_ref is not None:
                    jump = float(np.abs(s.sinkage - stop_ref[0]).max()) * 1e3
                    res.max_stop_sinkage_jump_mm = max(res.max_stop_sinkage_jump_mm, jump)
                    if not raw:
                        kind = stop_ref[2]
                        res.limited_stop_jump_over_target[kind] = max(
                            res.limited_stop_jump_over_target[kind], 1e-3 * jump / jump_target)
                        digin = float((s.sinkage - np.maximum(stop_ref[0], s0.sinkage)).max())
                        res.limited_stop_digin_over_target[kind] = max(
                            res.limited_stop_digin_over_target[kind], digin / jump_target)
                        res.limited_stop_fn_over_static[kind] = max(
                            res.limited_stop_fn_over_static[kind],
                            float((s.normal_forces / static).max()))
                    if s.time >= stop_ref[1] - 1e-9:
                        stop_ref = None
    except SimulationError as exc:
        res.failed = str(exc)
    res.sim_time = sim.time
    res.substep_retries = sim.substep_retries
    res.mobility = counts
    return res
