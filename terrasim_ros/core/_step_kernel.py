"""The engine step as one compiled call: ``n`` steps of ``Simulator`` without Python between them.

:func:`run_steps` advances one rover ``n`` steps of ``dt``; :func:`run_batch`
advances ``K`` rovers that share a model and a terrain (a range of
rollouts per call, GIL released, so ``core.batch`` runs ranges in parallel threads).  Each step is the reference step of
:mod:`terrasim_ros.core.step` (``advance``) preceded by the command stage of
``Simulator._step_once`` (body-twist limiter and mapping) and followed by its
overshoot check and the mobility monitor, in the same order of operations,
built from the same kernels (``_dynamics_terms_kernel.terms_kernel``,
``_contact_kernels.contacts_kernel``, ``_terramechanics_kernels``,
``_engine_kernels``); the small numpy stages of ``step.py``
(``deep_sinkage``, ``joint_stops``, ``applied_wrench``, ``preslip``,
``relax_sinkage_slip``) and of ``actuators.SteeringServos``,
``commands.TwistLimiter`` / ``twist_to_wheels`` and ``mobility`` are
written out here as scalar loops.

A step that any guard, kernel refusal or the overshoot check stops is *not*
committed: the call returns with the state as it was before that step and a
nonzero code (:data:`CODES`), and the caller (``core.compiled``) takes that
step through the Python reference path, which retries it in substeps or
raises the precise :class:`~terrasim_ros.core.step.SimulationError`.

State and argument layout: see ``core.compiled`` (which packs them).  Units SI.
"""
from __future__ import annotations

import math


from terrasim_ros.core._numba import HAVE_NUMBA, numba
from terrasim_ros.core._numba import jit as _jit
from terrasim_ros.core._numba import drop_stale_cache as _drop_stale_cache
from terrasim_ros.core import (_contact_kernels, _dynamics_kernels, _dynamics_terms_kernel,
                               _engine_kernels, _implicit_kernels, _step_layout,
                               _terramechanics_kernels)

# the step inlines the kernels of these modules: a change to them must recompile it
_drop_stale_cache(__file__, [m.__file__ for m in (
    _contact_kernels, _dynamics_kernels, _dynamics_terms_kernel, _engine_kernels,
    _implicit_kernels, _step_layout, _terramechanics_kernels)])
from terrasim_ros.core._contact_kernels import contacts_kernel
from terrasim_ros.core._dynamics_terms_kernel import terms_into
from terrasim_ros.core._engine_kernels import (BRAKING_SLIP_FADE_SPEED, commit_kernel,
                                               contact_motion_kernel,
                                               implicit_into, integrate_kernel, motor_kernel,
                                               soil_terms_into, active_set_into)
from terrasim_ros.core._step_layout import buffer_views, state_views, unpack, workspace
from terrasim_ros.core._terramechanics_kernels import forces_kernel, motion_kernel

__all__ = ['HAVE_NUMBA', 'CODES', 'run_steps', 'run_batch', 'KC']

#: Return codes of a step that was not committed (0 = all ``n`` steps done).
CODES = {1: 'contact kernel refused the input', 2: 'force kernel refused the input',
         3: 'sinkage reaches the wheel radius', 4: 'non-finite wrench or torque',
         5: 'singular implicit system', 6: 'non-finite velocities', 7: 'non-finite positions',
         8: 'base speed guard', 9: 'base rate guard', 10: 'wheel spin guard',
         11: 'base flipped', 12: 'wheel overshoot', 13: 'singular unloading re-solve'}

#: Layout of the step-constant vector ``kc``.
KC = ('slip_speed_epsilon', 'sinkage_slip_length', 'rest_time', 'stop_stiffness',
      'stop_damping', 'max_base_speed', 'max_base_rate', 'speed_band', 'cos_max_entry',
      'beta_max', 'gravity', 'motor_dt', 'servo_dt', 'limiter_dt', 'mobility_dt', 'dz',
      'settle_brake')


@_jit
def _limiter_step(value, rate, target, vmax, acc, dec, jerk, dt, v_out, r_out):
    """commands.TwistLimiter.step on the two axes: new value and rate."""
    for a in range(2):
        v = value[a]
        ac = rate[a]
        tgt = target[a]
        err = tgt - v
        if err == 0.0:
            v_out[a] = tgt
            r_out[a] = 0.0
            continue
        amax = dec[a] if v * err < 0.0 else acc[a]
        a_lim = min(amax, math.sqrt(2.0 * jerk[a] * abs(err)))
        x = min(max(err / dt, -a_lim), a_lim)
        a_new = min(max(x, ac - jerk[a] * dt), ac + jerk[a] * dt)
        v_new = v + a_new * dt
        if (tgt - v_new) * err <= 0.0:
            v_out[a] = tgt
            r_out[a] = 0.0
        else:
            v_out[a] = v_new
            r_out[a] = a_new


