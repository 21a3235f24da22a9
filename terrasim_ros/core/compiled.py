"""The compiled step path of :class:`~terrasim_ros.core.engine.Simulator`: packing and unpacking.

``Simulator.step(n)`` hands whole runs of steps to
:func:`terrasim_ros.core._step_kernel.run_steps` (one compiled call for up
to ``n`` steps) through :func:`run`.  The call takes a handful of flat
arrays (layout: :mod:`terrasim_ros.core._step_layout`): the simulator's
immutable descriptions packed once (:func:`pack`, cached), its mutable state
gathered into one vector (:func:`gather`, one ``np.concatenate``) and a
fresh last-step buffer.  After the call the simulator's state arrays become
views of that vector and the last step's fields (for
:meth:`Simulator.snapshot`) read-only views of the buffer, built lazily
(:class:`LastStep`): no per-step Python and no copies per call beyond the
gather.  The Python stages of :mod:`terrasim_ros.core.step` stay the
reference and the fallback: a step the kernel does not commit (a guard
fired, a kernel refused its input, a wheel overshot) is taken by
``Simulator._step_once`` (substep retries, precise errors).

:func:`pack`, :func:`gather`, :func:`buffer` and :func:`write_back` are shared
with :class:`terrasim_ros.core.batch.BatchSimulator`.  Units SI.
"""
from __future__ import annotations

import math
from operator import attrgetter, is_ as _is

import numpy as np

from terrasim_ros.core import actuators as _act
from terrasim_ros.core import dynamics as _dyn
from terrasim_ros.core import step as _step
from terrasim_ros.core import terramechanics as _tm
from terrasim_ros.core import _step_layout as _lay
from terrasim_ros.core._numba import HAVE_NUMBA
from terrasim_ros.core.contact import Contacts, _grid_consts, _CONTACT_FIELDS
from terrasim_ros.core.mobility import STATES

__all__ = ['available', 'run', 'settle', 'pack', 'gather', 'buffer', 'write_back', 'LastStep',
           'Packed']

_EMPTY = np.zeros(0)


def _py(fn):
    return getattr(fn, 'py_func', fn)


# the layout functions, uncompiled: the same views in Python as in the kernel
_state_views = _py(_lay.state_views)
_buffer_views = _py(_lay.buffer_views)
_state_size = _py(_lay.state_size)
_buffer_size = _py(_lay.buffer_size)
_workspace = _py(_lay.workspace)
_terms_views = _py(_lay.terms_views)
_terms_size = _py(_lay.terms_size)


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
    actuators, limits, command mapping, step constants, indices), the tuples
    ``(mc, tc, gc, mot, srv, lim, cm, kc, ix, fx)`` of :func:`_pack` flattened
    into a :class:`Packed` (cached on ``sim`` while :func:`_pack_key` is
    unchanged)."""
    key = _pack_key(sim)
    cached = sim.__dict__.get('_kpack')
    if cached is not None and cached[0] == key:
        return cached[1]
    mc, tc, *rest = _pack(sim)
    out = _flatten(sim, (mc, tc[1:], *rest))
    out.heights = tc[0]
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


class Packed:
    """The flat kernel arguments of a simulator's description (``core._step_layout``):
    ``df``, ``di``, the terrain's ``heights``; the sizes ``nw``, ``ns``, ``nq``,
    ``nv``; the state and buffer lengths ``n_state``, ``n_buf``; offsets of the
    scalars ``sc`` in the state (``sc0``) and in the buffer of the normal-force
    row (``fn0``), the holding-torque row (``hold0``) and ``C`` (``c0``); the
    workspace sizes ``n_wf``, ``n_wb`` and this simulator's workspace ``wf``, ``wb``."""

    __slots__ = ('df', 'di', 'heights', 'nw', 'ns', 'nq', 'nv', 'n_state', 'n_buf', 'sc0', 'fn0',
                 'hold0', 'c0', 'n_wf', 'n_wb', 'wf', 'wb')

    def workspace(self):
        """A fresh workspace ``(wf, wb)`` (one per thread that steps)."""
        return np.zeros(self.n_wf), np.zeros(self.n_wb, dtype=np.bool_)


