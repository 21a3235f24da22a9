"""The compiled step path of :class:`~terrasim_ros.core.engine.Simulator`: packing and unpacking.

``Simulator.step(n)`` hands whole runs of steps to
:func:`terrasim_ros.core._step_kernel.run_steps` (one compiled call for up
to ``n`` steps) through :func:`run`, which packs the simulator's immutable
descriptions and mutable state into the kernel's arguments, and after the
call writes the state back and builds the last step's fields for
:meth:`Simulator.snapshot` (lazily: only what a snapshot reads, once per
call, not per step).  The Python stages of :mod:`terrasim_ros.core.step` stay
the reference and the fallback: a step the kernel does not commit (a guard
fired, a kernel refused its input, a wheel overshot) is taken by
``Simulator._step_once`` (substep retries, precise errors).

:func:`pack` is shared with :class:`terrasim_ros.core.batch.BatchSimulator`.
Units SI.
"""
from __future__ import annotations

import math

import numpy as np

from terrasim_ros.core import actuators as _act
from terrasim_ros.core import dynamics as _dyn
from terrasim_ros.core import step as _step
from terrasim_ros.core import terramechanics as _tm
from terrasim_ros.core._numba import HAVE_NUMBA
from terrasim_ros.core.contact import Contacts, _grid_consts, _CONTACT_FIELDS
from terrasim_ros.core.mobility import STATES

__all__ = ['available', 'run', 'settle', 'pack', 'state_arrays', 'write_back', 'LastStep']

_EMPTY = np.zeros(0)


def available(sim, *, settling: bool = False) -> bool:
    """True if ``sim`` can step through the compiled kernel (numba present, the
    one-pass dynamics in use, not switched off; not settling unless ``settling``)."""
    return (HAVE_NUMBA and sim._compiled and sim._fast_terms
            and (settling or not sim._settling))


