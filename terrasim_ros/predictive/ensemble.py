"""Ensemble members (perturbed soil and map), the rollout of one member, the backend.

A *member* is a shadow :class:`~terrasim_ros.core.engine.Simulator` on the
operator's knowledge: member 0 the nominal soil and DEM, members 1..N-1 with
soil parameters scaled by ``1 + spread * u`` (``u`` standard normal clipped to
[-2, 2], per member, seeded) and DEM heights plus smooth noise (standard
deviation ``dem_noise`` m, correlation length ``dem_correlation`` m).

:func:`rollout` sets a member to a telemetry state, walks the command
:class:`~terrasim_ros.predictive.commands.Schedule` forward and samples the
pose and the risk quantities on a time grid.  A SimulationError ends the
member's rollout: it is marked failed (immobilised from that time on), and
its last good pose is held.

With an online calibration (:mod:`.calibration`),
:meth:`Members.set_calibration` re-centres the soils: member 0 on the
estimate, the others drawn from its covariance.  When members 1.. step at
``ensemble_dt`` != ``dt``, :meth:`Members.engine` (:data:`REFERENCE`) is
member 0's soil and map at ``ensemble_dt``, the reference of the spread.

:class:`SerialBackend` runs the members one after the other in this process,
:class:`ThreadedBackend` (the default where numba is present and more than one
CPU may be used) in parallel threads: the compiled step releases the GIL.
Another backend implements the same ``run(members, requests)`` and slots in
through ``Predictor(backend=...)``.
"""
from __future__ import annotations

import dataclasses
import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from terrasim_ros.core.engine import SimulationError, Simulator
from terrasim_ros.core.terrain import DEM
from terrasim_ros.predictive.commands import Schedule, ScheduleCursor

#: member id of the spread reference (:meth:`Members.engine`)
REFERENCE = -1

#: relative spread keys -> Soil fields they scale (K_s scales k_c and k_phi together)
SOIL_KEYS = {'K_s': ('k_c', 'k_phi'), 'n0': ('n0',), 'n1': ('n1',), 'c': ('cohesion',),
             'phi': ('friction_angle',), 'k': ('k', 'k_y')}


def perturbed_soil(soil, spread: dict, rng: np.random.Generator):
    """A copy of ``soil`` with each field group of ``spread`` {key: relative sd} scaled."""
    changes = {}
    for key, rel in spread.items():
        if key not in SOIL_KEYS:
            raise ValueError(f'soil spread: unknown key {key!r} (known: {sorted(SOIL_KEYS)})')
        f = 1.0 + float(rel) * float(np.clip(rng.standard_normal(), -2.0, 2.0))
        f = max(f, 0.05)
        for name in SOIL_KEYS[key]:
            changes[name] = getattr(soil, name) * f
    if 'friction_angle' in changes:
        changes['friction_angle'] = min(changes['friction_angle'], math.radians(60.0))
    return dataclasses.replace(soil, name=f'{soil.name}~', **changes)


def noisy_dem(dem: DEM, sigma: float, correlation: float, rng: np.random.Generator) -> DEM:
    """``dem`` plus smooth height noise: white noise (sd ``sigma`` m) on a grid of
    spacing ``correlation`` m, bilinearly interpolated onto the DEM's grid."""
    if sigma <= 0.0:
        return dem
    ny, nx = dem.heights.shape
    res = float(dem.resolution)
    step = max(correlation, res)
    cx = int(math.ceil((nx - 1) * res / step)) + 2
    cy = int(math.ceil((ny - 1) * res / step)) + 2
    coarse = rng.standard_normal((cy, cx)) * sigma
    u = np.arange(nx) * res / step
    v = np.arange(ny) * res / step
    i0, j0 = np.floor(v).astype(int), np.floor(u).astype(int)
    fv, fu = (v - i0)[:, None], (u - j0)[None, :]
    c = coarse
    h = ((1 - fv) * (1 - fu) * c[i0][:, j0] + (1 - fv) * fu * c[i0][:, j0 + 1]
         + fv * (1 - fu) * c[i0 + 1][:, j0] + fv * fu * c[i0 + 1][:, j0 + 1])
    return DEM(np.asarray(dem.heights) + h, dem.origin, dem.resolution, source=f'{dem.source}~noise')