_BIG = 1 << 20      # more than any workspace needs (checked)


def _flatten(sim, tuples) -> Packed:
    items, scalars = [], []

    def walk(x):
        if isinstance(x, tuple):
            for y in x:
                walk(y)
        elif isinstance(x, np.ndarray):
            items.append(x)
        else:
            scalars.append(int(x))
    walk(tuples)
    kinds = [('i' if np.issubdtype(a.dtype, np.integer) else 'f') + str(a.ndim) for a in items]
    if kinds != list(_lay.SPEC) or len(scalars) != 3:
        raise RuntimeError(f'compiled.pack: description layout {kinds} + {len(scalars)} scalars '
                           f'does not match _step_layout.SPEC')
    p = Packed()
    p.nw, p.ns, p.nq, p.nv = int(sim.nw), int(sim.ns), int(sim.model.nq), int(sim.model.nv)
    n = len(items)
    head = [p.nw, p.ns, p.nq, p.nv] + scalars + [n]
    hdr, floats, ints = [], [], []
    fo, io = 0, _lay.HEADER + 4 * n
    for a in items:
        dims = list(a.shape) + [0] * (3 - a.ndim)
        if a.dtype.kind == 'f':
            hdr += [fo] + dims
            floats.append(np.ravel(a).astype(np.float64))
            fo += a.size
        else:
            hdr += [io] + dims
            ints.append(np.ravel(a).astype(np.int64))
            io += a.size
    p.df = np.concatenate(floats)
    p.di = np.concatenate([np.array(head + hdr, dtype=np.int64)] + ints)
    p.n_state = int(_state_size(p.nw, p.ns, p.nq, p.nv))
    p.n_buf = int(_buffer_size(p.nw, p.ns, p.nv))
    # offsets of the fields Python reads or seeds: the views of an index ramp
    p.sc0 = int(_state_views(np.arange(p.n_state, dtype=np.float64), p.nw, p.ns, p.nq,
                             p.nv)[15][0])
    *_, f, C = _buffer_views(np.arange(p.n_buf, dtype=np.float64), p.nw, p.ns, p.nv)
    p.fn0, p.hold0, p.c0 = int(f[0, 0]), int(f[10, 0]), int(C[0, 0])
    # workspace sizes: the views of a large enough pair of arrays
    nb, nqf = items[0].shape[0], items[8].shape[0]
    big_f, big_b = np.zeros(_BIG), np.zeros(_BIG, dtype=np.bool_)
    _, p.n_wf, p.n_wb = _workspace(big_f, big_b, nb, nqf, p.nq, p.nw, p.ns)
    if (max(p.n_wf, p.n_wb) >= _BIG
            or _terms_views(big_f, 0, nb, nqf, p.nq, p.nw)[1] != _terms_size(nb, nqf, p.nq, p.nw)):
        raise RuntimeError('compiled.pack: workspace layout inconsistent')
    p.wf, p.wb = p.workspace()
    return p


_STATE_INDEX = {s: float(i) for i, s in enumerate(STATES)}


#: The simulator's state arrays in the order of the state vector (``v`` as its three
#: parts, ``lstate`` as its four), as attribute paths from the simulator.
_FIELDS = ('_state.base_position', '_state.base_quaternion', '_state.q',
           '_state.base_linear_velocity', '_state.base_angular_velocity', '_state.qdot',
           '_motors.integral', '_servos.reference', '_soilc.z_max', '_soilc.f_max',
           '_soilc.anchor', '_slip_eff', '_skid_eff', '_dir_eff', '_slip_t', '_dir_t', '_slip_z',
           '_cmd_w', '_cmd_s', '_limiter.value', '_limiter.rate', '_limiter.target', '_heading',
           '_f_ext')
