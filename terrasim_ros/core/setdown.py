"""Set-down: placing the rover at rest on the terrain (``Simulator.reset``, ``set_terrain``).

:func:`set_down` orients the body to the least-squares plane of the terrain
under the wheels, lowers it until the lowest wheel touches, places it
kinematically so that every wheel touches (:func:`conform`: base height,
roll, pitch and the passive suspension joints by bounded least squares), and
lets it settle into the soil under gravity with its wheels braked, heavy
velocity damping and no slip-sinkage (at most ``sim.settle_time`` s,
deterministic).  Then velocities are zeroed and the wheel motors' integrators
take over the brake's holding torque.  Details: docs/engine.md, "Set-down".
Units: SI.
"""
from __future__ import annotations

import math

import numpy as np

from terrasim_ros.core import compiled as _compiled
from terrasim_ros.core import dynamics as _dyn
from terrasim_ros.core.contact import wheel_contacts
from terrasim_ros.core.spatial import quat_to_matrix
from terrasim_ros.core.step import advance

__all__ = ['set_down', 'conform', 'passive_coordinates']


def set_down(sim, x: float, y: float, yaw: float) -> None:
    m = sim.model
    c, s = math.cos(yaw), math.sin(yaw)
    p = sim._wheel_xy
    wx = x + c * p[:, 0] - s * p[:, 1]
    wy = y + s * p[:, 0] + c * p[:, 1]
    h = sim.terrain.height(wx, wy)
    # least-squares plane z = a + b (x - x0) + c (y - y0) under the wheels
    A = np.stack([np.ones_like(wx), wx - x, wy - y], axis=1)
    coef = np.linalg.lstsq(A, h, rcond=None)[0] if sim.nw >= 3 else np.array([h.mean(), 0.0, 0.0])
    n = np.array([-coef[1], -coef[2], 1.0])
    n /= np.linalg.norm(n)
    head = np.array([c, s, 0.0])
    xb = head - head.dot(n) * n
    xb /= np.linalg.norm(xb)
    yb = np.cross(n, xb)
    from terrasim_ros.core.spatial import matrix_to_quat
    quat = matrix_to_quat(np.stack([xb, yb, n], axis=1))
    z0 = float(sim.terrain.height(x, y)) + 1.0
    st = _dyn.state_at_rest(m, position=(x, y, z0), quaternion=quat)
    kin = _dyn.forward_kinematics(m, st)
    con = wheel_contacts(sim.terrain, centres=kin.wheel_centres, headings=kin.wheel_headings,
                         radius=sim._r)
    nz = np.maximum(con.normal[:, 2], 1e-3)
    st.base_position[2] -= float(np.min(-con.sinkage / nz))
    st = conform(sim, st)
    kin = _dyn.forward_kinematics(m, st)
    con = wheel_contacts(sim.terrain, centres=kin.wheel_centres, headings=kin.wheel_headings,
                         radius=sim._r)
    nz = np.maximum(con.normal[:, 2], 1e-3)
    st.base_position[2] -= float(np.min(-con.sinkage / nz))
    sim._state = st
    sim._fn_prev = np.full(sim.nw, sim._weight / sim.nw)
    sim._w_bar = float(sim._fn_prev.sum()) / sim.nw
    sim._slip_eff = np.zeros(sim.nw)
    sim._slip_z = np.zeros(sim.nw)
    sim._slip_t = np.zeros(sim.nw)
    sim._dir_t = np.zeros(sim.nw)
    sim._split = False
    sim._skid_eff = np.zeros(sim.nw)
    sim._dir_eff = np.zeros(sim.nw)
    sim._motors.reset()
    sim._servos.reset(m.coupling[sim._steer_full] @ st.q if sim.ns else np.zeros(0))
    cmd_w, cmd_s, f_ext = sim._cmd_w, sim._cmd_s, sim._f_ext
    clock = (sim._time, sim._steps, sim._energy)
    sim._cmd_w = np.zeros(sim.nw)
    sim._f_ext = np.zeros(3)
    sim._hold = np.zeros(sim.nw)
    sim._settling = True
    try:
        n_max = max(1, int(round(sim.settle_time / sim.dt)))
        n_min = max(1, int(round(0.05 / sim.dt)))
        keep = 0.9 ** (sim.dt / 0.002)
        start = 0
        if _compiled.available(sim, settling=True):
            # the loop below in one compiled call; a step it does not commit is
            # taken (and raises, if it must) by the loop from there on
            start, converged, code = _compiled.settle(sim, n_max, n_min, keep)
            if converged or (not code and start >= n_max):
                start = n_max
        for i in range(start, n_max):
            advance(sim, settling=True)
            # the rover is nominally at rest: no slip-sinkage while it settles
            # (a braked wheel pushed along by the suspension would otherwise
            # skid, lose normal force and dig itself in)
            sim._slip_eff[:] = 0.0
            sim._slip_z[:] = 0.0
            sim._skid_eff[:] = 0.0
            st = sim._state
            st.base_linear_velocity *= keep
            st.base_angular_velocity *= keep
            st.qdot *= keep
            if i >= n_min and max(np.abs(st.base_linear_velocity).max(),
                                  np.abs(st.base_angular_velocity).max(),
                                  np.abs(st.qdot).max() if st.qdot.size else 0.0) < 1e-4:
                break
    finally:
        sim._settling = False
        sim._cmd_w, sim._cmd_s, sim._f_ext = cmd_w, cmd_s, f_ext
        sim._time, sim._steps, sim._energy = clock
    st = sim._state
    st.base_linear_velocity[:] = 0.0
    st.base_angular_velocity[:] = 0.0
    st.qdot[:] = 0.0
    # the wheel motors take over the brake's holding torque (integrator preset)
    sim._motors.hold(sim._hold)
    sim._servos.reset(m.coupling[sim._steer_full] @ st.q if sim.ns else np.zeros(0))