class RolloutAborted(RuntimeError):
    """A rollout stopped because its ``abort`` callable said so (e.g. the node shuts down)."""


@dataclass(frozen=True)
class RolloutRequest:
    """One member's task: start at ``state``/``extras`` at rover time ``t0`` (s),
    follow ``schedule`` and sample at ``times`` (k,) s (>= t0, ascending);
    ``abort``: optional callable polled at every sample, True raises
    :class:`RolloutAborted`."""
    member: int
    state: object
    extras: dict
    t0: float
    schedule: Schedule
    times: np.ndarray
    abort: Optional[object] = None


@dataclass
class RolloutResult:
    """Samples (k,) of one member at the requested times.

    ``pose`` (k, 7) [x, y, z, qx, qy, qz, qw]; ``twist`` (k, 6) base-frame
    [v, w]; ``tilt`` (k,) rad (body z from vertical); ``sinkage_ratio`` (k,)
    max over wheels of sinkage / radius; ``slip`` (k,) max |slip|;
    ``speed`` (k,) horizontal speed m/s; ``commanded_speed`` (k,) mean
    |commanded wheel rim speed| m/s; ``failed_at`` (s) the time of a
    SimulationError (inf = none) and ``error`` its text.
    """
    member: int
    times: np.ndarray
    pose: np.ndarray
    twist: np.ndarray
    tilt: np.ndarray
    sinkage_ratio: np.ndarray
    slip: np.ndarray
    speed: np.ndarray
    commanded_speed: np.ndarray
    failed_at: float = math.inf
    error: str = ''
    steps: int = 0


def _next_boundary(cursor, t0: float, dt: float, n: int, target: int) -> int:
    """The first step boundary ``j`` in ``(n, target]`` (time ``t0 + j dt``) at which
    ``cursor`` has a command to apply, else ``target``: the steps in between run in
    one ``Simulator.step`` call with the commands unchanged (the same boundaries as
    stepping one at a time and calling ``cursor.advance`` at each)."""
    tn = cursor.next_time()
    if not math.isfinite(tn):
        return target
    j = min(target, max(n + 1, int(math.floor((tn - t0) / dt))))
    while j > n + 1 and cursor.due(t0 + (j - 1) * dt):
        j -= 1
    while j < target and not cursor.due(t0 + j * dt):
        j += 1
    return j


def rollout(sim: Simulator, req: RolloutRequest) -> RolloutResult:
    """Run one member (see the module docstring)."""
    from terrasim_ros.core.spatial import quat_to_matrix
    k = len(req.times)
    out = RolloutResult(req.member, np.asarray(req.times, dtype=float), np.zeros((k, 7)),
                        np.zeros((k, 6)), np.zeros(k), np.zeros(k), np.zeros(k), np.zeros(k),
                        np.zeros(k))
    dt = sim.dt
    r = np.asarray(sim.model.wheel_radius, dtype=float)
    sim.set_wheel_speeds(np.zeros(sim.nw))          # as after a reset: no command yet
    sim.set_steering(np.zeros(sim.ns))
    cursor = ScheduleCursor(req.schedule, sim, req.t0)
    sim.set_state(req.state, **req.extras)
    n_done = 0
    last = None

    def sample(i, snap):
        R = quat_to_matrix(snap.base_quaternion)
        out.pose[i, :3] = snap.base_position
        out.pose[i, 3:] = snap.base_quaternion
        out.twist[i, :3] = R.T @ snap.base_linear_velocity
        out.twist[i, 3:] = R.T @ snap.base_angular_velocity
        out.tilt[i] = math.acos(max(-1.0, min(1.0, R[2, 2])))
        out.sinkage_ratio[i] = float(np.max(np.asarray(snap.sinkage) / r))
        out.slip[i] = float(np.max(np.abs(snap.slip))) if len(snap.slip) else 0.0
        out.speed[i] = float(np.hypot(*snap.base_linear_velocity[:2]))
        out.commanded_speed[i] = float(np.mean(np.abs(snap.commanded_wheel_speeds) * r))

    for i, t in enumerate(out.times):
        if req.abort is not None and req.abort():
            raise RolloutAborted(f'member {req.member}: rollout aborted at {req.t0 + n_done * dt:.2f} s')
        target = int(round((t - req.t0) / dt))
        if math.isfinite(out.failed_at):
            out.pose[i], out.twist[i] = out.pose[i - 1] if i else 0.0, 0.0
            for a in (out.tilt, out.sinkage_ratio, out.slip, out.commanded_speed):
                a[i] = a[i - 1] if i else 0.0
            continue
        try:
            while n_done < target:
                cursor.advance(req.t0 + n_done * dt)
                # one engine call up to the next boundary at which a command changes
                j = _next_boundary(cursor, req.t0, dt, n_done, target)
                sim.step(j - n_done)
                n_done = j
            last = sim.snapshot()
        except SimulationError as exc:
            out.failed_at = req.t0 + n_done * dt
            out.error = str(exc)
            last = last if last is not None else sim.snapshot()
        sample(i, last)
        if math.isfinite(out.failed_at):
            out.speed[i] = 0.0
    out.steps = n_done
    return out


