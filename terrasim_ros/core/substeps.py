"""Stepping with substep retries: one engine step, and its retry in substeps.

A step whose guard fires (``SimulationError``: non-finite state, sinkage
reaching the wheel radius, speeds far past limits, base flipped), or in which
a wheel jumps far past its motor's speed limit, is retried from the same
state in 2, 4, ... ``2**MAX_SUBSTEP_LEVEL`` substeps (counted in
``Simulator.substep_retries``).  Only if the finest retry fails too does the
step raise, leaving the previous state in place.  :func:`save` and
:func:`restore` take and put back everything a step changes.

Free functions of a :class:`~terrasim_ros.core.engine.Simulator` ``sim``.
"""
from __future__ import annotations

import numpy as np

from terrasim_ros.core.spatial import quat_to_matrix
from terrasim_ros.core.step import MAX_SUBSTEP_LEVEL, SimulationError

__all__ = ['step_once', 'overshoot', 'update_mobility', 'set_dt', 'save', 'restore']


def step_once(sim) -> None:
    """One step of ``sim`` with substep retries (:meth:`Simulator.step`)."""
    if sim._twist_mode:
        sim._apply_twist(sim._limiter.step())
    saved = save(sim)
    first = None
    try:
        sim._advance()
        cause = overshoot(sim, saved[0])
        if not cause:
            update_mobility(sim)
            return
    except SimulationError as exc:
        first, cause = exc, exc.cause
    # retry in substeps: a guard fired (SimulationError), or a wheel jumped
    # past its motor's speed limit within the step (an explicit, saturated
    # torque on a light wheel overshooting: accepted at the finest level)
    dt = sim.dt
    for level in range(1, MAX_SUBSTEP_LEVEL + 1):
        restore(sim, saved)
        n = 2 ** level
        try:
            set_dt(sim, dt / n)
            for _ in range(n):
                sim._advance(count=False)
        except SimulationError:
            continue
        finally:
            set_dt(sim, dt)
        if level < MAX_SUBSTEP_LEVEL and first is None and overshoot(sim, saved[0]):
            continue
        sim._steps += 1
        sim._time = sim._steps * dt
        sim._retries += 1
        sim._retry_cause = cause
        update_mobility(sim)
        return
    restore(sim, saved)
    if first is None:       # every level overshot: keep the plain step
        sim._advance()
        update_mobility(sim)
        return
    raise first


def overshoot(sim, before) -> str:
    """Cause if a wheel jumped (by more than half its ``max_speed``) to beyond
    ``1.1 max_speed + 0.1 rad/s`` in the step just taken, else ''."""
    q0 = before.qdot[sim._wheel_red]
    q1 = sim._state.qdot[sim._wheel_red]
    w0, w1 = np.abs(q0), np.abs(q1)
    bad = (w1 > 1.1 * sim._max_speed + 0.1) & (np.abs(q1 - q0) > 0.5 * sim._max_speed)
    if not bad.any():
        return ''
    k = int(np.flatnonzero(bad)[0])
    return (f'{sim.model.wheels[k].name} jumped from {w0[k]:.3g} to {w1[k]:.3g} rad/s '
            f'(limit {sim._max_speed[k]:.3g}) in one step')


def update_mobility(sim) -> None:
    """Feed the mobility monitor the step just taken."""
    st = sim._state
    w = st.qdot[sim._wheel_red]
    R = quat_to_matrix(st.base_quaternion)
    sim._mobility.update(commanded_rim_speed=float(np.mean(np.abs(sim._cmd_w) * sim._rs)),
                          rim_speed=float(np.mean(np.abs(w) * sim._rs)),
                          body_speed=float(np.linalg.norm(st.base_linear_velocity)),
                          up_z=float(R[2, 2]))


def set_dt(sim, dt: float) -> None:
    """Step size of the next advances (substep retries); s."""
    sim.dt = dt
    sim._prm[0] = dt
    sim._motors.dt = dt
    sim._servos.dt = dt


def save(sim):
    """Everything a step changes (restored by :func:`restore`)."""
    sc = sim._soilc
    return (sim._state.copy(), sim._motors.integral.copy(), sim._servos.reference.copy(),
            sc.z_max.copy(), sc.f_max.copy(), sc.anchor.copy(), sim._slip_eff.copy(),
            sim._skid_eff.copy(), sim._dir_eff.copy(), sim._slip_t.copy(),
            sim._dir_t.copy(), sim._slip_z.copy(), sim._split, sim._fn_prev.copy(),
            sim._w_bar, sim._energy, sim._last, sim._steps, sim._time)


def restore(sim, saved) -> None:
    """Put back what :func:`save` took."""
    sc = sim._soilc
    (st, mi, sr, sc.z_max, sc.f_max, sc.anchor, se, ke, de, stt, dtt, sz, sim._split,
     sim._fn_prev, sim._w_bar, sim._energy, sim._last, sim._steps, sim._time) = saved
    sim._state = st.copy()
    sim._motors.integral = mi.copy()
    sim._servos.reference = sr.copy()
    sc.z_max, sc.f_max, sc.anchor = sc.z_max.copy(), sc.f_max.copy(), sc.anchor.copy()
    sim._slip_eff, sim._skid_eff, sim._dir_eff = se.copy(), ke.copy(), de.copy()
    sim._slip_t, sim._dir_t, sim._slip_z = stt.copy(), dtt.copy(), sz.copy()
    sim._fn_prev = sim._fn_prev.copy()