@_jit
def _twist_to_wheels(vx, wz, heading, wheel_xy, rs, explicit, steer_xy, wheel_steer, steer_sign,
                     speeds, angles, ang):
    """commands.twist_to_wheels with ``heading_twist=heading`` (speeds (nw,), angles (ns,))."""
    nw = wheel_xy.shape[0]
    ns = steer_xy.shape[0]
    for k in range(nw):
        speeds[k] = (vx - wz * wheel_xy[k, 1]) / rs[k]
    for j in range(ns):
        angles[j] = 0.0
    if explicit and ns:
        hvx = heading[0]
        hwz = heading[1]
        for j in range(ns):
            a = math.atan2(hwz * steer_xy[j, 0], hvx - hwz * steer_xy[j, 1])
            if abs(a) > 0.5 * math.pi:
                a = a - math.copysign(math.pi, a)
            ang[j] = a
            angles[j] = a * steer_sign[j]
        for k in range(nw):
            j = wheel_steer[k]
            if j >= 0:
                hx = vx - wz * wheel_xy[k, 1]
                hy = wz * wheel_xy[k, 0]
                speeds[k] = (hx * math.cos(ang[j]) + hy * math.sin(ang[j])) / rs[k]


@_jit
def _forces(z2, slip, skid, direction, sink_slip, g2, sp, wbar, kc, TM, out, clamped, deep, wb):
    """The paper's forces on 2 nw rows (nominal and perturbed sinkage), continued past
    the model's largest sinkage (step.deep_sinkage) when ``deep``; 0 or 1 (refused).
    ``wb`` (1,): scratch."""
    n = z2.shape[0]
    act = TM[4]
    wb[0] = wbar
    if forces_kernel(z2, slip, skid, g2[0], g2[1], g2[2], g2[3], g2[4], sp, 1, wb, direction,
                     act, sink_slip, kc[10], kc[8], kc[9], TM[0], TM[1], TM[2], TM[3], out,
                     clamped):
        return 1
    if deep:
        any_c = False
        for i in range(n):
            if clamped[i]:
                any_c = True
        if any_c:
            r = g2[0]
            n0 = sp[2]
            n1 = sp[3]
            for i in range(n):
                if clamped[i]:
                    zc = r[i] * (1.0 - kc[8])
                    zz = min(max(z2[i], zc), 0.98 * r[i])
                    k = (zz / zc) ** (n0 + n1 * abs(sink_slip[i])) * (r[i] - zc) / (r[i] - zz)
                    for row in range(6):
                        out[row, i] = out[row, i] * k
    return 0


