"""Installing a rover state into a running simulator (issue 9: telemetry).

:func:`set_state` (``Simulator.set_state``) puts a base pose, twist and
joint state in place at a step boundary and makes the hidden states (servo
references, motor integrators, soil memory, static-friction anchors,
transient slip) consistent with it.
"""
from __future__ import annotations

import numpy as np

from terrasim_ros.core import dynamics as _dyn

__all__ = ['set_state']


def set_state(sim, state: _dyn.RoverState, *, plastic_sinkage=None, wheel_torques=None,
              slip=None, skid=None, friction_anchor=None) -> None:
    """:meth:`Simulator.set_state <terrasim_ros.core.engine.Simulator.set_state>`
    (its docstring gives the arguments and what is made consistent); bad
    input raises ``CommandError`` before anything is changed.
    """
    from terrasim_ros.core.engine import CommandError, _vector
    m, nw = sim.model, sim.nw
    shapes = dict(base_position=3, base_quaternion=4, q=m.nq, base_linear_velocity=3,
                  base_angular_velocity=3, qdot=m.nq)
    try:
        arrays = {k: np.array(getattr(state, k), dtype=float).reshape(n) for k, n in shapes.items()}
    except (AttributeError, TypeError, ValueError) as exc:
        raise CommandError(f'set_state: state must be a RoverState with shapes {shapes}: {exc}') from None
    bad = [k for k, a in arrays.items() if not np.all(np.isfinite(a))]
    if bad or not np.linalg.norm(arrays['base_quaternion']) > 1e-9:
        raise CommandError(f'set_state: non-finite or zero field(s) {bad or ["base_quaternion"]}')
    arrays['base_quaternion'] /= np.linalg.norm(arrays['base_quaternion'])
    extra = {}
    for name, value in (('plastic_sinkage', plastic_sinkage), ('wheel_torques', wheel_torques),
                        ('slip', slip), ('skid', skid)):
        if value is not None:
            extra[name] = _vector(f'set_state: {name}', value, nw)
    anchor = None
    if friction_anchor is not None:
        anchor = _vector('set_state: friction_anchor', np.ravel(friction_anchor), 2 * nw)
        anchor = anchor.reshape(nw, 2)
    sim._state = _dyn.RoverState(**arrays)
    st = sim._state
    if sim._twist_mode:
        # a body-twist ramp continues from the twist the installed wheels turn at
        # (and the wheel commands follow it before the motors are preset)
        sim._limiter.value, sim._limiter.rate = sim._wheel_twist(), np.zeros(2)
        sim._apply_twist(sim._limiter.value)
    sim._servos.reset(m.coupling[sim._steer_full] @ st.q if sim.ns else np.zeros(0))
    mo = sim._motors
    tau = extra.get('wheel_torques', np.zeros(nw))
    err = np.clip(sim._cmd_w, -mo.max_speed, mo.max_speed) - st.qdot[sim._wheel_red]
    with np.errstate(divide='ignore', invalid='ignore'):
        integral = np.where(mo.ki > 0, (tau - mo.kp * err) / np.where(mo.ki > 0, mo.ki, 1.0), 0.0)
    mo.integral = np.clip(integral, -mo._i_max, mo._i_max)
    sc = sim._soilc
    sc.reset()
    sim._split = False
    sim._fn_prev = np.full(nw, sim._weight / nw)
    sim._w_bar = float(sim._fn_prev.sum()) / nw
    info = sim._evaluate(st, update=False)[0]
    sc.z_max = np.maximum(extra.get('plastic_sinkage', np.maximum(info['z'], 0.0)), 0.0)
    sim._slip_eff = extra['slip'] if 'slip' in extra else np.array(info['slip_inst'], dtype=float)
    sim._skid_eff = extra['skid'] if 'skid' in extra else np.array(info['skid_inst'], dtype=float)
    sim._dir_eff = np.array(info['dir_inst'], dtype=float)
    sim._slip_t, sim._dir_t = sim._slip_eff.copy(), sim._dir_eff.copy()
    sim._slip_z = np.maximum(sim._slip_eff, 0.0)
    for _ in range(2):      # F_max and the mean normal force at this state's sinkages
        info = sim._evaluate(st, update=False)[0]
        sc.f_max = np.where(sc.z_max > 0.0, np.array(info['fn_load'], dtype=float), 0.0)
        sim._fn_prev = np.array(info['fn'], dtype=float)
        sim._w_bar = float(sim._fn_prev.sum()) / nw
    if anchor is not None:
        sc.anchor = anchor.copy()       # static friction as it held (Snapshot.friction_anchor)
    sim._last = sim._evaluate(st, update=False)[0]