class Members:
    """The shadow Simulators of an ensemble on the operator's rover, soil and DEM.

    ``ensemble`` (>= 1) members; ``soil_spread`` {key: relative sd} (keys of
    :data:`SOIL_KEYS`); ``dem_noise`` (m), ``dem_correlation`` (m); ``dt``
    (s) of the nominal member, ``ensemble_dt`` (s) of the others; ``seed``.

    Each member keeps its standard-normal draws ``u`` (one per spread key,
    clipped to [-2, 2]) and its map for the whole run, so that
    :meth:`set_calibration` can re-centre the soils without reshuffling the
    ensemble.  The engines are built once (and again only when a
    calibration changes their soil), without settling: every rollout
    installs its state with ``set_state``.
    """

    def __init__(self, rover, soil, terrain, *, ensemble: int = 1, soil_spread=None,
                 dem_noise: float = 0.0, dem_correlation: float = 1.0, dt: float = 0.005,
                 ensemble_dt: Optional[float] = None, seed: int = 0):
        if int(ensemble) < 1:
            raise ValueError(f'ensemble must be >= 1 member, got {ensemble!r}')
        nominal = Simulator(rover, soil, terrain, dt=dt, settle_time=0.0)
        self.model, self.soil, self.terrain = nominal.model, nominal.soil, nominal.terrain
        self.dt, self.ensemble_dt = float(dt), float(ensemble_dt or dt)
        self.sims = [nominal]
        rng = np.random.default_rng(seed)
        self.spread = dict(soil_spread or {})
        for key in self.spread:
            if key not in SOIL_KEYS:
                raise ValueError(f'soil spread: unknown key {key!r} (known: {sorted(SOIL_KEYS)})')
        self.draws = [{}]                 # member 0: nominal
        self.dems = [nominal.terrain]
        for _ in range(1, int(ensemble)):
            u = {k: float(np.clip(rng.standard_normal(), -2.0, 2.0)) for k in self.spread}
            d = noisy_dem(nominal.terrain, float(dem_noise), float(dem_correlation), rng)
            self.draws.append(u)
            self.dems.append(d)
            self.sims.append(Simulator(nominal.model, self._soil(u, {}), d, dt=self.ensemble_dt,
                                       settle_time=0.0))
        # draws for calibrated keys outside the spread (a separate stream: the spread's are unchanged)
        self._extra = np.random.default_rng([int(seed), 1])
        self.calibration = None
        self.reference = self._reference()

    def _reference(self) -> Optional[Simulator]:
        """Member 0's soil and map at ``ensemble_dt``: the spread reference (see
        :meth:`engine`), when members 1.. step at another dt than member 0."""
        if len(self.sims) < 2 or abs(self.ensemble_dt - self.dt) < 1e-12:
            return None
        return Simulator(self.model, self.sims[0].soil, self.dems[0], dt=self.ensemble_dt,
                         settle_time=0.0)

    def engine(self, member: int) -> Simulator:
        """The Simulator of ``member``; :data:`REFERENCE` = the spread reference: member 0's
        soil and map stepped at ``ensemble_dt``, so that the envelope measures the members'
        spread against a run at their own step and the step's own bias (member 0 steps
        at ``dt``) does not enter it."""
        if member == REFERENCE:
            if self.reference is None:
                raise ValueError('no spread reference: members 1.. step at the nominal dt')
            return self.reference
        return self.sims[member]

    def _soil(self, u: dict, theta: dict):
        """The soil of a member with draws ``u``: calibrated groups at ``exp(theta[key])``
        x the operator's value, the others at ``1 + spread * u`` (>= 0.05) x it."""
        changes = {}
        for key, rel in self.spread.items():
            if key in theta or key not in u:      # member 0 has no draws
                continue
            f = max(1.0 + float(rel) * u[key], 0.05)
            for name in SOIL_KEYS[key]:
                changes[name] = getattr(self.soil, name) * f
        for key, th in theta.items():
            for name in SOIL_KEYS[key]:
                changes[name] = getattr(self.soil, name) * math.exp(float(th))
        if not changes:
            return self.soil
        if 'friction_angle' in changes:
            changes['friction_angle'] = min(changes['friction_angle'], math.radians(60.0))
        return dataclasses.replace(self.soil, name=f'{self.soil.name}~', **changes)

    def set_calibration(self, keys: Sequence[str], mean, cov) -> None:
        """Re-centre the soils on a calibration (:mod:`.calibration`): ``keys`` soil groups,
        ``mean`` (p,) and ``cov`` (p, p) of their log corrections.  Member 0 gets
        ``exp(mean)``; member i ``exp(mean + L z_i)`` (``L L^T = cov``, ``z_i`` the member's
        draws of those keys), the other groups as before.  Rebuilds the engines."""
        keys = tuple(keys)
        mean = np.asarray(mean, dtype=float).reshape(len(keys))
        cov = np.asarray(cov, dtype=float).reshape(len(keys), len(keys))
        L = np.linalg.cholesky(cov + 1e-15 * np.eye(len(keys)))
        for i, u in enumerate(self.draws):
            if i == 0:
                theta = mean
            else:
                for k in keys:
                    if k not in u:
                        u[k] = float(np.clip(self._extra.standard_normal(), -2.0, 2.0))
                theta = mean + L @ np.array([u[k] for k in keys])
            soil = self._soil(u, dict(zip(keys, theta)))
            self.sims[i] = Simulator(self.model, soil, self.dems[i],
                                     dt=self.dt if i == 0 else self.ensemble_dt, settle_time=0.0)
        self.calibration = (keys, mean.copy(), cov.copy())
        self.reference = self._reference()

    def __len__(self) -> int:
        return len(self.sims)

    @property
    def nominal(self) -> Simulator:
        return self.sims[0]