@_jit
def step_once(mc, tc, gc, mot, srv, lim, cm, kc, ix, fx, prm, sp,
              pos, quat, q, v, integral, sref, zmax, fmax, anchor, slip_eff, skid_eff, dir_eff,
              slip_t, dir_t, slip_z, sc, cmd_w, cmd_s, lstate, f_ext, last_vec, last_v3,
              last_frame, last_inside, last_w, last_f, C_out, ws):
    """One step (see the module docstring).  Returns 0 (committed) or a code of
    :data:`CODES` (nothing changed).  ``ws``: the scratch arrays of
    :func:`workspace` (allocated once per run, not per step).

    ``sc`` (10,): split (0/1), w_bar (N), energy (J), stall, slide, mobility code,
    twist mode (0/1), raw steering (0/1), settling (0/1: the set-down's braked
    step of ``step.advance(settling=True)``: no command stage, overshoot check or
    mobility; the holding torques go to ``last_f[10]``), unused.  ``lstate`` (8,): limiter value (2),
    rate (2), target (2), heading (2).  ``last_*``: the step's contact and force
    fields for the snapshot (see ``core.compiled``; ``last_inside`` as 0.0/1.0)."""
    parent, jtype, orot, opos, axis, mass, com, inertia, G, wl, par, mount, wjf, grav = mc
    flat, nx, ny, grid = tc
    r, width, rs, g2, hl, hw, mw, TM = gc
    kp, ki, max_torque, max_speed, i_max = mot
    s_lo, s_hi, s_rate, s_kp, s_kd, s_tmax = srv
    vmax, acc, dec, jerk = lim
    wheel_xy, steer_xy, wheel_steer, steer_sign, explicit = cm
    wheel_red, steer_red, wheel_dof, steer_dof, stop_idx = ix
    speed_limit, stop_lo, stop_hi = fx
    nw = r.shape[0]
    ns = steer_red.shape[0]
    nq = q.shape[0]
    nv = nq + 6
    dt = prm[0]
    (cw, cs, lv, lr, hd, angs, tmp), (v0, w0, qd, tws, hdg, vec, v3, frame, inside, z, v_c, spin,
                                      axles, z2, mo) = ws[0], ws[1]
    s2, b2, d2, ss2, f, cl, ftw, cl2, wb, zz2, fp, clp = ws[2]
    (wc, ww, parts, aux, flags, stick, U, C, Kg, nJ, Kw, dWc, W6, dW, dWr, bz, gw, dwu,
     Ms) = ws[3]
    w_rel, integ, tau_w, damp_w, tau, tau_s, stiff_s, damp_s, ref, bw, D, K = ws[4]
    (fgen, A, Kt, v_new, Mi, rhs_i, dv_i, rising, A2, K2, rhs, dv, pos_n, quat_n, q_n, stats, Wr,
     du, held, ku_a, cu_a, gov, tau_gov, d_gov) = ws[5]
    # ---- command stage (Simulator._step_once: limiter, twist mapping)
    for k in range(nw):
        cw[k] = cmd_w[k]
    for j in range(ns):
        cs[j] = cmd_s[j]
    hd[0] = lstate[6]
    hd[1] = lstate[7]
    settling = sc[8] != 0.0
    twist = sc[6] != 0.0 and not settling
    if twist:
        _limiter_step(lstate[0:2], lstate[2:4], lstate[4:6], vmax, acc, dec, jerk, kc[13], lv, lr)
        if lstate[4] != 0.0 or lstate[5] != 0.0:
            hd[0] = lstate[4]
            hd[1] = lstate[5]
        elif lv[0] != 0.0 or lv[1] != 0.0:
            hd[0] = lv[0]
            hd[1] = lv[1]
        _twist_to_wheels(lv[0], lv[1], hd, wheel_xy, rs, explicit, steer_xy, wheel_steer,
                         steer_sign, cw, angs, tmp)
        if sc[7] == 0.0:
            for j in range(ns):
                cs[j] = angs[j]
    # ---- evaluate (step.evaluate)
    for a in range(3):
        v0[a] = v[a]
        w0[a] = v[3 + a]
    for p in range(nq):
        qd[p] = v[6 + p]
    (R, P, Z, W, V, COM, H, E, J, wrot, wc_, wv, wo, spin_) = terms_into(
        parent, jtype, orot, opos, axis, mass, com, inertia, G, wl, par, mount, wjf,
        pos, quat, q, v0, w0, qd, grav, tws)
    for i in range(nw):
        for a in range(3):
            hdg[i, a] = wrot[i, a, 0]
    if contacts_kernel(flat, nx, ny, grid, wc_, hdg, r, hl, hw, vec, v3, frame, inside):
        return 1
    for i in range(nw):
        z[i] = vec[0, i]
    contact_motion_kernel(wv, wo, wrot, frame, z, zmax, kc[15], v_c, spin, axles, z2)
    if motion_kernel(v_c, spin, rs, kc[0], mo):
        return 2
    split = sc[0] != 0.0
    w_bar = sc[1]
    # the normal force at the transient slip, a braking one faded by the
    # rest-blend weight at the step's start (step.normal_slip); the tangential
    # outputs at the transient slip itself (a second evaluation where the two
    # differ)
    faded = False
    for i in range(2 * nw):
        k = i % nw
        se = slip_eff[k]
        if se < 0.0:
            rsp = r[k] * spin[k]
            u = math.sqrt(v_c[k, 0] * v_c[k, 0] + v_c[k, 1] * v_c[k, 1] + rsp * rsp)
            t = min(max(u / BRAKING_SLIP_FADE_SPEED, 0.0), 1.0)
            s2[i] = t * t * (3.0 - 2.0 * t) * se
            if s2[i] != se:
                faded = True
        else:
            s2[i] = se
        b2[i] = skid_eff[k]
        d2[i] = dir_eff[k]
        ss2[i] = slip_z[k]
    if _forces(z2, s2, b2, d2, ss2, g2, sp, w_bar, kc, TM, f, cl, True, wb):
        return 2
    ft = f
    if faded and not split:
        for i in range(2 * nw):
            s2[i] = slip_eff[i % nw]
        ft = ftw
        if _forces(z2, s2, b2, d2, ss2, g2, sp, w_bar, kc, TM, ft, cl2, True, wb):
            return 2
    if split:
        for i in range(2 * nw):
            k = i % nw
            s2[i] = slip_t[k]
            d2[i] = dir_t[k]
            # the transient skid is stored in the frame of the transient travel
            # sense: a pre-slip sense of the other sign has it mirrored
            b2[i] = -skid_eff[k] if (dir_t[k] < 0.0) != (dir_eff[k] < 0.0) else skid_eff[k]
        ft = ftw
        if _forces(z2, s2, b2, d2, ss2, g2, sp, w_bar, kc, TM, ft, cl2, True, wb):
            return 2
    soil_terms_into(v_c, spin, z, frame, J, axles, f[0], ft[1], ft[3], ft[2], ft[5], ft[4],
                    f[6], zmax, fmax, anchor, last_f[0], r, width, mw, prm, wc, ww, parts,
                    aux, flags, stick, U, C, Kg, nJ, Kw, dWc, W6, dW, dWr, bz, gw, dwu, Ms)
    # actuators
    for k in range(nw):
        w_rel[k] = qd[wheel_red[k]]
        integ[k] = integral[k]
    motor_kernel(cw, w_rel, kp, ki, max_torque, max_speed, i_max, integ, kc[11], True, kc[7],
                 tau_w, damp_w)
    for p in range(nq):
        tau[p] = 0.0
    for k in range(nw):
        tau[wheel_red[k]] = tau_w[k]
    sdt = kc[12]
    for j in range(ns):
        target = min(max(cs[j], s_lo[j]), s_hi[j])
        st = min(max(target - sref[j], -s_rate[j] * sdt), s_rate[j] * sdt)
        rf = sref[j] + st
        ref[j] = rf
        u = s_kp[j] * (rf - q[steer_red[j]]) + s_kd[j] * (st / sdt - qd[steer_red[j]])
        t = min(max(u, -s_tmax[j]), s_tmax[j])
        tau_s[j] = t
        stiff_s[j] = s_kp[j] if u == t else 0.0
        damp_s[j] = s_kd[j] if u == t else 0.0
        tau[steer_red[j]] = t
    for a in range(6):
        bw[a] = 0.0
    if f_ext[0] != 0.0 or f_ext[1] != 0.0 or f_ext[2] != 0.0:
        l0 = COM[0, 0] - pos[0]
        l1 = COM[0, 1] - pos[1]
        l2 = COM[0, 2] - pos[2]
        bw[0] = f_ext[0]
        bw[1] = f_ext[1]
        bw[2] = f_ext[2]
        bw[3] = l1 * f_ext[2] - l2 * f_ext[1]
        bw[4] = l2 * f_ext[0] - l0 * f_ext[2]
        bw[5] = l0 * f_ext[1] - l1 * f_ext[0]
    for p in range(nv):
        D[p] = 0.0
        K[p] = 0.0
    for k in range(nw):
        D[wheel_dof[k]] = damp_w[k] + kc[16] if settling else damp_w[k]
    for j in range(ns):
        D[steer_dof[j]] = damp_s[j]
        K[steer_dof[j]] = stiff_s[j]
    for m in range(stop_idx.shape[0]):
        c = stop_idx[m]
        pen = max(q[c] - stop_hi[m], 0.0) + min(q[c] - stop_lo[m], 0.0)
        if pen != 0.0:
            tau[c] += -kc[3] * pen - kc[4] * qd[c]
            K[6 + c] += kc[3]
            D[6 + c] += kc[4]
    # guards (step.advance)
    for i in range(nw):
        if z[i] >= r[i]:
            return 3
    s = 0.0
    for i in range(nw):
        for a in range(6):
            s += ww[i, a]
    for p in range(nq):
        s += tau[p]
    if not math.isfinite(s):
        return 4
    if implicit_into(H, C, Kg, E, tau, bw, ww, J, K, D, v, dt, True, fgen, A, Kt, v_new, Mi,
                     rhs_i, dv_i):
        return 5
    # plastic soil, loading -> unloading within the step (step.advance)
    z_eff = z2[:nw]
    # and the motor speed governor (active_set_kernel)
    if active_set_into(A, Kt, fgen, v, dt, flags[0], nJ, Kw, parts[2], z_eff, mw, prm[1],
                       prm[2], wheel_dof, tau_w, damp_w, max_speed, max_torque, kc[7],
                       not settling, v_new, rising, ku_a, cu_a, gov, tau_gov, d_gov, A2, K2, rhs,
                       dv):
        return 13
    for k in range(nw):
        if gov[k]:      # the torque applied: the governor form at the end-of-step speed
            tau_w[k] = tau_gov[k] - d_gov[k] * (v_new[wheel_dof[k]] - v[wheel_dof[k]])
    code = integrate_kernel(pos, quat, q, v_new, dt, wheel_dof, speed_limit, pos_n, quat_n, q_n,
                            stats)
    if code == 1:
        return 6
    if code == 2:
        return 7
    if stats[0] > kc[5]:
        return 8
    if stats[1] > kc[6]:
        return 9
    if stats[2] >= 0:
        return 10
    if stats[3] < 0.0:
        return 11
    # overshoot (Simulator._overshoot): a wheel jumping past its limit in one step
    for k in range(nw if not settling else 0):
        w1 = v_new[wheel_dof[k]]
        if abs(w1) > 1.1 * max_speed[k] + 0.1 and abs(w1 - w_rel[k]) > 0.5 * max_speed[k]:
            return 12
    # ---- the step is good: applied wrench (step.applied_wrench)
    for i in range(nw):
        rr = r[i]
        Wr[i, 0] = wc[i, 0]
        Wr[i, 1] = wc[i, 1]
        Wr[i, 2] = wc[i, 2]
        Wr[i, 3] = wc[i, 3] + rr * wc[i, 1]
        Wr[i, 4] = wc[i, 4] - rr * wc[i, 0]
        Wr[i, 5] = wc[i, 5]
        for a in range(4):
            s = 0.0
            for p in range(nv):
                s += U[i, a, p] * (v_new[p] - v[p])
            du[a] = s
        s = 0.0
        for p in range(nv):
            s += nJ[i, p] * v_new[p]
        dz = -dt * s
        for j in range(6):
            t = dWc[i, j, 0] * du[0] + dWc[i, j, 1] * du[1] + dWc[i, j, 2] * du[2] \
                + dWc[i, j, 3] * du[3]
            if rising[i]:
                # on its elastic line in the re-solve (step.applied_wrench)
                if j == 2:
                    t += ku_a[i] * dz - cu_a[i] * du[2]
            else:
                t += dWc[i, j, 4] * dz
            Wr[i, j] += t
    # snapshot fields of this step (before the commit changes the slip states)
    for i in range(nw):
        for a in range(4):
            last_vec[a, i] = vec[a, i]
            for b in range(3):
                last_v3[a, i, b] = v3[a, i, b]
        for a in range(3):
            for b in range(3):
                last_frame[i, a, b] = frame[i, a, b]
        last_inside[i] = 1.0 if inside[i] else 0.0
        rr = r[i]
        last_w[0, i, 0] = Wr[i, 0]
        last_w[0, i, 1] = Wr[i, 1]
        last_w[0, i, 2] = Wr[i, 2]
        last_w[0, i, 3] = Wr[i, 3] - rr * Wr[i, 1]
        last_w[0, i, 4] = Wr[i, 4] + rr * Wr[i, 0]
        last_w[0, i, 5] = Wr[i, 5]
        for a in range(3):
            last_w[1, i, a] = frame[i, a, 0] * Wr[i, 0] + frame[i, a, 1] * Wr[i, 1] \
                + frame[i, a, 2] * Wr[i, 2]
            last_w[1, i, 3 + a] = frame[i, a, 0] * Wr[i, 3] + frame[i, a, 1] * Wr[i, 4] \
                + frame[i, a, 2] * Wr[i, 5]
        last_f[1, i] = Wr[i, 0]           # F_DP
        last_f[2, i] = Wr[i, 1]           # F_S
        last_f[3, i] = -Wr[i, 4]          # M_R
        last_f[4, i] = slip_eff[i]
        last_f[5, i] = skid_eff[i]
        last_f[6, i] = tau_w[i]
        last_f[7, i] = z_eff[i]
        last_f[8, i] = w_rel[i]
        if settling:
            # torque the wheel motors must hold at rest (step.advance, settling)
            last_f[10, i] = tau_w[i] - fgen[wheel_dof[i]]
    for j in range(ns):
        last_f[9, j] = tau_s[j]
    for p in range(nv):
        for qq in range(nv):
            C_out[p, qq] = C[p, qq]
    # ---- commit (step.advance)
    sp_new = commit_kernel(z, z_eff, f[0, :nw], v_c, U, v_new, flags[1], aux[2], mo[0], mo[1],
                           mo[2], r, prm, zmax, fmax, anchor, slip_eff, skid_eff, dir_eff, slip_t,
                           dir_t, 1 if split else 0)
    split = sp_new != 0
    # pre-slip (step.preslip), with the applied normal forces
    anyh = False
    for i in range(nw):
        held[i] = aux[1, i] < 1.0 and z_eff[i] > 0.0 and Wr[i, 2] > 0.0
        if held[i]:
            anyh = True
    if anyh:
        ds = 1e-3
        for i in range(2 * nw):
            k = i % nw
            zz2[i] = z_eff[k]
            s0 = min(max(slip_t[k], -0.9), 0.9)
            s2[i] = s0 if i < nw else s0 + ds
            b2[i] = skid_eff[k]
            d2[i] = 1.0
            ss2[i] = slip_z[k]
        if _forces(zz2, s2, b2, d2, ss2, g2, sp, w_bar, kc, TM, fp, clp, False, wb) == 0:
            for i in range(nw):
                lam = aux[0, i]
                w = aux[1, i]
                target = stick[i, 0]
                sgn = 1.0 if target >= 0.0 else -1.0
                s0 = min(max(slip_t[i], -0.9), 0.9)
                dp0 = lam * fp[1, i]
                slope = (lam * fp[1, nw + i] - dp0) / ds
                if slope > 1e-6:
                    stp = (abs(target) - dp0) / slope
                else:
                    stp = -0.05
                s_star = min(max(s0 + min(max(stp, -0.1), 0.1), -0.9), 0.9)
                ok = dp0 + slope * (s_star - s0) > 0.0
                h = 1.0 - w if (held[i] and ok) else 0.0
                st_i = slip_t[i]
                dt_i = dir_t[i]
                if held[i] and not ok:
                    st_i = slip_eff[i]
                    dt_i = dir_eff[i]
                slip_t[i] = h * s_star + (1.0 - h) * st_i
                dir_t[i] = h * sgn + (1.0 - h) * dt_i
            split = True
    # sinkage slip (step.relax_sinkage_slip)
    for i in range(nw):
        rr = r[i]
        ze = min(max(z_eff[i], 0.0), rr)
        length = kc[1] * max(math.sqrt(ze * (2.0 * rr - ze)), 0.05 * rr)
        k = math.exp(-(aux[2, i] / length) * dt)
        tg = max(mo[0, i], 0.0)
        slip_z[i] = tg + (slip_z[i] - tg) * k
    # normal forces, state, energy
    for i in range(nw):
        last_f[0, i] = Wr[i, 2]
    s = 0.0
    for i in range(1, nw):
        s += last_f[0, i]
    sc[1] = (last_f[0, 0] + s) / nw
    sc[0] = 1.0 if split else 0.0
    for a in range(3):
        pos[a] = pos_n[a]
    for a in range(4):
        quat[a] = quat_n[a]
    for p in range(nq):
        q[p] = q_n[p]
    for p in range(nv):
        v[p] = v_new[p]
    e = max(tau_w[0] * w_rel[0], 0.0)
    s = 0.0
    for k in range(1, nw):
        s += max(tau_w[k] * w_rel[k], 0.0)
    sc[2] += (e + s) * dt
    for k in range(nw):
        integral[k] = integ[k]
        cmd_w[k] = cw[k]
    for j in range(ns):
        sref[j] = ref[j]
        cmd_s[j] = cs[j]
    if twist:
        lstate[0] = lv[0]
        lstate[1] = lv[1]
        lstate[2] = lr[0]
        lstate[3] = lr[1]
        lstate[6] = hd[0]
        lstate[7] = hd[1]
    if settling:
        return 0
    # mobility (Simulator._update_mobility, mobility.MobilityMonitor.update)
    mdt = kc[14]
    a1 = 1.0 - math.exp(-mdt / 1.0)
    a2 = 1.0 - math.exp(-mdt / 0.5)
    c0 = abs(cmd_w[0]) * rs[0]
    s = 0.0
    for k in range(1, nw):
        s += abs(cmd_w[k]) * rs[k]
    crim = (c0 + s) / nw
    c0 = abs(v[wheel_dof[0]]) * rs[0]
    s = 0.0
    for k in range(1, nw):
        s += abs(v[wheel_dof[k]]) * rs[k]
    rim = (c0 + s) / nw
    body = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    upz = 1 - 2 * (quat[0] * quat[0] + quat[1] * quat[1])
    stalled = crim > 0.02 and body < 0.1 * max(rim, 0.02)
    sliding = crim < 0.01 and rim < 0.01 and body > 0.02
    sc[3] += a1 * ((1.0 if stalled else 0.0) - sc[3])
    sc[4] += a2 * ((1.0 if sliding else 0.0) - sc[4])
    if upz < 0.5:
        sc[5] = 3.0
    elif sc[3] > 0.8:
        sc[5] = 1.0
    elif sc[4] > 0.8:
        sc[5] = 2.0
    else:
        sc[5] = 0.0
    return 0