def passive_coordinates(sim, *, steering: bool = False):
    """Reduced indices (k,) of the passive joints (neither wheel nor steering;
    with ``steering`` the steering joints too) and their bounds (k,), (k,)
    from the joint limits of every full joint they move (+-inf: no limit)."""
    m = sim.model
    busy = set(int(i) for i in sim._wheel_red)
    if not steering:
        busy |= set(int(i) for i in sim._steer_red)
    idx, lo, hi = [], [], []
    G = np.asarray(m.coupling)
    for k in range(m.nq):
        if k in busy:
            continue
        a, b = -np.inf, np.inf
        for j in np.flatnonzero(G[:, k]):
            g = float(G[j, k])
            l, u = float(m.joint_lower[j]) / g, float(m.joint_upper[j]) / g
            l, u = min(l, u), max(l, u)
            a, b = max(a, l), min(b, u)
        idx.append(k)
        lo.append(a)
        hi.append(b)
    return np.array(idx, dtype=int), np.array(lo), np.array(hi)


def conform(sim, st0: _dyn.RoverState) -> _dyn.RoverState:
    """Kinematic placement: base height, roll, pitch (yaw kept) and the passive
    joints such that every wheel just touches the terrain (sinkage 0).

    Least squares (``scipy.optimize.least_squares``, bounded by the joint
    limits) on the signed sinkages (nw,) m of ``wheel_contacts`` at the
    forward kinematics, plus weak regularisation rows (1e-3 m/rad) towards
    the start pose, which keep the problem well posed when the wheels do
    not determine every unknown.  Starts from ``st0`` (body on the
    least-squares terrain plane, joints at zero); returns a new state, or
    ``st0`` itself when the solution is not finite.
    """
    from scipy.optimize import least_squares
    from terrasim_ros.core.spatial import quat_from_rpy, rpy_from_matrix
    m = sim.model
    pidx, plo, phi = passive_coordinates(sim)
    roll0, pitch0, yaw0 = (float(a) for a in rpy_from_matrix(quat_to_matrix(st0.base_quaternion)))
    x0 = np.concatenate([[st0.base_position[2], roll0, pitch0], st0.q[pidx]])
    lo = np.concatenate([[-np.inf, roll0 - 1.0, pitch0 - 1.0], plo])
    hi = np.concatenate([[np.inf, roll0 + 1.0, pitch0 + 1.0], phi])
    x0 = np.clip(x0, lo, hi)
    reg = 1e-3

    def state(x):
        st = st0.copy()
        st.base_position[2] = x[0]
        st.base_quaternion = quat_from_rpy(x[1], x[2], yaw0)
        st.q[pidx] = x[3:]
        return st

    def residual(x):
        kin = _dyn.forward_kinematics(m, state(x))
        con = wheel_contacts(sim.terrain, centres=kin.wheel_centres,
                             headings=kin.wheel_headings, radius=sim._r)
        return np.concatenate([con.sinkage, reg * (x[1:] - x0[1:])])

    if not np.all(np.isfinite(residual(x0))):
        return st0
    sol = least_squares(residual, x0, bounds=(lo, hi), method='trf', x_scale=1.0,
                        diff_step=1e-7, xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=200)
    if not np.all(np.isfinite(sol.x)):
        return st0
    return state(sol.x)

# ------------------------------------------------------------ one step
