"""The predictive-display course of ``terrasim demo predictive`` and bench/predictive.py.

The remote rover (El-Dorado II) drives on the *true* world: a fine DEM
(0.05 m: seeded roughness, RMS 15 mm, correlation 0.3 m, on a soft slope of
:data:`SLOPE_DEG` rising along +x from x = 1 m to 4 m) and Toyoura sand as
identified for slopes (soil A).  The operator's predictor knows a coarse map
(the fine DEM block-averaged to 0.25 m, as from orbital data) and a soil off
by a realistic amount (:data:`OPERATOR_SOIL_ERROR`).  A scripted operator
(:func:`operator_command`, 10 Hz) drives up the slope, turns across it,
traverses it and turns back, :data:`COURSE_SECONDS` s in all.

:func:`run_headless` plays the course without ROS: the true rover is a
Simulator driven by the commands as received (uplink latency), telemetry is
its snapshot at the newest 50 Hz publication older than the downlink
latency, and at every tick it compares (a) the predictor, (b) kinematic dead
reckoning and (c) the delayed telemetry against the true pose at ``t_eff``.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from terrasim_ros.core.engine import SimulationError, Simulator
from terrasim_ros.core.soil import load_soil
from terrasim_ros.core.terrain import DEM, random_rough
from terrasim_ros.predictive.baselines import dead_reckoning
from terrasim_ros.predictive.commands import Schedule, ScheduleCursor, make_event
from terrasim_ros.predictive.predictor import Predictor, PredictorConfig
from terrasim_ros.predictive.telemetry import Telemetry

ROVER = 'el_dorado_ii'
TRUE_SOIL = 'toyoura_slope'
SLOPE_DEG = 10.0
COURSE_SECONDS = 40.0
TELEMETRY_RATE = 50.0
#: relative errors of the operator's soil (K_s, phi, n0, c, k): typical of soil
#: parameters estimated from orbit / a few field samples
OPERATOR_SOIL_ERROR = dict(K_s=0.30, phi=-0.08, n0=0.10, c=0.5, k=0.3)
#: the spread the predictor assumes for them (relative sd) and its map noise
SOIL_SPREAD = dict(K_s=0.3, n0=0.1, n1=0.15, c=0.5, phi=0.08, k=0.3)
DEM_NOISE = 0.01


def true_dem() -> DEM:
    """Fine DEM (0.05 m) of the true world: roughness on a 10-degree soft slope."""
    rough = random_rough(11, size=(9.0, 8.0), resolution=0.05, origin=(-1.5, -3.0), rms_height=0.015,
                         correlation_length=0.3, flat_center=(0.0, 0.0), flat_radius=0.6,
                         flat_blend=0.4)
    ny, nx = rough.heights.shape
    x = rough.origin[0] + rough.resolution * np.arange(nx)
    t = np.clip((x - 1.0) / 3.0, 0.0, 1.0)
    # C1 ramp: 0 below x = 1, slope tan(SLOPE) in the middle, plateau beyond x = 4
    g = math.tan(math.radians(SLOPE_DEG))
    ramp = np.where(x < 1.0, 0.0, np.where(x > 4.0, 3.0 * g, 3.0 * g * t))
    ramp = np.convolve(np.pad(ramp, 5, mode='edge'), np.ones(11) / 11, mode='valid')
    return DEM(np.asarray(rough.heights) + ramp[None, :], rough.origin, rough.resolution,
               source='course:fine')


def coarse_dem(fine: DEM, resolution: float = 0.25) -> DEM:
    """``fine`` block-averaged to ``resolution`` (an integer multiple of its spacing)."""
    k = int(round(resolution / fine.resolution))
    h = np.asarray(fine.heights)
    ny, nx = (h.shape[0] // k) * k, (h.shape[1] // k) * k
    blocks = h[:ny, :nx].reshape(ny // k, k, nx // k, k).mean(axis=(1, 3))
    origin = (fine.origin[0] + 0.5 * (k - 1) * fine.resolution,
              fine.origin[1] + 0.5 * (k - 1) * fine.resolution)
    return DEM(blocks, origin, k * fine.resolution, source=f'course:coarse{resolution:g}')


def operator_soil():
    """The operator's estimate of soil A (:data:`OPERATOR_SOIL_ERROR` applied)."""
    s = load_soil(TRUE_SOIL)
    e = OPERATOR_SOIL_ERROR
    return dataclasses.replace(
        s, name=f'{s.name}_operator', k_c=s.k_c * (1 + e['K_s']), k_phi=s.k_phi * (1 + e['K_s']),
        friction_angle=s.friction_angle * (1 + e['phi']), n0=s.n0 * (1 + e['n0']),
        cohesion=s.cohesion * (1 + e['c']), k=s.k * (1 + e['k']), k_y=s.k_y * (1 + e['k']))