@_jit
def _views(df, di, hts, S, B):
    """Everything ``step_once`` takes but the step and soil parameters and the
    workspace, from the flat arguments."""
    nw = di[0]
    ns = di[1]
    nq = di[2]
    nv = di[3]
    return unpack(df, di, hts), state_views(S, nw, ns, nq, nv), buffer_views(B, nw, ns, nv)


@_jit
def _ws(mc, di, wf, wb):
    return workspace(wf, wb, mc[0].shape[0], mc[8].shape[0], di[2], di[0], di[1])[0]


def run_steps(n, df, di, hts, prm, sp, S, B, wf, wb):
    """Up to ``n`` steps of the rover packed in the flat arrays (``core._step_layout``:
    description ``df``/``di`` and terrain heights ``hts``, state ``S``, last-step
    buffer ``B``; ``prm``, ``sp`` the step and soil parameters; ``wf``, ``wb`` the
    workspace, ``_step_layout.workspace``).  Returns ``(code, done)``: 0 or the code of the step that stopped the run (not committed), and
    the steps committed."""
    (mc, tc, gc, mot, srv, lim, cm, kc, ix, fx), st, bf = _views(df, di, hts, S, B)
    (pos, quat, q, v, integral, sref, zmax, fmax, anchor, slip_eff, skid_eff, dir_eff, slip_t,
     dir_t, slip_z, sc, cmd_w, cmd_s, lstate, f_ext) = st
    last_vec, last_v3, last_frame, last_inside, last_w, last_f, C_out = bf
    ws = _ws(mc, di, wf, wb)
    for k in range(n):
        code = step_once(mc, tc, gc, mot, srv, lim, cm, kc, ix, fx, prm, sp,
                         pos, quat, q, v, integral, sref, zmax, fmax, anchor, slip_eff, skid_eff,
                         dir_eff, slip_t, dir_t, slip_z, sc, cmd_w, cmd_s, lstate, f_ext,
                         last_vec, last_v3, last_frame, last_inside, last_w, last_f, C_out, ws)
        if code:
            return code, k
    return 0, n