_fields = attrgetter(*_FIELDS)


def _setter(path):
    owner, _, name = path.rpartition('.')
    get = attrgetter(owner) if owner else (lambda sim: sim)
    return lambda sim, value: setattr(get(sim), name, value)


_SET = tuple(_setter(f) for f in _FIELDS)


def _scalars(sim) -> tuple:
    """The state vector's ``sc`` (see ``_step_kernel.step_once``)."""
    mob = sim._mobility
    return (1.0 if sim._split else 0.0, sim._w_bar, sim._energy, mob._stall, mob._slide,
            _STATE_INDEX[mob.state], 1.0 if sim._twist_mode else 0.0,
            1.0 if sim._raw_steering else 0.0, 1.0 if sim._settling else 0.0, 0.0)


def gather(sim, p: Packed) -> np.ndarray:
    """The kernel's state vector ``S`` of ``sim`` (a fresh array; layout
    ``_step_layout.state_views``)."""
    f = _fields(sim)
    S = np.concatenate(f[:10] + (np.ravel(f[10]),) + f[11:17] + (_scalars(sim),) + f[17:],
                       dtype=np.float64)
    if S.shape[0] != p.n_state:
        raise RuntimeError(f'compiled.gather: state of {S.shape[0]} numbers, the layout '
                           f'has {p.n_state}')
    return S


class _Resident:
    """A state vector whose views are the simulator's state arrays (installed by
    :func:`write_back`): while they are, the vector *is* the state and the next call
    need not gather it (:func:`_state`).  Copies (deepcopy, pickle) drop it: a copy's
    arrays are views of nothing."""

    __slots__ = ('S', 'views', 'p')

    def __deepcopy__(self, memo):
        return None

    def __reduce__(self):
        return _gone, ()


def _gone():
    return None


def _state(sim, p: Packed):
    """``(S, live)``: the resident state vector if the simulator's arrays are still its
    views (``live``; an array the Python side replaced since, e.g. a new command, is
    copied into its place and the view put back), else a fresh one from
    :func:`gather`; the scalars are written in either case."""
    res = sim.__dict__.get('_kres')
    if res is None or res.p is not p:
        return gather(sim, p), False
    cur = _fields(sim)
    views = res.views
    if not all(map(_is, cur, views)):
        for i, (a, b) in enumerate(zip(cur, views)):
            if a is not b:
                if type(a) is not np.ndarray or a.shape != b.shape:
                    return gather(sim, p), False
                b[...] = a
                _SET[i](sim, b)
    S = res.S
    S[p.sc0:p.sc0 + 10] = _scalars(sim)
    return S, True


def buffer(sim, p: Packed) -> np.ndarray:
    """A fresh last-step buffer ``B`` seeded with the previous normal forces."""
    B = np.zeros(p.n_buf)
    B[p.fn0:p.fn0 + p.nw] = sim._fn_prev
    return B


class LastStep(dict):
    """``Simulator._last`` after a compiled run: the last step's fields (as
    ``step.evaluate``/``advance`` leave them) as read-only views of the run's
    last-step buffer ``B``, built into the dict on first access."""

    def __init__(self, p: Packed, B):
        super().__init__()
        self._args = (p.nw, p.ns, p.nv, B)

    def _fill(self):
        if self._args is not None:
            nw, ns, nv, B = self._args
            self._args = None
            vec, v3, frame, inside, w, f, _C = _buffer_views(B, nw, ns, nv)
            self.update(_info(nw, ns, vec, v3, frame, inside != 0.0, w, f))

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
    # private (the run's own buffer), frozen: snapshot() can hand them out without copying
    for a in (vec, v3, frame, inside, w, f):
        a.flags.writeable = False
    con = object.__new__(Contacts)
    con.__dict__.update(zip(_CONTACT_FIELDS, (vec[0], v3[0], v3[1], v3[2], frame, vec[1],
                                              vec[2], v3[3], vec[3], inside)))
    return dict(con=con, wc=w[0], ww=w[1], fn=f[0, :nw], fdp=f[1, :nw],
                fs=f[2, :nw], mr=f[3, :nw], slip=f[4, :nw], skid=f[5, :nw], tau_w=f[6, :nw],
                z=con.sinkage, z_eff=f[7, :nw], w_rel=f[8, :nw], tau_s=f[9, :ns])