def true_factors(keys) -> dict:
    """{key: true / operator value} of the soil groups ``keys`` (what a calibration should find)."""
    from terrasim_ros.predictive.ensemble import SOIL_KEYS
    t, o = load_soil(TRUE_SOIL), operator_soil()
    return {k: getattr(t, SOIL_KEYS[k][0]) / getattr(o, SOIL_KEYS[k][0]) for k in keys}


def operator_command(t: float) -> tuple:
    """The scripted operator's cmd_vel ``(v_x m/s, w_z rad/s)`` at send time ``t`` (s)."""
    if t < 12.0:
        return 0.12, 0.0                  # up the slope
    if t < 20.0:
        return 0.10, 0.2                  # turn left on the slope
    if t < 28.0:
        return 0.12, 0.0                  # traverse across the slope
    if t < 34.0:
        return 0.10, -0.25                # turn right, back up
    return 0.12, 0.0


def course_events(t_end: float = COURSE_SECONDS, rate: float = 10.0) -> list:
    return [make_event(k / rate, 'twist', operator_command(k / rate)) for k in range(int(t_end * rate))]


@dataclass
class TrueRun:
    """The remote rover's run: snapshots at the telemetry rate (``times`` (n,) s)."""
    times: np.ndarray
    snaps: list
    error: str = ''

    def at(self, t: float):
        """Newest snapshot at or before ``t`` (s)."""
        i = int(np.searchsorted(self.times, t + 1e-9)) - 1
        return self.snaps[max(i, 0)]

    def position(self, t: float) -> np.ndarray:
        """True base position (3,) at ``t`` (linear between snapshots)."""
        i = int(np.clip(np.searchsorted(self.times, t) - 1, 0, len(self.times) - 2))
        a, b = self.snaps[i], self.snaps[i + 1]
        w = (t - self.times[i]) / (self.times[i + 1] - self.times[i])
        return (1 - w) * np.asarray(a.base_position) + w * np.asarray(b.base_position)


def run_true(events, uplink: float, t_end: float, *, dem: Optional[DEM] = None, soil=TRUE_SOIL) -> TrueRun:
    sim = Simulator(ROVER, soil, dem if dem is not None else true_dem())
    cursor = ScheduleCursor(Schedule.from_events(events, uplink, timeout=0.5), sim, 0.0)
    per = int(round(1.0 / (TELEMETRY_RATE * sim.dt)))
    times, snaps = [0.0], [sim.snapshot()]
    n_total = int(round(t_end / sim.dt))
    err = ''
    for n in range(n_total):
        cursor.advance(n * sim.dt)
        try:
            sim.step(1)
        except SimulationError as exc:           # the lead is fixing these; keep what we have
            err = str(exc)
            break
        if (n + 1) % per == 0:
            times.append(sim.time)
            snaps.append(sim.snapshot())
    return TrueRun(np.array(times), snaps, err)


@dataclass
class Tick:
    now: float
    t_eff: float
    err_model: float
    err_deadreckoning: float
    err_delayed: float
    inside: bool
    wall_s: float
    prediction: object


