"""Batched rollouts: K rovers on one model and one terrain advanced in one compiled call.

``BatchSimulator(rover, soils, terrain, K)`` holds ``K`` full
:class:`~terrasim_ros.core.engine.Simulator` instances that share the
immutable rover model and terrain; each has its own state, commands, soil
parameters and soil memory.  :meth:`BatchSimulator.run` advances all of
them by ``T`` seconds in one call of
:func:`terrasim_ros.core._step_kernel.run_batch`, which runs ranges of
rollouts in parallel threads (each call releases the GIL) and runs each one's
steps with the same compiled step as ``Simulator.step``: rollout ``k`` is the
single Simulator run with the same inputs (to rounding; test_batch.py checks
1e-12).  A step the kernel does not commit (a guard, an overshoot) is taken,
for that rollout only, by the Simulator's own reference path (substep
retries); a rollout whose step fails even then is marked failed with the
error and holds its last state.

Command schedules are body twists ``(t, vx, wz)`` applied as
:meth:`Simulator.set_body_twist` at simulated time ``t`` (s, from the start
of the next :meth:`run`), through each rover's command limits.

Units SI; frames as in :class:`~terrasim_ros.core.engine.Snapshot`.
"""
from __future__ import annotations

import copy
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from terrasim_ros.core import compiled as _compiled
from terrasim_ros.core import terramechanics as _tm
from terrasim_ros.core.engine import DEFAULT_DT, SimulationError, Simulator, _resolve_soil
from terrasim_ros.core.mobility import STATES

__all__ = ['BatchSimulator', 'BatchResult']


@dataclass
class BatchResult:
    """Trajectories of a :meth:`BatchSimulator.run`, sampled every ``sample_dt``.

    ``times`` (J,) s since the start of the run; ``base_position`` (K, J, 3) m;
    ``base_quaternion`` (K, J, 4) xyzw; ``velocity`` (K, J, nv) (base linear
    m/s, base angular rad/s, inertial; reduced joint rates); ``q`` (K, J, nq)
    reduced joint coordinates; ``mobility`` (K, J) str (``core.mobility``);
    ``error`` (K,) str ('' = ran to the end; else the SimulationError that
    stopped the rollout, whose samples from then on hold its last state);
    ``fallback_steps`` (K,) steps taken by the reference path.
    """
    times: np.ndarray
    base_position: np.ndarray
    base_quaternion: np.ndarray
    velocity: np.ndarray
    q: np.ndarray
    mobility: np.ndarray
    error: list
    fallback_steps: np.ndarray


def _soil_key(soil):
    """Soils with equal parameters share a set-down (a frozen dataclass: by value)."""
    try:
        return hash(soil), soil
    except TypeError:
        return id(soil), id(soil)


def _clone(sim: Simulator) -> Simulator:
    """A deep copy of ``sim`` sharing its immutable model, soil, terrain and dynamics."""
    memo = {id(x): x for x in (sim.model, sim.soil, sim.terrain, sim._dynamics)}
    cache = {k: sim.__dict__.pop(k) for k in ('_kpack',) if k in sim.__dict__}
    try:
        return copy.deepcopy(sim, memo)
    finally:
        sim.__dict__.update(cache)