def write_back(sim, S, done: int, B, p: Packed, live: bool = False) -> None:
    """Install the state the kernel advanced by ``done`` (> 0) steps: unless ``live``
    (``S`` is already the simulator's state, :func:`_state`) the simulator's state
    arrays become views of ``S`` (the run's own: :func:`gather` or a copy of a batch
    row); the last step's fields become read-only views of ``B``."""
    if not live:
        (pos, quat, q, v, integral, sref, zm, fm, an, se, ke, de, slt, dit, sz, _sc, cw, cs,
         lstate, fe) = _state_views(S, p.nw, p.ns, p.nq, p.nv)
        views = (pos, quat, q, v[:3], v[3:6], v[6:], integral, sref, zm, fm, an, se, ke, de, slt,
                 dit, sz, cw, cs, lstate[0:2], lstate[2:4], lstate[4:6], lstate[6:8], fe)
        for put, a in zip(_SET, views):
            put(sim, a)
        res = _Resident()
        res.S, res.views, res.p = S, views, p
        sim._kres = res
    split, w_bar, energy, stall, slide, mstate = S[p.sc0:p.sc0 + 6].tolist()
    sim._split = split != 0.0
    sim._w_bar = w_bar
    sim._energy = energy
    mob = sim._mobility
    mob._stall, mob._slide, mob.state = stall, slide, STATES[int(mstate)]
    sim._steps += done
    sim._time = sim._steps * sim.dt
    nw, nv = p.nw, p.nv
    # a writable copy: the reference path's kernels take it as an argument (C it
    # recomputes before use)
    sim._fn_prev = B[p.fn0:p.fn0 + nw].copy()
    if sim._settling:
        sim._hold = B[p.hold0:p.hold0 + nw].copy()
    B.flags.writeable = False
    sim._C = B[p.c0:p.c0 + nv * nv].reshape(nv, nv)
    sim._last = LastStep(p, B)


def settle(sim, n_max: int, n_min: int, keep: float):
    """The set-down's settling loop (``setdown.set_down``) in one compiled call.
    Returns ``(done, converged, code)``: steps committed, whether the rover came
    to rest, and 0 or the code of the step that was not committed (the caller
    goes on with the reference loop from step ``done``)."""
    from terrasim_ros.core._step_kernel import settle_steps
    p = pack(sim)
    S, live = _state(sim, p)
    B = buffer(sim, p)
    code, k, conv = settle_steps(int(n_max), int(n_min), float(keep), p.df, p.di, p.heights,
                                 sim._prm, _tm._soil_params(sim.soil), S, B, p.wf, p.wb)
    if k:
        write_back(sim, S, k, B, p, live)
    return k, bool(conv), int(code)


def run(sim, n: int):
    """Advance ``sim`` by up to ``n`` steps in one compiled call.  Returns
    ``(done, code)``: steps committed, and 0 or the kernel code of the step
    that stopped the run (not committed: the caller takes it through the
    reference path)."""
    from terrasim_ros.core._step_kernel import run_steps
    p = pack(sim)
    S, live = _state(sim, p)
    B = buffer(sim, p)
    code, k = run_steps(int(n), p.df, p.di, p.heights, sim._prm, _tm._soil_params(sim.soil), S,
                        B, p.wf, p.wb)
    if k:
        write_back(sim, S, k, B, p, live)
    return k, code
