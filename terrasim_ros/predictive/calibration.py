"""Online soil calibration from the delayed telemetry (issue 9).

The operator's soil is an estimate; its error dominates the prediction error
(docs/architecture.md, "Predictive display").  The rover's own telemetry
says how the soil behaves: a predictive display can compare the motion it
observed with what its shadow model predicts for the commands that were
executed, and correct the model.  This module does that for a few soil
parameters, recursively, as telemetry arrives.

**What is estimated.**  ``theta`` (p,): the natural logs of multiplicative
corrections of the soil parameter groups in :attr:`CalibrationConfig.keys`
(default ``('phi', 'k')``: the internal friction angle, which sets the
traction and the lateral resistance of skid steering, and the shear
deformation moduli k, k_y, which set how much a wheel slips for a given
thrust).  The calibrated soil has ``field = operator's field * exp(theta_j)``
for each field of group j (:data:`~terrasim_ros.predictive.ensemble.SOIL_KEYS`;
phi capped at 60 deg).  These two together set the slip and the yaw-rate
effectiveness of skid steering that kinematic predictors miss.  K_s, n0,
n1 and c stay at the operator's values: they change the sinkage more than
the motion, and they are poorly identifiable from the body motion alone.

**From what.**  Windows of the telemetry buffer (:meth:`Calibrator.observe`):
the sample at the start of a window sets a shadow engine (on the operator's
map) to the rover's state; the commands the rover executed in the window
(sent before ``window end - uplink``, so all known) are replayed; the
residual is the difference between replayed and observed base position
(x, y, m) and heading (rad, weighted by :attr:`CalibrationConfig.yaw_length`
m/rad) at the observed samples, every ``obs_dt`` s, divided by
``sigma_pos`` (m).  Windows do not overlap (each telemetry interval is used
once), are at least ``window_min`` and at most ``window_max`` s long, and a
window in which the rover moved less than ``min_travel`` m and turned less
than ``min_travel / yaw_length`` rad carries no information and is skipped.

**How.**  A Gaussian estimate ``N(mean, cov)`` is updated once per window
(an iterated extended Kalman filter on static parameters, one Gauss-Newton
step per window):

* prior: ``mean = 0``, ``cov = diag(prior_sd^2)`` (default: the predictor's
  ``soil_spread`` of those keys, i.e. the operator's own stated
  uncertainty); between windows ``cov`` grows by ``prior_cov * dt /
  forget_time`` (the soil may change along the drive; the estimate forgets
  on a time scale of ``forget_time`` s);
* Jacobian ``J`` of the residual by forward differences (``fd_step`` in
  theta), i.e. ``1 + p`` replays of the window per update;
* ``cov_new = (cov^-1 + J^T J)^-1``, ``mean_new = mean - cov_new J^T r(mean)``,
  the step limited to ``max_step_sd`` prior standard deviations per
  component (trust region: the response of slip to the soil is nonlinear)
  and ``mean`` to ``bound_sd`` prior standard deviations; the step is taken
  only if it reduces the window's misfit (the full step, else half of it:
  1 or 2 more replays), else ``mean`` stays;
* ``cov_new`` is floored at ``min_sd`` prior standard deviations: the
  residuals along one replay are correlated (a pose error carries on) and
  the response is nonlinear, so the linearised posterior is optimistic.

A replay that raises ``SimulationError`` skips the window.

**Its uncertainty feeds the ensemble.**  Member 0 uses the calibrated soil;
members 1..N-1 draw the calibrated groups from ``N(mean, cov)`` (log-normal
in the parameters) and the other groups from the configured spread
(:meth:`~terrasim_ros.predictive.ensemble.Members.set_calibration`).
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from terrasim_ros.core.engine import SimulationError, Simulator
from terrasim_ros.core.scenario import yaw_of_quaternion
from terrasim_ros.predictive.commands import Schedule
from terrasim_ros.predictive.ensemble import SOIL_KEYS, RolloutRequest, rollout
from terrasim_ros.predictive.telemetry import Telemetry, state_from_telemetry


@dataclass(frozen=True)
class CalibrationConfig:
    """Settings of the online calibration (SI units; see the module docstring).

    ``keys`` soil groups estimated (of ``SOIL_KEYS``); ``prior_sd`` {key:
    sd of theta} (missing keys: the predictor's ``soil_spread``, else
    ``default_sd``); ``window_min``, ``window_max`` (s); ``obs_dt`` (s)
    between residual samples; ``sigma_pos`` (m) the residual scale (telemetry
    noise plus the model error that remains with the right soil, e.g. from
    the coarse map); ``yaw_length`` (m/rad); ``min_travel`` (m);
    ``fd_step`` (-) in theta; ``max_step_sd``, ``bound_sd``, ``min_sd`` (prior sd);
    ``forget_time`` (s, inf = static soil); ``dt`` (s) engine step of the
    replays (None = the nominal member's ``dt``: a replay at another step
    would fold that step's own bias into the soil estimate); ``keep`` (s)
    of telemetry buffered.
    """
    keys: tuple = ('phi', 'k')
    prior_sd: dict = dataclasses.field(default_factory=dict)
    default_sd: float = 0.1
    window_min: float = 1.0
    window_max: float = 4.0
    obs_dt: float = 1.0
    sigma_pos: float = 0.02
    yaw_length: float = 0.5
    min_travel: float = 0.02
    fd_step: float = 0.05
    max_step_sd: float = 1.0
    bound_sd: float = 3.0
    min_sd: float = 0.25
    forget_time: float = 60.0
    dt: Optional[float] = None
    keep: float = 30.0


def scaled_soil(soil, keys, theta):
    """``soil`` with each field group ``keys[j]`` scaled by ``exp(theta[j])`` (phi <= 60 deg)."""
    changes = {}
    for key, th in zip(keys, theta):
        for name in SOIL_KEYS[key]:
            changes[name] = getattr(soil, name) * math.exp(float(th))
    if 'friction_angle' in changes:
        changes['friction_angle'] = min(changes['friction_angle'], math.radians(60.0))
    if not changes:
        return soil
    return dataclasses.replace(soil, name=f'{soil.name}@cal', **changes)


@dataclass
class CalibrationUpdate:
    """One window's update: ``t0``, ``t1`` (s) the window; ``mean``, ``sd`` (p,)
    after it; ``cost0`` = |r(mean_before)|^2 / n; ``n`` residuals; ``wall_s``;
    ``skipped`` the reason if no update was made ('' = updated); ``steps``
    engine steps of its replays."""
    t0: float
    t1: float
    mean: np.ndarray
    sd: np.ndarray
    cost0: float
    n: int
    wall_s: float
    skipped: str = ''
    steps: int = 0


class Calibrator:
    """Recursive estimate of soil corrections from delayed telemetry.

    ``Calibrator(model, soil, terrain, config, *, spread, dt)``: the operator's
    rover model, soil and map, a :class:`CalibrationConfig`, the predictor's
    ``soil_spread`` (prior sd fallback) and engine step; ``abort`` an optional
    callable that stops a replay (:class:`~.ensemble.RolloutAborted`).
    """

    def __init__(self, model, soil, terrain, config: CalibrationConfig = CalibrationConfig(), *,
                 spread: Optional[dict] = None, dt: float = 0.01, abort=None):
        cfg = config
        for k in cfg.keys:
            if k not in SOIL_KEYS:
                raise ValueError(f'calibration: unknown soil key {k!r} (known: {sorted(SOIL_KEYS)})')
        self.config = cfg
        self.model, self.soil, self.terrain = model, soil, terrain
        self.keys = tuple(cfg.keys)
        spread = dict(spread or {})
        sd = np.array([float(cfg.prior_sd.get(k, spread.get(k, cfg.default_sd))) for k in self.keys])
        if not np.all(np.isfinite(sd)) or np.any(sd <= 0):
            raise ValueError(f'calibration: prior sd must be > 0 for {self.keys}, got {sd.tolist()}')
        self.prior_cov = np.diag(sd ** 2)
        self.mean = np.zeros(len(self.keys))
        self.cov = self.prior_cov.copy()
        self.dt = float(cfg.dt or dt)
        self._buffer: list[Telemetry] = []
        self._t_used = -math.inf          # end of the last window used (s)
        self._t_cov = None                # time the covariance refers to (s)
        self._steps = 0                   # replay steps of the current update
        self.updates: list[CalibrationUpdate] = []
        self.abort = abort                # callable polled by the replays (RolloutAborted)

    # ------------------------------------------------------------ state
    @property
    def sd(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))

    @property
    def calibrated_soil(self):
        return scaled_soil(self.soil, self.keys, self.mean)

    def factors(self) -> dict:
        """{key: exp(mean)}: the multiplicative corrections of the operator's soil."""
        return {k: float(math.exp(m)) for k, m in zip(self.keys, self.mean)}

    def observe(self, tel: Telemetry) -> bool:
        """Buffer a validated telemetry sample; False (ignored) unless newer than the newest."""
        if self._buffer and tel.stamp <= self._buffer[-1].stamp + 1e-9:
            return False
        self._buffer.append(tel)
        cut = tel.stamp - self.config.keep
        while len(self._buffer) > 2 and self._buffer[0].stamp < cut:
            self._buffer.pop(0)
        return True

    # ------------------------------------------------------------ update
    def _window(self):
        """(start sample, observed samples) of the next unused window, or (None, reason)."""
        cfg = self.config
        buf = self._buffer
        if len(buf) < 2:
            return None, 'fewer than 2 samples'
        end = buf[-1]
        t_start = max(self._t_used, end.stamp - cfg.window_max)
        cands = [s for s in buf if s.stamp >= t_start - 1e-9]
        start = cands[0]
        if end.stamp - start.stamp < cfg.window_min - 1e-9:
            return None, f'window {end.stamp - start.stamp:.2f} s < {cfg.window_min:g} s'
        obs, t_next = [], start.stamp + cfg.obs_dt
        for s in cands[1:]:
            if s.stamp >= t_next - 1e-6 or s is end:
                obs.append(s)
                t_next = s.stamp + cfg.obs_dt
        return (start, obs), ''

    def _residual(self, theta, start, obs, schedule) -> np.ndarray:
        cfg = self.config
        sim = Simulator(self.model, scaled_soil(self.soil, self.keys, theta), self.terrain,
                        dt=self.dt, settle_time=0.0)
        st, ex = state_from_telemetry(self.model, start)
        times = np.array([s.stamp for s in obs])
        res = rollout(sim, RolloutRequest(0, st, ex, start.stamp, schedule, times, self.abort))
        self._steps += res.steps
        if math.isfinite(res.failed_at):
            raise SimulationError(sim.steps, sim.time, res.error)
        r = []
        for i, s in enumerate(obs):
            d = res.pose[i, :2] - s.position[:2]
            dyaw = math.remainder(yaw_of_quaternion(res.pose[i, 3:]) - s.yaw, 2 * math.pi)
            r.extend([d[0], d[1], cfg.yaw_length * dyaw])
        return np.asarray(r) / cfg.sigma_pos

    def update(self, events, uplink: float, *, timeout: float = 0.5) -> CalibrationUpdate:
        """Use the next window of buffered telemetry (if any) to update the estimate.

        ``events``: the commands sent (CommandEvent, send stamps), ``uplink`` (s),
        ``timeout`` (s) the rover's command timeout.  Returns the record (also
        appended to :attr:`updates` when an update was made)."""
        wall0 = time.perf_counter()
        cfg = self.config
        win, why = self._window()
        p = len(self.keys)

        self._steps = 0

        def record(t0, t1, cost, n, skipped):
            return CalibrationUpdate(t0, t1, self.mean.copy(), self.sd, cost, n,
                                     time.perf_counter() - wall0, skipped, self._steps)
        if win is None:
            return record(math.nan, math.nan, math.nan, 0, why)
        start, obs = win
        t0, t1 = start.stamp, obs[-1].stamp
        travel = float(np.hypot(*(obs[-1].position[:2] - start.position[:2])))
        turn = abs(math.remainder(obs[-1].yaw - start.yaw, 2 * math.pi))
        self._t_used = t1
        # the covariance forgets between windows (random walk of the soil)
        if self._t_cov is not None and math.isfinite(cfg.forget_time):
            self.cov = self.cov + self.prior_cov * max(t1 - self._t_cov, 0.0) / cfg.forget_time
        self._t_cov = t1
        if travel < cfg.min_travel and turn * cfg.yaw_length < cfg.min_travel:
            return record(t0, t1, math.nan, 0, f'rover nearly still ({travel:.3f} m, {turn:.3f} rad)')
        schedule = Schedule.from_events(events, uplink, timeout=timeout)
        try:
            r0 = self._residual(self.mean, start, obs, schedule)
            J = np.empty((r0.size, p))
            for j in range(p):
                th = self.mean.copy()
                th[j] += cfg.fd_step
                J[:, j] = (self._residual(th, start, obs, schedule) - r0) / cfg.fd_step
        except SimulationError as exc:
            return record(t0, t1, math.nan, 0, f'replay failed: {exc}')
        info = np.linalg.inv(self.cov) + J.T @ J
        cov = np.linalg.inv(info)
        cov = 0.5 * (cov + cov.T)
        step = -cov @ (J.T @ r0)
        prior_sd = np.sqrt(np.diag(self.prior_cov))
        step = np.clip(step, -cfg.max_step_sd * prior_sd, cfg.max_step_sd * prior_sd)
        cost0 = float(r0 @ r0)
        new, why = self.mean, 'no step reduced the misfit'
        for frac in (1.0, 0.5):             # the step must reduce the window's misfit
            cand = np.clip(self.mean + frac * step, -cfg.bound_sd * prior_sd, cfg.bound_sd * prior_sd)
            try:
                r1 = self._residual(cand, start, obs, schedule)
            except SimulationError:
                continue
            if float(r1 @ r1) < cost0:
                new, why = cand, ''
                break
        self.mean = new
        # floor: the residuals along one replay are correlated and the response is
        # nonlinear, so the linearised posterior is optimistic
        sd = np.sqrt(np.diag(cov))
        floor = np.maximum(sd, cfg.min_sd * prior_sd) / np.maximum(sd, 1e-300)
        self.cov = cov * np.outer(floor, floor)
        u = record(t0, t1, cost0 / r0.size, r0.size, why)
        self.updates.append(u)
        return u
