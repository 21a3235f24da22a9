"""One engine step: the stages that advance a :class:`~terrasim_ros.core.engine.Simulator`.

``advance(sim)`` is one linearly implicit Euler step of ``sim.dt`` seconds,
as named stages over the simulator's state (all quantities at the start of
the step; docs/engine.md has the physics):

1. :func:`evaluate` -- kinematics (``_engine_dynamics``), wheel contacts on the
   DEM (``contact.wheel_contacts``), contact-frame velocities, the wheel-soil
   forces (:func:`soil_forces`: the paper's Eq. 16-20 at the plastic
   sinkage with the transient slip states, continued past the model's
   largest sinkage by :func:`deep_sinkage`), the plastic normal force, static
   friction and rest blend with their Jacobians (``_engine_kernels``), the
   actuators and the external force;
2. the implicit solve ``(H + dt C + dt^2 K) dv = dt (f - dt K v)``, with the
   loading -> unloading re-solve for wheels that start to rise;
3. integration of the positions and the guards (:func:`fail` raises
   :class:`SimulationError`);
4. commit: soil memory, static-friction anchors and transient slips
   (``_engine_kernels.commit_kernel``), the pre-slip hand-over
   (:func:`preslip`) and the sinkage slip (:func:`relax_sinkage_slip`).

The set-down lives in :mod:`terrasim_ros.core.setdown`, the command mapping
in :mod:`terrasim_ros.core.commands`, the soil-contact laws in
:mod:`terrasim_ros.core.soilcontact`.  Units: SI; inertial frame = odom.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from terrasim_ros.core import dynamics as _dyn
from terrasim_ros.core import terramechanics as _tm
from terrasim_ros.core import _engine_kernels as _ek
from terrasim_ros.core import actuators as _act
from terrasim_ros.core.contact import wheel_contacts
from terrasim_ros.core.soilcontact import smoothstep

__all__ = ['SimulationError', 'advance', 'evaluate', 'soil_forces', 'deep_sinkage', 'preslip',
           'relax_sinkage_slip', 'fail', 'SLIP_SPEED_EPSILON', 'SLIP_REST_TIME',
           'SINKAGE_SLIP_LENGTH', 'MAX_SUBSTEP_LEVEL', 'PRESLIP_UNWIND', 'JOINT_STOP_STIFFNESS',
           'JOINT_STOP_DAMPING', 'joint_stops']

#: Speed (m/s) below which the slip ratio is regularised (terramechanics.wheel_motion):
#: slip-sinkage needs the wheel to travel; the skid angle the transient skid relaxes
#: to is regularised by the same speed (atan2(d v_y, max(d v_x, eps))); see docs/engine.md.
SLIP_SPEED_EPSILON = 0.02
#: Time (s) in which the transient slip of a wheel at rest decays (1/e).
SLIP_REST_TIME = 0.2
#: Travel (in contact-patch half-lengths) over which slip-sinkage develops: the
#: sinkage exponent N = n0 + n1 s uses a slip state lagging the driving slip
#: over this travel (docs/engine.md, "Slip-sinkage").
SINKAGE_SLIP_LENGTH = 4.0
#: Unwinding of the pre-slip state (the static-friction force a wheel held,
#: handed over to the paper's forces as a slip state ``(s_t, d_t)``): besides
#: the transient slip's relaxation over wheel travel, it relaxes by one e-fold
#: per ``1 / PRESLIP_UNWIND`` shear moduli (k, k_y) of slip displacement
#: ``|v_x - r w|, |v_y|``: the held force is shear stored in the soil, and it
#: unwinds as the soil shears, not as the wheel travels.  Without it a held
#: force outlived a reversal of the wheel's travel and pushed the rover the
#: way it was sliding (docs/engine.md, "No energy from the held force").
PRESLIP_UNWIND = 1.0
#: Substep retries of a step whose guard fired: dt/2, dt/4, ... down to dt / 2**this.
MAX_SUBSTEP_LEVEL = 4

# Finite-difference Jacobians of the soil wrench: six row sets per step
# (nominal; v_x, v_y, v_z perturbed by _DV m/s; spin by _DV / r rad/s; sinkage
# by _DZ m), see _engine_kernels.soil_terms_kernel.
_NSETS = 6
_DV = 1e-4
_DZ = 1e-6

# Set-down: viscous brake (N m s/rad) on the wheel joints while settling, so
# the wheels do not roll while the motors' integrators could not yet hold them.
_SETTLE_BRAKE = 1.0e4

# Joint-limit stops (the URDF <limit> of passive and steering joints): a
# one-sided spring-damper on the joint coordinate beyond its limit, in the
# implicit step (stiffness and damping terms), so a steering servo that the
# soil overpowers ends at its mechanical stop instead of swivelling round.
JOINT_STOP_STIFFNESS = 2.0e4    # N m/rad
JOINT_STOP_DAMPING = 2.0e2      # N m s/rad

# Guard bounds ("far past limits"): a state beyond them is not physical.
_MAX_BASE_SPEED = 20.0          # m/s
_MAX_BASE_RATE = 50.0           # rad/s
_WHEEL_SPEED_FACTOR = 10.0      # x max_speed (+ 10 rad/s)


class SimulationError(RuntimeError):
    """A step produced a non-finite or absurd state; names the step and cause.

    Attributes: ``step`` (int, 1-based number of the step that failed),
    ``time`` (s, simulated time before that step), ``cause`` (str).
    """

    def __init__(self, step: int, time: float, cause: str):
        self.step = int(step)
        self.time = float(time)
        self.cause = str(cause)
        super().__init__(f'simulation step {self.step} (t = {self.time:.6f} s): {self.cause}')



@dataclass(frozen=True)
class _Forces:
    """The wheel-soil force fields the engine uses (normal and tangential parts
    may come from two evaluations, see ``Simulator._soil``)."""
    normal: np.ndarray
    drawbar_pull: np.ndarray
    side: np.ndarray
    resistance_moment: np.ndarray
    overturning_moment: np.ndarray
    steering_moment: np.ndarray
    clamped: np.ndarray
    theta1: np.ndarray



def evaluate(sim, st, *, update: bool):
    """Everything acting on the rover in state ``st``: a dict of the step's
    quantities, the generalized forces and the implicit-integration terms."""
    m = sim.model
    nw = sim.nw
    kin = sim._dynamics.kinematics(st)
    con = wheel_contacts(sim.terrain, centres=kin.wheel_centres, headings=kin.wheel_headings,
                         radius=sim._r)
    frame = con.frame
    z = con.sinkage
    sc = sim._soilc
    z_max = sc.z_max
    # contact-frame wheel velocities, spin rates, and the sinkages of the
    # force evaluation: the paper's forces depend on the sinkage and the
    # engine's slip states only, so one evaluation at z_eff and one at the
    # perturbed sinkage serve the nominal and the five perturbed row sets of
    # the finite-difference Jacobians (velocity perturbations act through
    # the plastic damping and the static friction, in the kernel)
    v_c = np.empty((nw, 3))
    spin = np.empty(nw)
    axles = np.empty((nw, 3))
    z2 = np.empty(2 * nw)
    _ek.contact_motion_kernel(kin.wheel_velocities, kin.wheel_angular_velocities,
                              kin.wheel_rotations, frame, z, z_max, _DZ, v_c, spin, axles, z2)
    z_eff = z2[:nw]
    mot, f, ft = soil_forces(sim, z2, v_c, spin, sim._w_bar)
    J = sim._dynamics.wheel_jacobians()                  # (nw, 6, nv)
    if not J.flags.c_contiguous:
        J = np.ascontiguousarray(J)
    nv = m.nv
    wc = np.empty((nw, 6))
    ww = np.empty((nw, 6))
    parts = np.empty((4, nw))
    aux = np.empty((3, nw))
    flags = np.empty((2, nw), dtype=np.bool_)
    stick = np.empty((nw, 2))
    U = np.empty((nw, 4, nv))
    sim._C = np.empty((nv, nv))
    sim._Kg = np.empty((nv, nv))
    nJ = np.empty((nw, nv))
    Kw = np.empty((nw, nv))
    dWc = np.empty((nw, 6, 5))
    _ek.soil_terms_kernel(v_c, spin, z, frame, J, axles, f.normal, ft.drawbar_pull, ft.side,
                          ft.resistance_moment, ft.overturning_moment, ft.steering_moment,
                          f.theta1, z_max, sc.f_max,
                          sc.anchor, sim._fn_prev, sim._r, sim._width, sc.wheel_mass,
                          sim._prm, wc, ww, parts, aux, flags, stick, U, sim._C,
                          sim._Kg, nJ, Kw, dWc)
    fdp, fs, fn, mr = parts
    lam, wgt, speed = aux
    # actuators (wheel and steering joints are independent coordinates, so
    # their full joint rates are qdot entries; passive joints get no torque)
    w_rel = st.qdot[sim._wheel_red]
    tau_w, damp_w = sim._motors.torque(sim._cmd_w, w_rel, update=update)
    tau = np.zeros(m.nq)
    tau[sim._wheel_red] = tau_w
    if sim.ns:
        tau_s, stiff_s, damp_s = sim._servos.torque(sim._cmd_s, st.q[sim._steer_red],
                                                     st.qdot[sim._steer_red], update=update)
        tau[sim._steer_red] = tau_s
    else:
        tau_s = stiff_s = damp_s = sim._empty
    # external force at the base centre of mass
    bw = np.zeros(6)
    if sim._f_ext.any():
        lever = kin.base_com - st.base_position
        bw[:3] = sim._f_ext
        bw[3:] = np.cross(lever, sim._f_ext)
    info = dict(kin=kin, con=con, wc=wc, ww=ww, slip=sim._slip_eff.copy(),
                skid=sim._skid_eff.copy(), slip_inst=mot.slip, skid_inst=mot.skid,
                dir_inst=mot.direction, speed=speed, fn_load=f.normal[:nw],
                fn=fn, fdp=fdp, fs=fs, mr=mr, z=z, z_eff=z_eff, v_c=v_c, tau_w=tau_w,
                tau_s=tau_s, w_rel=w_rel, clamped=f.clamped[:nw],
                loading=flags[0], released=flags[1], wgt=wgt, lam=lam, stick_raw=stick,
                U=U, nJ=nJ, Jn=nJ, Kw=Kw, J=J, dWc=dWc)
    D = np.zeros(nv)
    K = np.zeros(nv)
    D[sim._wheel_dof] = damp_w + _SETTLE_BRAKE if sim._settling else damp_w
    if sim.ns:
        D[sim._steer_dof] = damp_s
        K[sim._steer_dof] = stiff_s
    joint_stops(sim, st, tau, D, K)
    return info, tau, bw, D, K


def joint_stops(sim, st, tau, D, K) -> None:
    """Add the joint-limit stops to the joint torques ``tau`` (nq,) N m and the
    implicit step's damping ``D`` and stiffness ``K`` (nv,): for a coordinate
    beyond its limit by ``p`` rad, ``-JOINT_STOP_STIFFNESS p -
    JOINT_STOP_DAMPING qdot``; nothing inside the limits."""
    idx, lo, hi = sim._stops
    if not idx.shape[0]:
        return
    q = st.q[idx]
    pen = np.maximum(q - hi, 0.0) + np.minimum(q - lo, 0.0)
    on = pen != 0.0
    if not on.any():
        return
    k = JOINT_STOP_STIFFNESS * on
    c = JOINT_STOP_DAMPING * on
    tau[idx] += -k * pen - c * st.qdot[idx]
    K[6 + idx] += k
    D[6 + idx] += c


def soil_forces(sim, z_eff, v_c, spin, w_bar):
    """Travel-frame motion (nw rows) and the paper's forces at the sinkages
    ``z_eff`` (2 nw rows: nominal and perturbed sinkage).

    The forces use the *transient* slip and skid (relaxed toward the
    instantaneous ones over the contact-patch length, see
    ``_engine_kernels.commit_kernel``).
    Returns ``(motion, forces, tangential_forces)``: while the pre-slip state
    differs from the transient one (static-friction hand-over) the
    tangential outputs come from a second evaluation at the pre-slip state,
    the normal force (slip-sinkage) always from the transient slip, faded
    toward rest by :func:`normal_slip` (then the tangential outputs come from
    a second evaluation at the transient slip itself).
    """
    geom = sim._geom2
    mot = _tm.wheel_motion(v_contact=v_c, omega=spin, radius=sim._rs,
                           speed_epsilon=SLIP_SPEED_EPSILON)
    idx = sim._idx2
    b_eff = sim._skid_eff[idx]
    sz = sim._slip_z[idx]
    s_n = normal_slip(sim, v_c, spin)
    f = _tm.wheel_soil_forces(sinkage=z_eff, slip=s_n[idx], skid=b_eff,
                              soil=sim.soil, mean_normal_force=w_bar,
                              direction=sim._dir_eff[idx], gravity=sim._g,
                              sinkage_slip=sz, **geom)
    f = deep_sinkage(sim, f, z_eff, sz)
    ft = f
    if not sim._split and np.any(s_n != sim._slip_eff):
        # the tangential outputs keep the transient slip itself
        ft = _tm.wheel_soil_forces(sinkage=z_eff, slip=sim._slip_eff[idx], skid=b_eff,
                                   soil=sim.soil, mean_normal_force=w_bar,
                                   direction=sim._dir_eff[idx], gravity=sim._g,
                                   sinkage_slip=sz, **geom)
        ft = deep_sinkage(sim, ft, z_eff, sz)
    if sim._split:
        # the transient skid is stored in the frame of the transient travel
        # sense (commit_kernel); where the pre-slip sense has the other sign,
        # so has the skid in its travel frame
        b_t = np.where((sim._dir_t < 0.0) != (sim._dir_eff < 0.0), -sim._skid_eff,
                       sim._skid_eff)[idx]
        ft = _tm.wheel_soil_forces(sinkage=z_eff, slip=sim._slip_t[idx], skid=b_t,
                                   soil=sim.soil, mean_normal_force=w_bar,
                                   direction=sim._dir_t[idx], gravity=sim._g,
                                   sinkage_slip=sz, **geom)
        ft = deep_sinkage(sim, ft, z_eff, sz)
    return mot, f, ft


def normal_slip(sim, v_c, spin):
    """Slip (nw,) at which the loading curve (the normal force) is evaluated:
    the transient slip, where it brakes (``s < 0``) times the smoothstep
    ``S(u / u_b)`` of the speed scale at the step's start (``u = |(v_x, v_y,
    r w)|``, ``u_b = BRAKING_SLIP_FADE_SPEED`` = 0.08 m/s, inside the rest
    blend's 0.1 m/s).  A braking slip's effect on the loading curve
    (the angle of maximum stress moves back, the shear pulls the rim down)
    so fades toward rest where the paper's tangential forces do, as braking
    slip already leaves the sinkage exponent alone (``N = n0`` for ``s < 0``);
    above ``u_b``, and for driving slip, it is the transient slip
    (docs/engine.md, "Slow braking")."""
    rsp = sim._r * spin
    u = np.sqrt(v_c[:, 0] ** 2 + v_c[:, 1] ** 2 + rsp * rsp)
    s = sim._slip_eff
    return np.where(s < 0.0, smoothstep(u / _ek.BRAKING_SLIP_FADE_SPEED) * s, s)


def deep_sinkage(sim, f, z, slip):
    """Continue the forces past the model's largest sinkage ``z_c = r (1 - cos 60 deg)``
    (where ``wheel_soil_forces`` clamps): every output scaled by
    ``(z / z_c)^N (r - z_c) / (r - z)`` (``N = n0 + n1 |s|``; ``z`` capped at
    ``0.98 r``), so the support keeps rising with sinkage and a wheel cannot
    sink through the soil (docs/engine.md, "Deep sinkage")."""
    if not f.clamped.any():
        return f
    r = sim._r2
    zc = r * (1.0 - math.cos(_tm.DEFAULT_MAX_ENTRY_ANGLE))
    zz = np.minimum(np.maximum(z, zc), 0.98 * r)
    n_exp = sim.soil.n0 + sim.soil.n1 * np.abs(slip)
    k = np.where(f.clamped, (zz / zc) ** n_exp * (r - zc) / (r - zz), 1.0)
    return _Forces(normal=f.normal * k, drawbar_pull=f.drawbar_pull * k, side=f.side * k,
                   resistance_moment=f.resistance_moment * k,
                   overturning_moment=f.overturning_moment * k,
                   steering_moment=f.steering_moment * k, clamped=f.clamped, theta1=f.theta1)


def relax_sinkage_slip(sim, info) -> None:
    """Advance the sinkage slip (the slip that sets the sinkage exponent N):
    a first-order lag toward the instantaneous driving slip ``max(s, 0)``
    over a wheel travel of ``SINKAGE_SLIP_LENGTH`` contact-patch
    half-lengths (the speed scale ``u`` times ``dt``), and over travel only:
    at rest it holds, and a wheel slowing to rest, whose slip is a ratio of
    vanishing speeds, does not dig in at that slip (docs/engine.md,
    "Slip-sinkage")."""
    r = sim._r
    ze = np.clip(info['z_eff'], 0.0, r)
    length = SINKAGE_SLIP_LENGTH * np.maximum(np.sqrt(ze * (2.0 * r - ze)), 0.05 * r)
    k = np.exp(-(info['speed'] / length) * sim.dt)
    tgt = np.maximum(info['slip_inst'], 0.0)
    sim._slip_z = tgt + (sim._slip_z - tgt) * k


def preslip(sim, info) -> None:
    """Blend the transient slip/direction of the wheels held by static friction
    (blend weight ``w < 1``) toward the pre-slip ``s*`` with
    ``sign(T) lam F_DP(s*, +1) = T``, ``T`` the held tangential force (N):
    one clipped Newton step per engine step (finite-difference slope)."""
    w = info['wgt']
    held = (w < 1.0) & (info['z_eff'] > 0.0) & (info['fn'] > 0.0)
    if not held.any():
        return
    nw = sim.nw
    target = info['stick_raw'][:, 0]
    sgn = np.where(target >= 0.0, 1.0, -1.0)
    lam = info['lam']
    s0 = np.clip(sim._slip_t, -0.9, 0.9)
    ds = 1e-3
    z2 = np.concatenate([info['z_eff'], info['z_eff']])
    sl2 = np.concatenate([s0, s0 + ds])
    sk2 = np.concatenate([sim._skid_eff, sim._skid_eff])
    g2 = sim._geom2
    f = _tm.wheel_soil_forces(sinkage=z2, slip=sl2, skid=sk2, soil=sim.soil, gravity=sim._g,
                              sinkage_slip=np.concatenate([sim._slip_z, sim._slip_z]),
                              mean_normal_force=sim._w_bar,
                              direction=np.ones(2 * nw), **g2)
    dp0 = lam * f.drawbar_pull[:nw]
    slope = (lam * f.drawbar_pull[nw:] - dp0) / ds
    # Newton toward lam F_DP(s*) = |T| on the rising branch; past the peak of
    # F_DP(s) at this sinkage (slope <= 0) step back toward the peak
    step = np.where(slope > 1e-6, (np.abs(target) - dp0) / np.where(slope > 1e-6, slope, 1.0),
                    -0.05)
    s_star = np.clip(s0 + np.clip(step, -0.1, 0.1), -0.9, 0.9)
    # Only a pre-slip whose drawbar pull has the held force's sign represents
    # it.  Where the model's F_DP stays <= 0 at every slip (deep sinkage in
    # soft soil: compaction resistance exceeds the thrust), sign(T) F_DP(s*)
    # would point against T, i.e. push the wheel the way it slides (energy from
    # nowhere); such a wheel keeps its transient slip state instead.
    ok = dp0 + slope * (s_star - s0) > 0.0
    h = np.where(held & ok, 1.0 - w, 0.0)
    bad = held & ~ok
    slip_t = np.where(bad, sim._slip_eff, sim._slip_t)
    dir_t = np.where(bad, sim._dir_eff, sim._dir_t)
    sim._slip_t = h * s_star + (1.0 - h) * slip_t
    sim._dir_t = h * sgn + (1.0 - h) * dir_t
    sim._split = True


def applied_wrench(sim, info, v, v_new, dt) -> None:
    """Replace the step's reported wheel wrenches (``wc``, ``ww``, ``fdp``, ``fs``,
    ``fn``, ``mr`` in ``info``) by the ones the implicit step applied: the
    wrench at the start of the step plus its linearisation over the step,
    ``W + dW/du U (v_new - v) - dW/dz dt (z_e^T J_v) v_new`` (the terms
    ``-C dv - dt K v_new`` of the solve), so that what is recorded is what
    moved the rover.  For a wheel the unloading re-solve put on its elastic line
    (``info['rising']``) the sinkage term is that line's: the normal force
    changes by ``k_u dz - c_u (z_e^T J_v) (v_new - v)`` and the other components
    have no sinkage term, as in the re-solve."""
    r = sim._r
    wc = info['wc']
    W = np.empty_like(wc)
    W[:, :3] = wc[:, :3]
    W[:, 3] = wc[:, 3] + r * wc[:, 1]
    W[:, 4] = wc[:, 4] - r * wc[:, 0]
    W[:, 5] = wc[:, 5]
    dWc = info['dWc']
    du = np.einsum('iap,p->ia', info['U'], v_new - v)
    dz = -dt * (info['nJ'] @ v_new)
    dWz = dWc[:, :, 4].copy()
    for k in np.flatnonzero(info.get('rising', ())):
        dWz[k] = 0.0
        dWz[k, 2] = info['ku'][k]
        W[k, 2] -= info['cu'][k] * du[k, 2]
    W += np.einsum('ijc,ic->ij', dWc[:, :, :4], du) + dWz * dz[:, None]
    out = np.empty_like(wc)
    out[:, :3] = W[:, :3]
    out[:, 3] = W[:, 3] - r * W[:, 1]
    out[:, 4] = W[:, 4] + r * W[:, 0]
    out[:, 5] = W[:, 5]
    frame = info['con'].frame
    ww = np.empty_like(wc)
    ww[:, :3] = np.einsum('iab,ib->ia', frame, W[:, :3])
    ww[:, 3:] = np.einsum('iab,ib->ia', frame, W[:, 3:])
    info['wc'] = out
    info['ww'] = ww
    info['fdp'] = W[:, 0]
    info['fs'] = W[:, 1]
    info['fn'] = W[:, 2]
    info['mr'] = -W[:, 4]


def fail(sim, cause: str):
    raise SimulationError(sim._steps + 1, sim._time, cause)


def advance(sim, *, settling: bool = False, count: bool = True) -> None:
    m = sim.model
    st = sim._state
    dt = sim.dt
    motors_i = sim._motors.integral.copy()
    servo_ref = sim._servos.reference.copy()
    try:
        info, tau, bw, D, K = evaluate(sim, st, update=True)
        z = info['z']
        if (z >= sim._r).any():
            k = int(np.flatnonzero(z >= sim._r)[0])
            fail(sim, f'sinkage {z[k]:.4g} m of {m.wheels[k].name} reaches the wheel radius '
                       f'{sim._r[k]:.4g} m')
        ww = info['ww']
        if not math.isfinite(float(ww.sum()) + float(tau.sum())):
            fail(sim, 'non-finite wheel-soil wrench or actuator torque')
        nv = m.nv
        fgen = np.empty(nv)
        terms = getattr(sim._dynamics, '_terms', None) if sim._fast_terms else None
        if terms is not None:
            # one-pass dynamics: f = N + J^T N_ae - E assembled in the kernel
            H, E, J = terms.mass_matrix, terms.bias_forces, info['J']
            has_f = True
        else:
            try:
                H, f0 = sim._dynamics.mass_and_forces(tau, bw, ww)
            except (_dyn.DynamicsError, ValueError) as exc:
                fail(sim, f'dynamics failed: {exc}')
            fgen[:] = f0
            E, J = fgen, info['J']
            has_f = False
        # linearly implicit (semi-implicit) Euler with the soil's C and K and
        # the actuator/soil derivatives on the diagonal of the joint block
        v = st.phidot
        A = np.empty((nv, nv))
        Kt = np.empty((nv, nv))
        v_new = np.empty(nv)
        if _ek.implicit_kernel(H, sim._C, sim._Kg, E, tau, bw, ww, J, K, D, v, dt, has_f,
                               fgen, A, Kt, v_new):
            # singular or non-finite system: numpy's solver decides (as before)
            v_new = v + np.linalg.solve(A, dt * (fgen - dt * (Kt @ v)))
        # plastic soil, loading -> unloading within the step: a wheel evaluated
        # on the loading branch whose contact point now rises would keep the
        # (large, dynamic) loading force for the whole step and be ejected.
        # Re-solve with those wheels on the unloading line (stiffness kappa F / z,
        # its damping) instead of the loading-curve tangent, and again while a
        # re-solve makes another loading wheel rise (an active set that only
        # grows).  A single pass let a wheel kept on the soft loading tangent
        # rise through its whole elastic range in one step (a one-step F_N
        # dropout, stress seed 35).
        # The motor speed governor likewise: a torque-saturated motor whose wheel
        # the step would carry through the governor band goes on its line
        # (_engine_kernels.active_set_kernel).
        sc = sim._soilc
        nw = sim.nw
        rising, gov = np.zeros(nw, dtype=bool), np.zeros(nw, dtype=bool)
        ku, cu, tau_gov, d_gov = np.zeros(nw), np.zeros(nw), np.zeros(nw), np.zeros(nw)
        mot = sim._motors
        if _ek.active_set_kernel(A, Kt, fgen, v, dt, info['loading'], info['nJ'], info['Kw'],
                                 info['fn'], info['z_eff'], sc.wheel_mass, sc.kappa, sc.zeta,
                                 sim._wheel_dof, info['tau_w'], D[sim._wheel_dof],
                                 mot.max_speed, mot.max_torque, _act.SPEED_BAND, not settling,
                                 v_new, rising, ku, cu, gov, tau_gov, d_gov):
            fail(sim, 'singular unloading re-solve')
        if gov.any():
            # the torque the step applied: its governor form at the end-of-step speed
            wd = sim._wheel_dof
            info['tau_w'] = np.where(gov, tau_gov - d_gov * (v_new[wd] - v[wd]), info['tau_w'])
        info['rising'], info['ku'], info['cu'] = rising, ku, cu
        if settling:
            # torque the wheel motors must hold at rest: the one that zeroes the
            # wheels' generalized force (static balance of each wheel joint)
            sim._hold = info['tau_w'] - fgen[sim._wheel_dof]
        pos = np.empty(3)
        quat = np.empty(4)
        q = np.empty(m.nq)
        stats = np.empty(4)
        code = _ek.integrate_kernel(st.base_position, st.base_quaternion, st.q, v_new, dt,
                                    sim._wheel_dof, sim._wheel_speed_limit, pos, quat, q,
                                    stats)
        if code == 1:
            fail(sim, 'non-finite velocities')
        if code == 2:
            fail(sim, 'non-finite positions')
        sp, rate, kw, Rz = (float(x) for x in stats)
        if sp > _MAX_BASE_SPEED:
            fail(sim, f'base speed {sp:.4g} m/s exceeds {_MAX_BASE_SPEED} m/s')
        if rate > _MAX_BASE_RATE:
            fail(sim, f'base angular rate {rate:.4g} rad/s exceeds {_MAX_BASE_RATE} rad/s')
        if kw >= 0:
            k = int(kw)
            fail(sim, f'{m.wheels[k].name} spins at {abs(v_new[sim._wheel_dof[k]]):.4g} rad/s, '
                       f'far past its limit {sim._max_speed[k]:.4g} rad/s')
        if Rz < 0.0:
            fail(sim, 'base flipped (its z axis points below the horizon)')
    except SimulationError:
        sim._motors.integral = motors_i
        sim._servos.reference = servo_ref
        raise
    applied_wrench(sim, info, v, v_new, dt)
    # commit
    con = info['con']
    sc = sim._soilc
    sim._split = bool(_ek.commit_kernel(
        info['z'], info['z_eff'], info['fn_load'], info['v_c'], info['U'], v_new,
        info['released'], info['speed'], info['slip_inst'], info['skid_inst'],
        info['dir_inst'], sim._r, sim._prm, sc.z_max, sc.f_max, sc.anchor,
        sim._slip_eff, sim._skid_eff, sim._dir_eff, sim._slip_t, sim._dir_t,
        int(sim._split)))
    # pre-slip: while static friction holds a wheel, its transient slip state
    # tracks the slip at which the paper's drawbar pull carries the held force
    # (the soil under a held wheel is pre-sheared), so the hand-over to the
    # paper's forces is continuous (docs/engine.md)
    preslip(sim, info)
    relax_sinkage_slip(sim, info)
    sim._fn_prev = np.array(info['fn'])
    sim._w_bar = float(sim._fn_prev.sum()) / sim.nw
    st.base_position = pos
    st.base_quaternion = quat
    st.q = q
    st.base_linear_velocity = v_new[:3]
    st.base_angular_velocity = v_new[3:6]
    st.qdot = v_new[6:]
    sim._energy += float(np.sum(np.maximum(info['tau_w'] * info['w_rel'], 0.0))) * dt
    if count:
        sim._steps += 1
        sim._time = sim._steps * dt
    sim._last = info

def _quat_step(q: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """``exp(w dt / 2) * q`` renormalised (xyzw); scalar code, same as
    ``spatial.quat_integrate_world``."""
    wx, wy, wz = float(w[0]), float(w[1]), float(w[2])
    th = math.sqrt(wx * wx + wy * wy + wz * wz) * dt
    if th < 1e-12:
        a = 0.5 * dt
        dx, dy, dz, dw = a * wx, a * wy, a * wz, 1.0
    else:
        k = math.sin(0.5 * th) * dt / th
        dx, dy, dz, dw = k * wx, k * wy, k * wz, math.cos(0.5 * th)
    x, y, z, c = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    ox = dw * x + dx * c + dy * z - dz * y
    oy = dw * y - dx * z + dy * c + dz * x
    oz = dw * z + dx * y - dy * x + dz * c
    ow = dw * c - dx * x - dy * y - dz * z
    n = math.sqrt(ox * ox + oy * oy + oz * oz + ow * ow)
    return np.array([ox / n, oy / n, oz / n, ow / n])