class BatchSimulator:
    """``K`` rollouts of one rover on one terrain (see the module docstring).

    ``rover``, ``terrain``: as for :class:`Simulator`; ``soils``: one soil
    (``Soil`` or name) for all, or a sequence of ``K``; ``dt`` (s) and
    ``settle_time`` (s) as for :class:`Simulator` (the rollouts start set down
    at (0, 0), yaw 0, like a new Simulator; :meth:`set_states` installs others);
    ``threads``: parallel threads (default: the CPUs this process may use).
    """

    def __init__(self, rover, soils, terrain, K: int, *, dt: float = DEFAULT_DT,
                 settle_time: float = 2.0, threads: int = None):
        if isinstance(K, bool) or not isinstance(K, (int, np.integer)) or K < 1:
            raise ValueError(f'BatchSimulator: K must be a positive integer, got {K!r}')
        K = int(K)
        if isinstance(soils, (list, tuple)):
            if len(soils) != K:
                raise ValueError(f'BatchSimulator: {len(soils)} soils for K = {K} rollouts')
            soil_list = [_resolve_soil(s) for s in soils]
        else:
            soil_list = [_resolve_soil(soils)] * K
        # one Simulator (set down on its own soil) per distinct soil, copies for repeats;
        # all share the first one's model and terrain
        base = Simulator(rover, soil_list[0], terrain, dt=dt, settle_time=settle_time)
        first = {_soil_key(base.soil): base}
        self.sims = [base]
        for k in range(1, K):
            src = first.get(_soil_key(soil_list[k]))
            if src is None:
                src = Simulator(base.model, soil_list[k], base.terrain, dt=dt,
                                settle_time=settle_time)
                first[_soil_key(soil_list[k])] = src
                self.sims.append(src)
            else:
                self.sims.append(_clone(src))
        self.K = K
        self.dt = base.dt
        self.model = base.model
        self.terrain = base.terrain
        self._sched = [np.zeros((0, 3)) for _ in range(K)]
        #: threads that run rollout ranges in parallel (default: the usable CPUs)
        self.threads = int(threads) if threads else len(os.sched_getaffinity(0))

    @property
    def soils(self) -> list:
        return [s.soil for s in self.sims]

    def set_states(self, states, **extras) -> None:
        """Install rover states: one ``RoverState`` for all or a sequence of ``K``
        (``Simulator.set_state``; ``extras`` keyword arrays are passed to every
        rollout)."""
        if not isinstance(states, (list, tuple)):
            states = [states] * self.K
        if len(states) != self.K:
            raise ValueError(f'set_states: {len(states)} states for K = {self.K} rollouts')
        for sim, st in zip(self.sims, states):
            sim.set_state(st, **extras)

    def set_command_schedules(self, schedules) -> None:
        """Body-twist schedules: one for all or a sequence of ``K``, each a sequence of
        ``(t, vx, wz)`` (s from the start of the next :meth:`run`, m/s, rad/s) in
        non-decreasing ``t``, the first at ``t = 0``; an empty schedule keeps the
        rollout's current commands."""
        schedules = list(schedules)
        per_rollout = bool(schedules) and all(
            np.ndim(x) == 2 or (np.ndim(x) == 1 and len(x) == 0) for x in schedules)
        if not per_rollout:
            schedules = [schedules] * self.K
        if len(schedules) != self.K:
            raise ValueError(f'set_command_schedules: {len(schedules)} schedules for K = {self.K}')
        out = []
        for k, sch in enumerate(schedules):
            a = np.asarray(sch, dtype=float).reshape(-1, 3) if len(sch) else np.zeros((0, 3))
            if not np.all(np.isfinite(a)):
                raise ValueError(f'set_command_schedules: rollout {k}: non-finite entry')
            if a.shape[0] and (a[0, 0] != 0.0 or np.any(np.diff(a[:, 0]) < 0.0)):
                raise ValueError(f'set_command_schedules: rollout {k}: times must start at 0 '
                                 f'and not decrease, got {a[:, 0].tolist()}')
            out.append(a)
        self._sched = out

    def run(self, T: float, *, sample_dt: float = 0.1) -> BatchResult:
        """Advance every rollout by ``T`` s (rounded to steps), sampling every
        ``sample_dt`` s (rounded to steps).  Returns a :class:`BatchResult`."""
        n = int(round(float(T) / self.dt))
        stride = max(1, int(round(float(sample_dt) / self.dt)))
        if n < 0:
            raise ValueError(f'run: T must be >= 0 s, got {T!r}')
        K = self.K
        J = n // stride
        nv, nq = self.model.nv, self.model.nq
        rec_pos = np.zeros((K, J, 3))
        rec_quat = np.zeros((K, J, 4))
        rec_v = np.zeros((K, J, nv))
        rec_q = np.zeros((K, J, nq))
        rec_mob = np.zeros((K, J))
        # schedule entries at t = 0 through the public API (enters body-twist mode)
        M = max([len(s) for s in self._sched] + [1])
        sched_t = np.full((K, M), np.inf)
        sched_c = np.zeros((K, M, 2))
        sched_i = np.zeros(K, dtype=np.int64)
        for k, (sim, sch) in enumerate(zip(self.sims, self._sched)):
            m = 0
            while m < len(sch) and sch[m, 0] <= 1e-9:
                sim.set_body_twist(float(sch[m, 1]), float(sch[m, 2]))
                m += 1
            sched_t[k, :len(sch)] = sch[:, 0]
            sched_c[k, :len(sch)] = sch[:, 1:]
            sched_i[k] = m
        errors = [''] * K
        fallback = np.zeros(K, dtype=np.int64)
        done = np.zeros(K, dtype=np.int64)
        codes = np.zeros(K, dtype=np.int64)
        fast = all(_compiled.available(s) for s in self.sims) and n > 0
        if fast:
            self._run_kernel(n, stride, sched_t, sched_c, sched_i, done, codes, rec_pos,
                             rec_quat, rec_v, rec_q, rec_mob)
        # rollouts the kernel stopped (or all of them without it): the reference path
        for k in range(K):
            if done[k] < n:
                self._finish(k, int(done[k]), n, stride, sched_t[k], sched_c[k], int(sched_i[k]),
                             rec_pos[k], rec_quat[k], rec_v[k], rec_q[k], rec_mob[k], errors,
                             fallback)
        mob = np.array(STATES, dtype=object)[rec_mob.astype(int)]
        times = (np.arange(J) + 1) * stride * self.dt
        return BatchResult(times, rec_pos, rec_quat, rec_v, rec_q, mob, errors, fallback)

    # ------------------------------------------------------------ internals
    def _run_kernel(self, n, stride, sched_t, sched_c, sched_i, done, codes, rec_pos, rec_quat,
                    rec_v, rec_q, rec_mob):
        from terrasim_ros.core._step_kernel import run_batch
        sims = self.sims
        p = _compiled.pack(sims[0])
        S = np.stack([_compiled.gather(s, p) for s in sims])
        B = np.stack([_compiled.buffer(s, p) for s in sims])
        prm = np.stack([s._prm for s in sims])
        sp = np.stack([_tm._soil_params(s.soil) for s in sims])
        sp.setflags(write=False)        # read-only, as the single path's: one compiled step
        t0 = np.zeros(len(sims))
        rest = (int(n), int(stride), p.df, p.di, p.heights, prm, sp, S, B, sched_t, sched_c,
                sched_i, t0, done, codes, rec_pos, rec_quat, rec_v, rec_q, rec_mob)
        K = len(sims)
        nth = max(1, min(self.threads, K))
        if nth == 1:
            run_batch(0, K, *rest, *p.workspace())
        else:
            # disjoint rollout ranges in parallel, each with its own workspace: each call
            # releases the GIL
            cuts = [round(i * K / nth) for i in range(nth + 1)]
            with ThreadPoolExecutor(max_workers=nth) as ex:
                futs = [ex.submit(run_batch, cuts[i], cuts[i + 1], *rest, *p.workspace())
                        for i in range(nth)]
                for f in futs:
                    f.result()
        for k, s in enumerate(sims):
            if not done[k]:
                continue
            _compiled.write_back(s, S[k].copy(), int(done[k]), B[k].copy(), p)

    def _finish(self, k, start, n, stride, st, sc, m, rp, rq, rv, rqq, rm, errors, fallback):
        """Rollout ``k`` from step ``start`` to ``n`` through ``Simulator.step``."""
        sim = self.sims[k]
        dt = self.dt
        for s in range(start, n):
            t = s * dt
            while m < st.shape[0] and st[m] <= t + 1e-9:
                sim.set_body_twist(float(sc[m, 0]), float(sc[m, 1]))
                m += 1
            if not errors[k]:
                try:
                    sim.step(1)
                    fallback[k] += 1
                except SimulationError as exc:
                    errors[k] = str(exc)
            if (s + 1) % stride == 0:
                j = (s + 1) // stride - 1
                if j < rp.shape[0]:
                    state = sim._state
                    rp[j] = state.base_position
                    rq[j] = state.base_quaternion
                    rv[j] = state.phidot
                    rqq[j] = state.q
                    rm[j] = STATES.index(sim._mobility.state)