@_jit
def settle_steps(n_max, n_min, keep, df, di, hts, prm, sp, S, B, wf, wb):
    """The set-down's settling loop (setdown.set_down): up to ``n_max`` steps with
    the wheels braked (``sc[8]`` = 1), each followed by zeroed slip states and
    velocities damped by ``keep``; stops once, from step ``n_min`` on, every
    velocity is below 1e-4.  Arguments as :func:`run_steps`.  Returns ``(code,
    done, converged)``: 0 or the code of the step that was not committed, the
    steps committed, 1 if it converged (else 0)."""
    (mc, tc, gc, mot, srv, lim, cm, kc, ix, fx), st, bf = _views(df, di, hts, S, B)
    (pos, quat, q, v, integral, sref, zmax, fmax, anchor, slip_eff, skid_eff, dir_eff, slip_t,
     dir_t, slip_z, sc, cmd_w, cmd_s, lstate, f_ext) = st
    last_vec, last_v3, last_frame, last_inside, last_w, last_f, C_out = bf
    ws = _ws(mc, di, wf, wb)
    for i in range(n_max):
        code = step_once(mc, tc, gc, mot, srv, lim, cm, kc, ix, fx, prm, sp,
                         pos, quat, q, v, integral, sref, zmax, fmax, anchor, slip_eff, skid_eff,
                         dir_eff, slip_t, dir_t, slip_z, sc, cmd_w, cmd_s, lstate, f_ext,
                         last_vec, last_v3, last_frame, last_inside, last_w, last_f, C_out, ws)
        if code:
            return code, i, 0
        for k in range(slip_eff.shape[0]):
            slip_eff[k] = 0.0
            slip_z[k] = 0.0
            skid_eff[k] = 0.0
        m = 0.0
        for p in range(v.shape[0]):
            v[p] *= keep
            m = max(m, abs(v[p]))
        if i >= n_min and m < 1e-4:
            return 0, i + 1, 1
    return 0, n_max, 0


