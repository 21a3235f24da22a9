"""The predictor: committed window, horizon, ensemble envelope and risk (issue 9).

Times are on the rover's clock (s; the simulator's stamps).  At operator time
``now`` with uplink latency ``L_u``:

* the newest telemetry describes the rover at ``t_tel`` (``now - t_tel`` is
  the downlink delay plus the telemetry period);
* a command sent now takes effect at ``t_eff = now + L_u``;
* the **committed window** ``[t_tel, t_eff]``: the commands already sent
  (history, each applied at ``stamp + L_u``) that the rover executes whatever
  the operator does now;
* the **horizon** ``[t_eff, t_eff + horizon]``: the newest command continued
  (the operator keeps sending it; no command timeout), or, in a what-if, a
  given command sequence.

Every member (:mod:`.ensemble`) is set to the telemetry state and rolled out
over both.  The nominal member gives the committed path, the predicted path
and the pose at ``t_eff``.  The envelope at each sample time is a disc around
the nominal position of radius ``max_i |p_i - p_0| + envelope_margin``
(members that failed are excluded from the spread and counted in the risk).
When members 1.. step at ``ensemble_dt`` != ``dt``, ``p_0`` in that spread
is the *spread reference*, member 0's soil and map stepped at
``ensemble_dt`` (one more rollout), so that the envelope measures the
soil and map uncertainty and not the step's own bias.

With ``calibrate`` the tick first updates the online soil calibration
(:mod:`.calibration`) from the telemetry that arrived since the last one
(:meth:`Predictor.observe` and the tick's own sample) and re-centres the
ensemble on it.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from terrasim_ros.core.dynamics import forward_kinematics, state_at_rest
from terrasim_ros.predictive.calibration import CalibrationConfig, Calibrator
from terrasim_ros.predictive.commands import CommandHistory, Schedule, make_event
from terrasim_ros.predictive.ensemble import REFERENCE, Members, RolloutRequest, default_backend
from terrasim_ros.predictive.telemetry import Telemetry, state_from_telemetry


@dataclass(frozen=True)
class PredictorConfig:
    """Parameters of a :class:`Predictor` (SI units).

    ``horizon`` (s) beyond ``t_eff``; ``sample_dt`` (s) of the output paths;
    ``ensemble`` members (>= 1, member 0 nominal); ``soil_spread`` {key:
    relative sd} over K_s, n0, n1, c, phi, k; ``dem_noise`` (m) and
    ``dem_correlation`` (m); ``dt`` (s) of the nominal member and
    ``ensemble_dt`` (s) of the others (None = ``dt``); ``cmd_timeout`` (s)
    the rover's command timeout inside the committed window (0 = none);
    ``envelope_margin`` (m) added to the ensemble spread; risk limits:
    ``max_sinkage_ratio`` (sinkage / wheel radius), ``max_slip`` (-),
    ``max_tilt_ratio`` (tilt / static stability limit), the slip limit only
    when exceeded for ``slip_time`` s on end (spin-up transients are not a
    hazard); immobilisation when a
    member's horizontal speed stays below ``stall_fraction`` of its
    commanded rim speed (> ``stall_min_speed`` m/s) for ``stall_time`` s, or
    it fails; ``stale_after`` (s) telemetry age beyond the downlink delay that
    marks a prediction stale.  ``calibrate``: estimate soil corrections online
    from the telemetry (:mod:`.calibration`, settings ``calibration``) and
    centre the ensemble on them.
    """
    horizon: float = 10.0
    sample_dt: float = 0.1
    ensemble: int = 1
    soil_spread: dict = field(default_factory=dict)
    dem_noise: float = 0.0
    dem_correlation: float = 1.0
    dt: float = 0.005
    ensemble_dt: Optional[float] = None
    cmd_timeout: float = 0.5
    envelope_margin: float = 0.05
    max_sinkage_ratio: float = 0.5
    max_slip: float = 0.6
    max_tilt_ratio: float = 0.7
    stall_fraction: float = 0.2
    stall_min_speed: float = 0.02
    stall_time: float = 1.0
    slip_time: float = 0.5
    stale_after: float = 1.0
    seed: int = 0
    calibrate: bool = False
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)


@dataclass
class Risk:
    """Risk over committed window and horizon, worst over the ensemble.

    ``peak_sinkage_ratio`` (sinkage / radius), ``peak_slip`` (-),
    ``peak_tilt`` (rad), ``stability_limit`` (rad, static tip-over tilt of the
    rover), ``tilt_ratio`` = peak_tilt / stability_limit, ``immobilised``
    (number of members), ``failed`` (members ended by a SimulationError),
    ``time_to_violation`` (s from ``now``, inf = none; negative = already in
    the committed past), ``violation`` (which limit), ``nominal`` (the same
    peaks of member 0 as a dict).
    """
    peak_sinkage_ratio: float
    peak_slip: float
    peak_tilt: float
    stability_limit: float
    tilt_ratio: float
    immobilised: int
    failed: int
    time_to_violation: float
    violation: str
    nominal: dict

    @property
    def level(self) -> int:
        """0 OK, 1 WARN (a limit is reached somewhere in the ensemble), 2 ERROR (nominal)."""
        if self.nominal.get('violation'):
            return 2
        return 1 if self.violation else 0


@dataclass
class Prediction:
    """One predictor tick.

    ``now``, ``t_tel``, ``t_eff`` (s); ``times`` (k,) sample times from
    ``t_tel`` to ``t_eff + horizon``; ``i_eff`` the index of ``t_eff``;
    ``poses`` (N, k, 7) of every member; ``nominal`` (k, 7) = member 0;
    ``committed`` = ``nominal[:i_eff+1]``, ``path`` = ``nominal[i_eff:]``;
    ``effect_pose`` (7,) and ``effect_twist`` (6,) (base frame) at ``t_eff``;
    ``envelope_radius`` (k,) m about the nominal xy; ``failed`` (N,) bool;
    ``risk``; ``stale`` (telemetry older than the downlink delay + ``stale_after``);
    ``wall_s`` (s) the tick's wall time; ``member_steps`` engine steps run;
    ``calibration`` the tick's :class:`~.calibration.CalibrationUpdate` (None
    when not calibrating) and ``soil_factors`` {key: factor} the calibrated
    corrections of the operator's soil in force for this tick; ``reference``
    (k, 7) the spread reference (member 0's soil and map at ``ensemble_dt``)
    when members 1.. step at another dt than member 0, else None;
    ``calibration_s`` (s) of ``wall_s`` spent on the calibration update and
    on rebuilding the members on it.
    """
    now: float
    t_tel: float
    t_eff: float
    times: np.ndarray
    i_eff: int
    poses: np.ndarray
    effect_twist: np.ndarray
    envelope_radius: np.ndarray
    failed: np.ndarray
    risk: Risk
    stale: bool
    telemetry_age: float
    wall_s: float
    member_steps: int
    errors: tuple = ()
    calibration: object = None
    soil_factors: dict = field(default_factory=dict)
    reference: Optional[np.ndarray] = None
    calibration_s: float = 0.0

    @property
    def nominal(self) -> np.ndarray:
        return self.poses[0]

    @property
    def committed(self) -> np.ndarray:
        return self.poses[0, :self.i_eff + 1]

    @property
    def path(self) -> np.ndarray:
        return self.poses[0, self.i_eff:]

    @property
    def effect_pose(self) -> np.ndarray:
        return self.poses[0, self.i_eff]

    def inside_envelope(self, xy, t: Optional[float] = None) -> bool:
        """Whether the point ``xy`` (2,) m lies in the envelope at time ``t`` (default t_eff)."""
        i = self.i_eff if t is None else int(np.argmin(np.abs(self.times - t)))
        return float(np.hypot(*(np.asarray(xy) - self.poses[0, i, :2]))) <= self.envelope_radius[i]


def static_stability_limit(model) -> float:
    """Static tip-over tilt (rad) of ``model`` at q = 0 on flat ground: the smallest
    ``atan(d / h)`` over the edges of the wheel-contact support polygon, ``d``
    the horizontal distance of the centre of mass to the edge and ``h`` its
    height above the contact plane."""
    st = state_at_rest(model)
    kin = forward_kinematics(model, st)
    mass = np.asarray(model.mass, dtype=float)
    com = (mass[:, None] * kin.com_positions).sum(0) / mass.sum()
    r = np.asarray(model.wheel_radius, dtype=float)
    feet = kin.wheel_centres.copy()
    feet[:, 2] -= r
    pts = feet[:, :2]
    # convex hull (monotone chain)
    P = sorted(map(tuple, pts))
    if len(P) < 3:
        return math.pi / 2

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    lower, upper = [], []
    for p in P:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(P):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    hull = np.array(lower[:-1] + upper[:-1])
    h = float(com[2] - feet[:, 2].mean())
    dmin = math.inf
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        e = b - a
        d = abs(e[0] * (com[1] - a[1]) - e[1] * (com[0] - a[0])) / float(np.hypot(*e))
        dmin = min(dmin, d)
    return math.atan2(dmin, max(h, 1e-6))


def _persistent(mask: np.ndarray, duration: float, dt: float) -> np.ndarray:
    """``mask`` (k,) bool reduced to the samples at which it has held for ``duration`` s
    (``round(duration / dt)`` samples) on end; the first such sample is the violation time."""
    n = max(1, int(round(duration / dt)))
    run = np.convolve(mask.astype(float), np.ones(n), mode='full')[:len(mask)]
    return run >= n - 1e-9


class Predictor:
    """Predicts the remote rover from delayed telemetry and the commands sent.

    ``Predictor(rover, soil, terrain, config)``: the operator's rover, soil and
    DEM (names, paths or objects as for ``Simulator``).  ``backend`` runs the
    member rollouts (default ``ensemble.default_backend()``: parallel threads).
    """

    def __init__(self, rover, soil, terrain, config: PredictorConfig = PredictorConfig(), *,
                 backend=None):
        self.config = config
        self.members = Members(rover, soil, terrain, ensemble=config.ensemble,
                               soil_spread=config.soil_spread, dem_noise=config.dem_noise,
                               dem_correlation=config.dem_correlation, dt=config.dt,
                               ensemble_dt=config.ensemble_dt, seed=config.seed)
        self.model = self.members.nominal.model
        self.backend = backend or default_backend()
        self.stability_limit = static_stability_limit(self.model)
        self._abort = threading.Event()
        self.calibrator = None
        if config.calibrate:
            self.calibrator = Calibrator(self.model, self.members.soil, self.members.terrain,
                                         config.calibration, spread=config.soil_spread,
                                         dt=config.dt, abort=self._abort.is_set)

    def abort(self) -> None:
        """Stop a tick in progress (from another thread, e.g. at shutdown): its rollouts
        raise :class:`~.ensemble.RolloutAborted`, and so does every later tick."""
        self._abort.set()

    def observe(self, telemetry: Telemetry) -> bool:
        """Offer a telemetry sample to the calibration between ticks (every tick offers
        its own); False when not calibrating or not newer than the newest sample.
        Raises :class:`TelemetryError` for an unusable sample."""
        tel = telemetry.validated()
        state_from_telemetry(self.model, tel)          # unknown joints etc. raise here
        return self.calibrator.observe(tel) if self.calibrator is not None else False

    def new_history(self, keep: float = 60.0) -> CommandHistory:
        return CommandHistory(nw=len(self.model.wheels), ns=len(self.model.steering), keep=keep)

    # ---------------------------------------------------------------- ticks
    def predict(self, telemetry: Telemetry, history, now: float, uplink: float, *,
                horizon: Optional[float] = None, plan: Sequence = (),
                downlink: Optional[float] = None) -> Prediction:
        """One tick (see the module docstring).

        ``history``: a :class:`CommandHistory` or a sequence of
        :class:`CommandEvent`; ``now`` (s, rover clock), ``uplink`` (s, >= 0);
        ``plan``: what-if commands ``[(duration s, kind, values)]`` executed
        one after another from ``t_eff`` instead of continuing the newest
        command (the last one is held to the horizon's end); ``downlink`` (s,
        default = ``uplink``) the expected telemetry delay: the prediction is
        stale when the sample is older than ``downlink + stale_after``.
        Raises :class:`TelemetryError` for an unusable sample.
        """
        wall0 = time.perf_counter()
        cfg = self.config
        horizon = cfg.horizon if horizon is None else float(horizon)
        tel = telemetry.validated()
        for name, v in (('now', now), ('uplink', uplink), ('horizon', horizon)):
            if not math.isfinite(float(v)):
                raise ValueError(f'predict: {name} is {v}, not finite')
        if uplink < 0 or horizon < 0:
            raise ValueError(f'predict: uplink ({uplink}) and horizon ({horizon}) must be >= 0 s')
        state, extras = state_from_telemetry(self.model, tel)
        t_tel = tel.stamp
        t_eff = max(float(now) + float(uplink), t_tel)
        events = history.events if isinstance(history, CommandHistory) else tuple(history)
        cal, cal_s = None, 0.0
        if self.calibrator is not None and not plan:
            cal0 = time.perf_counter()
            self.calibrator.observe(tel)
            cal = self.calibrator.update(events, float(uplink), timeout=cfg.cmd_timeout)
            if cal.n > 0:                            # the estimate changed
                self.members.set_calibration(self.calibrator.keys, self.calibrator.mean,
                                             self.calibrator.cov)
            cal_s = time.perf_counter() - cal0
        schedule = Schedule.from_events(events, uplink, timeout=cfg.cmd_timeout, timeout_until=t_eff)
        if plan:
            nw, ns = len(self.model.wheels), len(self.model.steering)
            t = t_eff
            extra = []
            for dur, kind, values in plan:
                extra.append((t, make_event(t - uplink, kind, values, nw=nw, ns=ns)))
                t += float(dur)
            horizon = max(horizon, t - t_eff) if horizon == 0 else horizon
            schedule = Schedule(schedule.arrivals[schedule.arrivals < t_eff - 1e-9],
                                tuple(e for a, e in zip(schedule.arrivals, schedule.events)
                                      if a < t_eff - 1e-9), schedule.timeout,
                                schedule.timeout_until).extended(extra)
        times = self._grid(t_tel, t_eff, t_eff + horizon)
        i_eff = int(np.flatnonzero(np.isclose(times, t_eff, atol=1e-9))[0])
        ids = list(range(len(self.members)))
        if self.members.reference is not None:
            ids.append(REFERENCE)
        results = self.backend.run(self.members, [RolloutRequest(m, state, extras, t_tel, schedule, times,
                                                                 self._abort.is_set) for m in ids])
        ref = results.pop() if ids[-1] == REFERENCE else None
        poses = np.stack([r.pose for r in results])
        failed = np.array([math.isfinite(r.failed_at) for r in results])
        ok = ~failed
        ok[0] = True
        # spread about the nominal; members 1.. against the reference at their own dt
        dev = np.hypot(poses[ok, :, 0] - poses[0, None, :, 0], poses[ok, :, 1] - poses[0, None, :, 1])
        if ref is not None and not math.isfinite(ref.failed_at):
            ok[0] = False
            dev = np.vstack([np.zeros((1, len(times))),
                             np.hypot(poses[ok, :, 0] - ref.pose[None, :, 0],
                                      poses[ok, :, 1] - ref.pose[None, :, 1])])
        radius = dev.max(axis=0) + cfg.envelope_margin
        risk = self._risk(results, times, float(now))
        age = float(now) - t_tel
        expected = float(uplink if downlink is None else downlink)
        return Prediction(float(now), t_tel, t_eff, times, i_eff, poses, results[0].twist[i_eff].copy(),
                          radius, failed, risk, age > expected + cfg.stale_after, age,
                          time.perf_counter() - wall0,
                          int(sum(r.steps for r in results)) + (ref.steps if ref is not None else 0),
                          tuple(r.error for r in results if r.error), cal,
                          self.calibrator.factors() if self.calibrator is not None else {},
                          None if ref is None else ref.pose, cal_s)

    def what_if(self, telemetry: Telemetry, history, now: float, uplink: float, plan: Sequence, *,
                horizon: float = 0.0, downlink: Optional[float] = None) -> Prediction:
        """One-call what-if for planners: the prediction if the operator sends ``plan``
        = [(duration s, kind, values)] now (``horizon`` 0 = the plan's duration)."""
        if not plan:
            raise ValueError('what_if: the plan needs at least one (duration, kind, values) command')
        for item in plan:
            if len(item) != 3 or not (math.isfinite(float(item[0])) and float(item[0]) >= 0):
                raise ValueError(f'what_if: bad plan item {item!r} (want (duration >= 0 s, kind, values))')
        return self.predict(telemetry, history, now, uplink, horizon=horizon, plan=plan,
                            downlink=downlink)

    # ---------------------------------------------------------------- helpers
    def _grid(self, t0: float, t_eff: float, t_end: float) -> np.ndarray:
        dt = self.config.sample_dt
        a = t0 + dt * np.arange(int(math.floor((t_eff - t0) / dt + 1e-9)) + 1)
        b = t_eff + dt * np.arange(int(math.floor((t_end - t_eff) / dt + 1e-9)) + 1)
        a = a[a < t_eff - 1e-9]
        return np.concatenate([a, b])

    def _risk(self, results, times, now) -> Risk:
        cfg = self.config
        lim = self.stability_limit
        worst = dict(sink=0.0, slip=0.0, tilt=0.0)
        first, which = math.inf, ''
        immob = failed = 0
        nominal = {}
        for r in results:
            checks = (('sinkage', r.sinkage_ratio > cfg.max_sinkage_ratio),
                      ('slip', _persistent(r.slip > cfg.max_slip, cfg.slip_time, cfg.sample_dt)),
                      ('tilt', r.tilt / lim > cfg.max_tilt_ratio))
            stalled = (r.commanded_speed > cfg.stall_min_speed) & \
                (r.speed < cfg.stall_fraction * r.commanded_speed)
            stall_idx = np.flatnonzero(_persistent(stalled, cfg.stall_time, cfg.sample_dt))
            t_stall = times[stall_idx[0]] if stall_idx.size else math.inf
            t_stall = min(t_stall, r.failed_at)
            m_first, m_which = math.inf, ''
            for name, mask in checks + (('immobilised', None),):
                t = t_stall if mask is None else (times[np.argmax(mask)] if mask.any() else math.inf)
                if t < m_first:
                    m_first, m_which = t, name
            if math.isfinite(t_stall):
                immob += 1
            failed += int(math.isfinite(r.failed_at))
            peaks = dict(sink=float(r.sinkage_ratio.max()), slip=float(r.slip.max()),
                         tilt=float(r.tilt.max()))
            for k in worst:
                worst[k] = max(worst[k], peaks[k])
            if r.member == 0:
                nominal = dict(peak_sinkage_ratio=peaks['sink'], peak_slip=peaks['slip'],
                               peak_tilt=peaks['tilt'], immobilised=math.isfinite(t_stall),
                               time_to_violation=m_first - now, violation=m_which)
            if m_first < first:
                first, which = m_first, m_which
        return Risk(worst['sink'], worst['slip'], worst['tilt'], lim, worst['tilt'] / lim, immob, failed,
                    first - now, which, nominal)