class SerialBackend:
    """Runs the requests one member after another in this process."""

    name = 'serial'

    def run(self, members: Members, requests: Sequence[RolloutRequest]) -> list:
        return [rollout(members.engine(r.member), r) for r in requests]


class ThreadedBackend:
    """Runs the members' rollouts in parallel threads of this process (``threads``,
    default: the CPUs it may use).  Each member is its own Simulator and the
    compiled step releases the GIL, so the rollouts run in parallel; the results
    equal :class:`SerialBackend`'s (same members, same order)."""

    name = 'threaded'

    def __init__(self, threads: Optional[int] = None):
        self.threads = int(threads) if threads else len(os.sched_getaffinity(0))
        self._pool = None

    def run(self, members: Members, requests: Sequence[RolloutRequest]) -> list:
        if self.threads < 2 or len(requests) < 2:
            return SerialBackend().run(members, requests)
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=self.threads,
                                            thread_name_prefix='terrasim-rollout')
        # engine() may build a member: do it here, in order, not in the threads
        sims = [members.engine(r.member) for r in requests]
        futures = [self._pool.submit(rollout, sim, r) for sim, r in zip(sims, requests)]
        return [f.result() for f in futures]


def default_backend():
    """:class:`ThreadedBackend` where the compiled step exists and more than one CPU
    may be used, else :class:`SerialBackend`."""
    from terrasim_ros.core._numba import HAVE_NUMBA
    if HAVE_NUMBA and len(os.sched_getaffinity(0)) > 1:
        return ThreadedBackend()
    return SerialBackend()