def run_headless(*, rtt: float = 2.56, ensemble: int = 16, horizon: float = 10.0,
                 tick_every: float = 4.0, t_first: float = 4.0, t_end: float = COURSE_SECONDS,
                 ensemble_dt: float = 0.01, dt: float = 0.005, exact: bool = False,
                 true_map: bool = False, true_soil: bool = False, calibrate: bool = True,
                 observe_every: float = 0.5, log=print) -> tuple:
    """Play the course; return ``(true_run, ticks, predictor)``.

    ``rtt`` (s) split evenly into uplink and downlink; a tick every
    ``tick_every`` s from ``t_first`` while ``t_eff <= t_end - 0.1``;
    ``exact``: the predictor gets the true DEM and soil (and no noise);
    ``true_map`` / ``true_soil``: only the map / only the soil (diagnosis);
    ``calibrate``: online soil calibration (:mod:`.calibration`), fed the
    delayed telemetry every ``observe_every`` s (as the predictor node at its
    default 2 Hz sees it) between the ticks.
    """
    L_u = L_d = 0.5 * rtt
    events = course_events(t_end)
    fine = true_dem()
    log(f'true run: {t_end:g} s of the course (uplink {L_u:g} s)')
    truth = run_true(events, L_u, t_end, dem=fine)
    if truth.error:
        log(f'true run stopped at {truth.times[-1]:.2f} s: {truth.error}')
    cfg = PredictorConfig(horizon=horizon, ensemble=1 if exact else ensemble, dt=dt, ensemble_dt=ensemble_dt,
                          soil_spread={} if exact else SOIL_SPREAD, dem_noise=0.0 if exact else DEM_NOISE,
                          dem_correlation=1.0, calibrate=calibrate)
    pred = Predictor(ROVER, TRUE_SOIL if exact or true_soil else operator_soil(),
                     fine if exact or true_map else coarse_dem(fine), cfg)
    hist = pred.new_history()
    ticks = []
    sent = 0
    now = t_first
    t_obs = observe_every
    while now + L_u <= min(t_end, truth.times[-1]) - 0.1:
        while calibrate and t_obs < now - 1e-9:       # the telemetry that arrived between ticks
            if t_obs >= L_d:
                pred.observe(Telemetry.from_snapshot(truth.at(t_obs - L_d)))
            t_obs += observe_every
        while sent < len(events) and events[sent].stamp <= now + 1e-9:
            e = events[sent]
            hist.add(e.stamp, e.kind, e.values)
            sent += 1
        snap = truth.at(now - L_d)
        tel = Telemetry.from_snapshot(snap)
        wall = time.perf_counter()
        p = pred.predict(tel, hist, now, L_u, downlink=L_d)
        wall = time.perf_counter() - wall
        true_xy = truth.position(p.t_eff)[:2]
        dr = dead_reckoning(tel.position[0], tel.position[1], tel.yaw, tel.stamp, p.t_eff, hist.events, L_u,
                            timeout=0.5, timeout_until=p.t_eff)
        t = Tick(now, p.t_eff, float(np.hypot(*(p.effect_pose[:2] - true_xy))),
                 float(np.hypot(dr[0] - true_xy[0], dr[1] - true_xy[1])),
                 float(np.hypot(*(tel.position[:2] - true_xy))), p.inside_envelope(true_xy), wall, p)
        ticks.append(t)
        log(f'  now={now:5.1f} s  model {t.err_model:.3f} m  dead-reckoning {t.err_deadreckoning:.3f} m  '
            f'delayed {t.err_delayed:.3f} m  inside={t.inside}  r={p.envelope_radius[p.i_eff]:.3f} m  '
            f'{1e3 * wall:.0f} ms ({len(pred.members)} members, {p.member_steps} steps)'
            + (f'  soil x{fmt_factors(p.soil_factors)}' if p.soil_factors else '')
            + (f'  failed={int(p.failed.sum())} (first: {p.errors[0][:90]})' if p.failed.any() else ''))
        now += tick_every
    return truth, ticks, pred


def fmt_factors(factors: dict) -> str:
    return ' '.join(f'{k}={v:.3f}' for k, v in factors.items())


def summary(ticks, rtt: float) -> dict:
    """The bench numbers: medians of the errors, envelope coverage, mean wall time per tick."""
    if not ticks:
        raise RuntimeError('no predictor tick ran: nothing measured')
    return dict(rtt_s=rtt, err_model_m=float(np.median([t.err_model for t in ticks])),
                err_deadreckoning_m=float(np.median([t.err_deadreckoning for t in ticks])),
                err_delayed_m=float(np.median([t.err_delayed for t in ticks])),
                envelope_coverage=float(np.mean([t.inside for t in ticks])),
                predict_ms=float(1e3 * np.mean([t.wall_s for t in ticks])))


def result_line(s: dict) -> str:
    return (f"predictive rtt_s={s['rtt_s']:g} err_model_m={s['err_model_m']:.4f} "
            f"err_deadreckoning_m={s['err_deadreckoning_m']:.4f} err_delayed_m={s['err_delayed_m']:.4f} "
            f"envelope_coverage={s['envelope_coverage']:.3f} predict_ms={s['predict_ms']:.1f}")