def _f(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def _i(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int64)


def _pack_key(sim):
    """Identity of everything :func:`pack` reads (arrays edited in place are seen
    through the cached references; replaced objects change the key)."""
    return (id(sim.model), id(sim.terrain), id(sim._geom2), sim._geom2.get('radius') is sim._r2,
            id(sim._r), id(sim._rs), id(sim._width), id(sim._motors), id(sim._servos),
            id(sim._limiter), id(sim._stops), sim._motors.dt, sim._servos.dt, sim._limiter.dt,
            sim._mobility.dt, sim._g, _step.SLIP_SPEED_EPSILON, _step.SINKAGE_SLIP_LENGTH,
            _step.SLIP_REST_TIME, _step.JOINT_STOP_STIFFNESS, _step.JOINT_STOP_DAMPING,
            _act.SPEED_BAND)


def pack(sim):
    """The kernel's description arguments of ``sim`` (model, terrain, geometry,
    actuators, limits, command mapping, step constants, indices): a tuple
    ``(mc, tc, gc, mot, srv, lim, cm, kc, ix, fx)`` (cached on ``sim`` while
    :func:`_pack_key` is unchanged)."""
    key = _pack_key(sim)
    cached = sim.__dict__.get('_kpack')
    if cached is not None and cached[0] == key:
        return cached[1]
    out = _pack(sim)
    sim._kpack = (key, out)
    return out


def _pack(sim):
    m = sim.model
    c = m.__dict__.get('_terms_consts')
    if c is None:
        _dyn.dynamics_terms(m, sim._state, gravity=sim.gravity)
        c = m.__dict__['_terms_consts']
    mc = tuple(c) + (_dyn._gravity(sim.gravity),)
    tc = _grid_consts(sim.terrain)
    r = _f(sim._r)
    g2 = sim._geom2
    geom2 = (_f(g2['radius']), _f(g2['width']), _f(g2['lug_height']), _f(g2['shearing_radius']),
             _f(g2['deformation_radius']))
    TM = (_tm._U, _tm._W, _tm._FW, _tm._REM, _EMPTY)
    gc = (r, _f(sim._width), _f(sim._rs), geom2, 0.5 * r, 0.5 * r,
          _f(sim._soilc.wheel_mass), TM)
    mo = sim._motors
    mot = (_f(mo.kp), _f(mo.ki), _f(mo.max_torque), _f(mo.max_speed), _f(mo._i_max))
    sv = sim._servos
    srv = (_f(sv.lower), _f(sv.upper), _f(sv.max_rate), _f(sv.kp), _f(sv.kd), _f(sv.max_torque))
    li = sim._limiter
    lim = (_f(li._vmax), _f(li._acc), _f(li._dec), _f(li._jerk))
    cm = (_f(sim._wheel_xy), _f(sim._steer_xy.reshape(-1, 2)), _i(sim._wheel_steer),
          _f(sim._steer_sign), bool(m.drive == 'explicit_steering' and sim.ns))
    kc = np.array([_step.SLIP_SPEED_EPSILON, _step.SINKAGE_SLIP_LENGTH, _step.SLIP_REST_TIME,
                   _step.JOINT_STOP_STIFFNESS, _step.JOINT_STOP_DAMPING, _step._MAX_BASE_SPEED,
                   _step._MAX_BASE_RATE, _act.SPEED_BAND, math.cos(_tm.DEFAULT_MAX_ENTRY_ANGLE),
                   _tm._BETA_MAX, sim._g, mo.dt, sv.dt, li.dt, sim._mobility.dt, _step._DZ,
                   _step._SETTLE_BRAKE],
                  dtype=np.float64)
    si, slo, shi = sim._stops
    ix = (_i(sim._wheel_red), _i(sim._steer_red), _i(sim._wheel_dof), _i(sim._steer_dof), _i(si))
    fx = (_f(sim._wheel_speed_limit), _f(slo), _f(shi))
    return mc, tc, gc, mot, srv, lim, cm, kc, ix, fx


def state_arrays(sim):
    """The kernel's mutable arguments of ``sim`` (fresh arrays, or the simulator's
    own where the reference path also updates them in place)."""
    st = sim._state
    sc0 = sim._soilc
    li = sim._limiter
    pos = _f(st.base_position).copy()
    quat = _f(st.base_quaternion).copy()
    q = _f(st.q).copy()
    v = np.concatenate([st.base_linear_velocity, st.base_angular_velocity, st.qdot]).astype(float)
    mob = sim._mobility
    sc = np.array([1.0 if sim._split else 0.0, sim._w_bar, sim._energy, mob._stall, mob._slide,
                   float(STATES.index(mob.state)), 1.0 if sim._twist_mode else 0.0,
                   1.0 if sim._raw_steering else 0.0, 1.0 if sim._settling else 0.0, 0.0])
    lstate = np.concatenate([li.value, li.rate, li.target, sim._heading]).astype(float)
    integral = _f(sim._motors.integral).copy()
    sref = _f(sim._servos.reference).copy()
    arrays = [pos, quat, q, v, integral, sref]
    for name in ('z_max', 'f_max', 'anchor'):
        setattr(sc0, name, _f(getattr(sc0, name)))
        arrays.append(getattr(sc0, name))
    for name in ('_slip_eff', '_skid_eff', '_dir_eff', '_slip_t', '_dir_t', '_slip_z'):
        setattr(sim, name, _f(getattr(sim, name)))
        arrays.append(getattr(sim, name))
    sim._cmd_w = _f(sim._cmd_w)
    sim._cmd_s = _f(sim._cmd_s)
    arrays += [sc, sim._cmd_w, sim._cmd_s, lstate, _f(sim._f_ext)]
    return arrays


def _buffers(sim):
    b = sim.__dict__.get('_kbuf')
    nw, ns, nv = sim.nw, sim.ns, sim.model.nv
    if b is None:
        b = (np.empty((4, nw)), np.empty((4, nw, 3)), np.empty((nw, 3, 3)),
             np.empty(nw, dtype=np.bool_), np.empty((2, nw, 6)),
             np.zeros((11, max(nw, ns))), np.empty((nv, nv)))
        sim._kbuf = b
    return b


class LastStep(dict):
    """``Simulator._last`` after a compiled run: the last step's fields (as
    ``step.evaluate``/``advance`` leave them) from copies of the kernel's
    buffers, built into the dict on first access."""

    def __init__(self, nw, ns, bufs):
        super().__init__()
        self._args = (nw, ns, bufs)

    def _fill(self):
        if self._args is not None:
            nw, ns, bufs = self._args
            self._args = None
            self.update(_info(nw, ns, *bufs))

    def __getitem__(self, key):
        self._fill()
        return super().__getitem__(key)

    def get(self, key, default=None):
        self._fill()
        return super().get(key, default)

    def __contains__(self, key):
        self._fill()
        return super().__contains__(key)

    def __iter__(self):
        self._fill()
        return super().__iter__()

    def __len__(self):
        self._fill()
        return super().__len__()

    def keys(self):
        self._fill()
        return super().keys()

    def items(self):
        self._fill()
        return super().items()

    def __deepcopy__(self, memo):
        import copy
        self._fill()
        return copy.deepcopy(dict(self), memo)


def _info(nw, ns, vec, v3, frame, inside, w, f):
    # private copies, frozen: snapshot() can hand them out without copying again
    for a in (vec, v3, frame, inside, w, f):
        a.flags.writeable = False
    con = object.__new__(Contacts)
    con.__dict__.update(zip(_CONTACT_FIELDS, (vec[0], v3[0], v3[1], v3[2], frame, vec[1],
                                              vec[2], v3[3], vec[3], inside)))
    return dict(con=con, wc=w[0], ww=w[1], fn=f[0, :nw], fdp=f[1, :nw],
                fs=f[2, :nw], mr=f[3, :nw], slip=f[4, :nw], skid=f[5, :nw], tau_w=f[6, :nw],
                z=con.sinkage, z_eff=f[7, :nw], w_rel=f[8, :nw], tau_s=f[9, :ns])


def write_back(sim, arrays, done: int, buf) -> None:
    """Install the state the kernel advanced by ``done`` (> 0) steps: ``arrays`` as
    :func:`state_arrays` gave them (or copies of them: a batch's rows), ``buf``
    the kernel's last-step buffers (:func:`_buffers`; copied here)."""
    (pos, quat, q, v, integral, sref, zm, fm, an, se, ke, de, slt, dit, sz, sc, cw, cs,
     lstate, _fe) = arrays
    # the arrays the reference path updates in place (already the simulator's own
    # in the single-rover path)
    sc0 = sim._soilc
    sc0.z_max, sc0.f_max, sc0.anchor = zm, fm, an
    sim._slip_eff, sim._skid_eff, sim._dir_eff, sim._slip_t, sim._dir_t, sim._slip_z = \
        se, ke, de, slt, dit, sz
    sim._cmd_w, sim._cmd_s = cw, cs
    st = sim._state
    st.base_position = pos
    st.base_quaternion = quat
    st.q = q
    st.base_linear_velocity = v[:3].copy()
    st.base_angular_velocity = v[3:6].copy()
    st.qdot = v[6:].copy()
    sim._motors.integral = integral
    sim._servos.reference = sref
    sim._split = bool(sc[0])
    sim._w_bar = float(sc[1])
    sim._energy = float(sc[2])
    mob = sim._mobility
    mob._stall, mob._slide, mob.state = float(sc[3]), float(sc[4]), STATES[int(sc[5])]
    li = sim._limiter
    li.value, li.rate, li.target = lstate[0:2].copy(), lstate[2:4].copy(), lstate[4:6].copy()
    sim._heading = lstate[6:8].copy()
    sim._steps += done
    sim._time = sim._steps * sim.dt
    sim._last = LastStep(sim.nw, sim.ns, tuple(a.copy() for a in buf[:6]))
    sim._fn_prev = buf[5][0, :sim.nw].copy()
    sim._C = buf[6].copy()
    if sim._settling:
        sim._hold = buf[5][10, :sim.nw].copy()


def settle(sim, n_max: int, n_min: int, keep: float):
    """The set-down's settling loop (``setdown.set_down``) in one compiled call.
    Returns ``(done, converged, code)``: steps committed, whether the rover came
    to rest, and 0 or the code of the step that was not committed (the caller
    goes on with the reference loop from step ``done``)."""
    from terrasim_ros.core._step_kernel import settle_steps
    args = pack(sim)
    arrays = state_arrays(sim)
    buf = _buffers(sim)
    buf[5][0, :sim.nw] = sim._fn_prev
    done = np.zeros(2, dtype=np.int64)
    code = settle_steps(int(n_max), int(n_min), float(keep), *args, sim._prm,
                        _tm._soil_params(sim.soil), *arrays, *buf, done)
    k = int(done[0])
    if k:
        write_back(sim, arrays, k, buf)
    return k, bool(done[1]), int(code)


def run(sim, n: int):
    """Advance ``sim`` by up to ``n`` steps in one compiled call.  Returns
    ``(done, code)``: steps committed, and 0 or the kernel code of the step
    that stopped the run (not committed: the caller takes it through the
    reference path)."""
    from terrasim_ros.core._step_kernel import run_steps
    args = pack(sim)
    arrays = state_arrays(sim)
    buf = _buffers(sim)
    buf[5][0, :sim.nw] = sim._fn_prev
    done = np.zeros(1, dtype=np.int64)
    code = run_steps(int(n), *args, sim._prm, _tm._soil_params(sim.soil), *arrays, *buf, done)
    k = int(done[0])
    if k:
        write_back(sim, arrays, k, buf)
    return k, int(code)