if HAVE_NUMBA:
    # a whole run of steps: release the GIL, so other Python threads (a node's
    # executor, parallel rollouts) run while one rover steps
    try:
        run_steps = numba.njit(cache=True, nogil=True)(run_steps)
    except RuntimeError:     # no cache locator (read-only install and home)
        run_steps = numba.njit(cache=False, nogil=True)(run_steps)


def _batch(k0, k1, n, stride, df, di, hts, prm, sp, S, B, sched_t, sched_c, sched_i, t0, done,
           codes, rec_pos, rec_quat, rec_v, rec_q, rec_mob, wf, wb):
    """Rollouts ``k0 <= k < k1`` of up to ``n`` steps each (compiled with the GIL
    released: ``core.batch`` runs disjoint ranges in parallel threads, each with
    its own workspace ``wf``, ``wb``).

    ``df``, ``di``, ``hts``: the shared description (``core._step_layout``); ``prm``,
    ``sp``, ``S``, ``B`` and every argument from ``t0`` on have the rollout as
    their first axis, and so have ``sched_*``: rollout k's command schedule
    is ``sched_c[k, m]`` = (vx, wz) from time ``sched_t[k, m]`` (s) on
    (``+inf`` pads), ``sched_i[k]`` the next entry to apply, ``t0[k]`` its
    time at the start.  Every ``stride`` steps the state is recorded into
    ``rec_*[k, j]``.  ``codes[k]``: 0 or the code of the step that stopped
    rollout k (``done[k]`` steps committed)."""
    mc, tc, gc, mot, srv, lim, cm, kc, ix, fx = unpack(df, di, hts)
    nw = di[0]
    ns = di[1]
    nq = di[2]
    nv = di[3]
    ws = _ws(mc, di, wf, wb)
    vmax = lim[0]
    for k in range(k0, k1):
        (pos, quat, q, v, integral, sref, zmax, fmax, anchor, slip_eff, skid_eff, dir_eff, slip_t,
         dir_t, slip_z, sc, cmd_w, cmd_s, lstate, f_ext) = state_views(S[k], nw, ns, nq, nv)
        last_vec, last_v3, last_frame, last_inside, last_w, last_f, C_out = \
            buffer_views(B[k], nw, ns, nv)
        prm_k = prm[k]
        sp_k = sp[k]
        dt = prm_k[0]
        done[k] = 0
        codes[k] = 0
        for s in range(n):
            t = t0[k] + s * dt
            m = sched_i[k]
            m0 = m
            keep4 = lstate[4]
            keep5 = lstate[5]
            keep6 = lstate[6]
            keep7 = lstate[7]
            while m < sched_t.shape[1] and sched_t[k, m] <= t + 1e-9:
                # set_body_twist (twist mode): new target, wheels follow the ramp's value
                vx = min(max(sched_c[k, m, 0], -vmax[0]), vmax[0])
                wz = min(max(sched_c[k, m, 1], -vmax[1]), vmax[1])
                lstate[4] = vx
                lstate[5] = wz
                # Simulator._apply_twist(limiter.value): the steering heading
                if vx != 0.0 or wz != 0.0:
                    lstate[6] = vx
                    lstate[7] = wz
                elif lstate[0] != 0.0 or lstate[1] != 0.0:
                    lstate[6] = lstate[0]
                    lstate[7] = lstate[1]
                m += 1
            sched_i[k] = m
            code = step_once(mc, tc, gc, mot, srv, lim, cm, kc, ix, fx, prm_k, sp_k,
                             pos, quat, q, v, integral, sref, zmax, fmax, anchor, slip_eff,
                             skid_eff, dir_eff, slip_t, dir_t, slip_z, sc, cmd_w, cmd_s, lstate,
                             f_ext, last_vec, last_v3, last_frame, last_inside, last_w, last_f,
                             C_out, ws)
            if code:
                # not committed: this step's schedule entries are applied again by the caller
                codes[k] = code
                sched_i[k] = m0
                lstate[4] = keep4
                lstate[5] = keep5
                lstate[6] = keep6
                lstate[7] = keep7
                break
            done[k] = s + 1
            if (s + 1) % stride == 0:
                j = (s + 1) // stride - 1
                if j < rec_pos.shape[1]:
                    for a in range(3):
                        rec_pos[k, j, a] = pos[a]
                    for a in range(4):
                        rec_quat[k, j, a] = quat[a]
                    for a in range(nv):
                        rec_v[k, j, a] = v[a]
                    for a in range(nq):
                        rec_q[k, j, a] = q[a]
                    rec_mob[k, j] = sc[5]
    return 0


if HAVE_NUMBA:
    try:
        run_batch = numba.njit(cache=True, nogil=True)(_batch)
    except RuntimeError:     # no cache locator (read-only install and home)
        run_batch = numba.njit(cache=False, nogil=True)(_batch)
else:   # pragma: no cover
    run_batch = _batch
