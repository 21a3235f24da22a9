"""Compiled kernels of the engine's per-step glue (``engine.Simulator``).

Scalar loops over wheels doing what the engine's numpy code did (plastic
normal force, static friction and rest blend, Eq. 30 wrenches, the
finite-difference wrench Jacobians, the generalized soil damping ``C`` and
stiffness ``K`` of the implicit step; after the solve: the soil memory, the
static-friction anchors and the transient slip; the wheel motors), with the
same operation order where it is elementwise.  The implicit solve, the
active-set re-solve of the one-sided laws and the integration are in
:mod:`terrasim_ros.core._implicit_kernels` (re-exported here).  Compiled with numba (``cache=True``)
lazily on the first call when numba is installed; plain Python
otherwise (``<kernel>.py_func`` is the uncompiled function when numba is
present; test/test_engine_kernels.py compares the two).

The soil-contact laws are documented in :mod:`terrasim_ros.core.soilcontact`
and docs/engine.md; the formulas here are those.
"""
from __future__ import annotations

import math

import numpy as np

from terrasim_ros.core import _implicit_kernels
from terrasim_ros.core._numba import HAVE_NUMBA, drop_stale_cache as _drop_stale_cache, jit as _jit
# the implicit step's kernels (re-exported: one import for the step's glue)
from terrasim_ros.core._implicit_kernels import (  # noqa: F401
    active_set_into, active_set_kernel, governor_slopes, implicit_into, implicit_kernel,
    integrate_kernel, lu_solve)

# motor_kernel inlines governor_slopes: a change there must recompile it
_drop_stale_cache(__file__, [_implicit_kernels.__file__])

__all__ = ['HAVE_NUMBA', 'contact_motion_kernel', 'soil_terms_kernel', 'soil_terms_into',
           'commit_kernel', 'motor_kernel', 'implicit_kernel', 'implicit_into', 'active_set_kernel',
           'active_set_into', 'integrate_kernel', 'lu_solve', 'PARAMS']

#: Exponent of the fresh-soil sinkage target of the rut memory: the loading
#: curve grows about as z^(N + 1/2) (N ~ 0.6-1 for the shipped soils), so the
#: sinkage that carries a fraction f of F_max on fresh soil is ~ z_max f^0.8.
#: Only the speed of the relaxation depends on it, not where it ends.
_RUT_EXPONENT = 0.8
#: Speed scale u = |(v_x, v_y, r w)| (m/s) below which a braking slip's effect on
#: the loading curve fades (smoothstep of u / this; step.normal_slip).
BRAKING_SLIP_FADE_SPEED = 0.08

#: Layout of the kernels' parameter vector ``prm``.
PARAMS = ('dt', 'kappa', 'zeta', 'v_eps', 'cohesion', 'friction', 'inv_k', 'inv_k_y',
          'zeta_stick', 'dv', 'dz', 'rest_time', 'slip_speed_epsilon', 'preslip_unwind')


@_jit
def contact_motion_kernel(wv, wo, wrot, frame, z, zmax, dz, vc, spin, axle, z2):
    """Per wheel: the wheel-centre velocity in the contact frame ``vc`` (nw, 3) =
    ``wv^T A_e`` (m/s), the absolute spin rate ``spin`` (nw,) = ``wo . y_w``
    (rad/s), the spin axis ``axle`` (nw, 3) (column 1 of ``wrot`` (nw, 3, 3)),
    and the sinkages of the force evaluation ``z2`` (2 nw,): ``max(z, z_max)``,
    then ``max(z + dz, z_max)`` (m)."""
    nw = z.shape[0]
    for i in range(nw):
        for a in range(3):
            vc[i, a] = wv[i, 0] * frame[i, 0, a] + wv[i, 1] * frame[i, 1, a] + wv[i, 2] * frame[i, 2, a]
            axle[i, a] = wrot[i, a, 1]
        spin[i] = wo[i, 0] * wrot[i, 0, 1] + wo[i, 1] * wrot[i, 1, 1] + wo[i, 2] * wrot[i, 2, 1]
        z2[i] = max(z[i], zmax[i])
        z2[nw + i] = max(z[i] + dz, zmax[i])


@_jit
def soil_terms_kernel(vc, spin, z, frame, J, axle, f_n, f_dp, f_s, f_mr, f_mo, f_ms, f_th1,
                      zmax, fmax, anchor, fnprev, r, width, mw, prm,
                      wc, ww, parts, aux, flags, stick, U, C, Kg, nJ, Kw, dWc):
    """Soil wrenches of one step and their derivatives for the implicit step.

    Inputs, nw wheels, nv generalized velocities:
    ``vc`` (nw, 3) wheel-centre velocity in the contact frame (m/s), ``spin``
    (nw,) absolute spin rate (rad/s), ``z`` (nw,) geometric sinkage (m),
    ``frame`` (nw, 3, 3) contact frames (columns x_e, y_e, z_e), ``J`` (nw, 6,
    nv) wheel Jacobians, ``axle`` (nw, 3) spin axes; ``f_n`` (2 nw,) the
    paper's normal force at ``max(z, z_max)`` (rows 0..nw-1) and at ``max(z +
    dz, z_max)`` (rows nw..2nw-1); ``f_dp``, ``f_s``, ``f_mr``, ``f_mo``,
    ``f_ms`` (2 nw,) the tangential outputs (F_DP, F_S, M_R, M_O, M_S) and
    ``f_th1`` theta1 at the same two sinkages; ``zmax``, ``fmax``
    (nw,) plastic memory, ``anchor`` (nw, 2) static-friction displacement (m),
    ``fnprev`` (nw,) previous normal forces (N), ``r``, ``width`` (nw,) m,
    ``mw`` (nw,) kg per wheel, ``prm`` (see :data:`PARAMS`).

    Six row sets are evaluated per wheel: nominal, v_x, v_y, v_z (+dv), spin
    (+dv / r) and sinkage (+dz) perturbed; the paper's forces only depend on
    the sinkage (the slip states are the engine's), so sets 0-4 share the
    first nw force rows and set 5 uses the second nw.

    Outputs (written): ``wc`` (nw, 6) Eq. 30 wrench, contact frame; ``ww``
    (nw, 6) wrench at the wheel centre, inertial frame (Eq. 31); ``parts`` (4,
    nw) F_DP, F_S, F_N, M_R; ``aux`` (3, nw) plastic scale lam, blend weight
    w, speed scale u (m/s); ``flags`` (2, nw) loading branch (or held at the
    elastic line's peak), anchor released;
    ``stick`` (nw, 2) the static-friction force before blending (N); ``U``
    (nw, 4, nv) contact-frame velocity map ((v_x, v_y, v_z) = A_e^T J_v, spin
    = y^T J_w); ``C`` (nv, nv) = -sum J^T B dW/du U; ``Kg`` (nv, nv) = sum
    J^T B dW/dz (z_e^T J_v); ``nJ`` (nw, nv) = z_e^T J_v; ``Kw`` (nw, nv) =
    J^T B dW/dz; ``dWc`` (nw, 6, 5): the derivatives of the wrench about the
    wheel centre in the contact frame (F_DP, F_S, F_N, M_x, M_y, M_z) by
    (v_x, v_y, v_z, spin, sinkage), as the implicit step uses them (so the
    engine can report the wrench the step applied).
    """
    nv = J.shape[2]
    return soil_terms_into(vc, spin, z, frame, J, axle, f_n, f_dp, f_s, f_mr, f_mo, f_ms, f_th1,
                           zmax, fmax, anchor, fnprev, r, width, mw, prm, wc, ww, parts, aux,
                           flags, stick, U, C, Kg, nJ, Kw, dWc, np.empty((6, 6)),
                           np.empty((6, 4)), np.empty((6, 4)), np.empty(6), np.empty(6),
                           np.empty(3), np.empty((nv, 4)))


@_jit
def soil_terms_into(vc, spin, z, frame, J, axle, f_n, f_dp, f_s, f_mr, f_mo, f_ms, f_th1,
                    zmax, fmax, anchor, fnprev, r, width, mw, prm,
                    wc, ww, parts, aux, flags, stick, U, C, Kg, nJ, Kw, dWc,
                    W6, dW, dWr, bz, gw, dwu, M):
    """:func:`soil_terms_kernel` with its scratch arrays passed in: ``W6`` (6, 6),
    ``dW``, ``dWr`` (6, 4), ``bz``, ``gw`` (6,), ``dwu`` (3,), ``M`` (nv, 4)."""
    nw = z.shape[0]
    nv = J.shape[2]
    dt = prm[0]
    kappa = prm[1]
    zeta = prm[2]
    v_eps = prm[3]
    cohesion = prm[4]
    friction = prm[5]
    ikx = prm[6]
    iky = prm[7]
    zst = prm[8]
    dv = prm[9]
    dz = prm[10]
    for p in range(nv):
        for q in range(nv):
            C[p, q] = 0.0
            Kg[p, q] = 0.0
    for i in range(nw):
        rr = r[i]
        dspin = dv / rr
        fm = fmax[i]
        mwi = mw[i]
        speed = 0.0
        wgt = 0.0
        top = False
        for k in range(6):
            vx = vc[i, 0]
            vy = vc[i, 1]
            vz = vc[i, 2]
            s = spin[i]
            zg = z[i]
            if k == 1:
                vx = vx + dv
            elif k == 2:
                vy = vy + dv
            elif k == 3:
                vz = vz + dv
            elif k == 4:
                s = s + dspin
            elif k == 5:
                zg = zg + dz
            ze = max(zg, zmax[i])
            src = nw + i if k == 5 else i
            fl = f_n[src]
            zdot = -vz
            # plastic normal force (soilcontact.plastic_normal)
            unloading = (zg < ze) and (ze > 0.0) and (fm > 0.0)
            # (continuous at z_max: both branches meet at max(F_max, F_load(z_max)))
            if unloading:
                zs = ze if ze > 0.0 else 1.0
                fs_ = max(fm if fm > 0.0 else 1.0, fl)
                k_u = kappa * fs_ / zs
                cu = 2.0 * zeta * math.sqrt(k_u * mwi)
                f_el = fs_ - k_u * (ze - zg) + cu * zdot
                if k == 0:
                    top = f_el >= fs_
                f_el = min(max(f_el, 0.0), fs_)
                fn5 = f_el
            elif ze > 0.0:
                fn5 = max(fl, fm)
            else:
                fn5 = 0.0
            # the tangential outputs are the paper's at z_eff scaled by
            # F_N / F_paper, at most 4x; the normal force itself is never cut
            # (a cap on it took a wheel's support away when the loading curve
            # weakened under a slipping wheel: stress seed 34)
            lam = min(fn5 / (fl if fl > 0.0 else 1.0), 4.0)
            # rest blend and static friction (Simulator._combine, soilcontact)
            fn = fn5
            # blend weight at the nominal speed scale for every row set: the
            # force is exact (set 0), and the Jacobian omits the term
            # (lam F_paper - F_stick) dw/du of the blend weight's speed
            # dependence.  That term is velocity-weakening friction (the held
            # force fades as the wheel speeds up, grows as it slows) and gave
            # a reversing wheel a negative damping that made the implicit
            # system singular; without it the linearisation is dissipative by
            # construction (docs/engine.md, "Linearisation of the rest blend")
            if k == 0:
                rsp = rr * s
                speed = math.sqrt(vx * vx + vy * vy + rsp * rsp)
                t = speed / (2.0 * v_eps)
                t = min(max(t, 0.0), 1.0)
                wgt = t * t * (3.0 - 2.0 * t)
            th1 = f_th1[src]
            lim = cohesion * width[i] * rr * th1 + friction * max(fnprev[i], 0.0)
            kx = lim * ikx
            ky = lim * iky
            svx = vx - rr * s
            svy = vy
            fx = -kx * (anchor[i, 0] + dt * svx) - 2.0 * zst * math.sqrt(kx * mwi) * svx
            fy = -ky * (anchor[i, 1] + dt * svy) - 2.0 * zst * math.sqrt(ky * mwi) * svy
            mag2 = fx * fx + fy * fy
            if mag2 > lim * lim:
                sc = lim / math.sqrt(mag2 if mag2 > 0.0 else 1.0)
                fx = fx * sc
                fy = fy * sc
            if k == 0:
                stick[i, 0] = fx
                stick[i, 1] = fy
            mask = 1.0 if ze > 0.0 else 0.0
            b = (1.0 - wgt) * mask
            a = lam * wgt
            if k == 0:
                # d W6 / d w (paper minus stick wrench) and d w / d (v_x, v_y, spin)
                gw[0] = lam * f_dp[i] - mask * fx
                gw[1] = lam * f_s[i] - mask * fy
                gw[2] = 0.0
                gw[3] = lam * f_mo[i] - mask * rr * fy
                gw[4] = -(lam * f_mr[i] - mask * rr * fx)
                gw[5] = lam * f_ms[i]
                if 0.0 < t < 1.0 and speed > 0.0:
                    dws = 6.0 * t * (1.0 - t) / (2.0 * v_eps * speed)
                else:
                    dws = 0.0
                dwu[0] = dws * vx
                dwu[1] = dws * vy
                dwu[2] = dws * rr * rsp
            fx = b * fx
            fy = b * fy
            fdp = a * f_dp[src] + fx
            fsd = a * f_s[src] + fy
            mr = a * f_mr[src] + rr * fx
            mo = a * f_mo[src] + rr * fy
            w3 = mo - rr * fsd
            w4 = rr * fdp - mr
            w5 = a * f_ms[src]
            if k == 0:
                wc[i, 0] = fdp
                wc[i, 1] = fsd
                wc[i, 2] = fn
                wc[i, 3] = w3
                wc[i, 4] = w4
                wc[i, 5] = w5
                parts[0, i] = fdp
                parts[1, i] = fsd
                parts[2, i] = fn
                parts[3, i] = mr
                aux[0, i] = lam
                aux[1, i] = wgt
                aux[2, i] = speed
                # loading branch, or at its end (the perturbed-sinkage row, and so the
                # stiffness of the implicit step, is on the loading curve), or on
                # the elastic line held at its peak F_pk by the damping: there too
                # the step sees no stiffness, and a wheel that rises within it
                # belongs on the line (active_set_kernel; stress seed 396: a wheel
                # held at 387 N flew up 0.19 mm in one step and lost its contact)
                flags[0, i] = (((z[i] + dz >= zmax[i]) and (z[i] > 0.0)) or top) and (fn > 0.0)
                flags[1, i] = (wgt >= 1.0) or (ze <= 0.0)
            # wrench about the wheel centre, contact frame: (F, M_O, -M_R, M_S)
            W6[k, 0] = fdp
            W6[k, 1] = fsd
            W6[k, 2] = fn
            W6[k, 3] = w3 + rr * fsd
            W6[k, 4] = w4 - rr * fdp
            W6[k, 5] = w5
        for j in range(6):
            w0 = W6[0, j]
            dW[j, 0] = (W6[1, j] - w0) / dv
            dW[j, 1] = (W6[2, j] - w0) / dv
            dW[j, 2] = (W6[3, j] - w0) / dv
            dW[j, 3] = (W6[4, j] - w0) / dspin
            bz[j] = (W6[5, j] - w0) / dz
        # the blend weight's speed dependence, column by column (v_x, v_y, spin),
        # only where it is dissipative on its own power-conjugate component
        # (F_x, F_y, -M_R): added where it damps, left out where it would be
        # velocity-weakening friction (negative damping; docs/engine.md)
        for c in range(3):
            cj = c if c < 2 else 4
            cc = c if c < 2 else 3
            if gw[cj] * dwu[c] < 0.0:
                for j in range(6):
                    dW[j, cc] += gw[j] * dwu[c]
        for j in range(6):
            for c in range(4):
                dWc[i, j, c] = dW[j, c]
            dWc[i, j, 4] = bz[j]
        # rotate to the inertial frame (force and moment blocks)
        for a3 in range(3):
            ww[i, a3] = frame[i, a3, 0] * W6[0, 0] + frame[i, a3, 1] * W6[0, 1] + frame[i, a3, 2] * W6[0, 2]
            ww[i, 3 + a3] = (frame[i, a3, 0] * W6[0, 3] + frame[i, a3, 1] * W6[0, 4]
                             + frame[i, a3, 2] * W6[0, 5])
            for c in range(4):
                dWr[a3, c] = frame[i, a3, 0] * dW[0, c] + frame[i, a3, 1] * dW[1, c] + frame[i, a3, 2] * dW[2, c]
                dWr[3 + a3, c] = (frame[i, a3, 0] * dW[3, c] + frame[i, a3, 1] * dW[4, c]
                                  + frame[i, a3, 2] * dW[5, c])
        b0 = bz[0]
        b1 = bz[1]
        b2 = bz[2]
        b3 = bz[3]
        b4 = bz[4]
        b5 = bz[5]
        for a3 in range(3):
            bz[a3] = frame[i, a3, 0] * b0 + frame[i, a3, 1] * b1 + frame[i, a3, 2] * b2
            bz[3 + a3] = frame[i, a3, 0] * b3 + frame[i, a3, 1] * b4 + frame[i, a3, 2] * b5
        for p in range(nv):
            for a3 in range(3):
                U[i, a3, p] = frame[i, 0, a3] * J[i, 0, p] + frame[i, 1, a3] * J[i, 1, p] + frame[i, 2, a3] * J[i, 2, p]
            U[i, 3, p] = axle[i, 0] * J[i, 3, p] + axle[i, 1] * J[i, 4, p] + axle[i, 2] * J[i, 5, p]
            nJ[i, p] = U[i, 2, p]
            kw = 0.0
            for j in range(6):
                kw += J[i, j, p] * bz[j]
            Kw[i, p] = kw
            for c in range(4):
                m = 0.0
                for j in range(6):
                    m += J[i, j, p] * dWr[j, c]
                M[p, c] = m
        for p in range(nv):
            kwp = Kw[i, p]
            for q in range(nv):
                C[p, q] -= M[p, 0] * U[i, 0, q] + M[p, 1] * U[i, 1, q] + M[p, 2] * U[i, 2, q] + M[p, 3] * U[i, 3, q]
                Kg[p, q] += kwp * nJ[i, q]
    return 0


@_jit
def commit_kernel(z, z_eff, fn_load, vc, U, v_new, released, speed, slip, skid, direction,
                  r, prm, zmax, fmax, anchor, slip_eff, skid_eff, dir_eff, slip_t, dir_t, split):
    """After a good step: soil memory, static-friction anchors, transient slip.

    Inputs (nw,): ``z`` geometric and ``z_eff`` plastic sinkage (m),
    ``fn_load`` loading-curve normal force at ``z_eff`` (N), ``vc`` (nw, 3)
    contact-frame wheel-centre velocity at the start of the step (m/s),
    ``U`` (nw, 4, nv) and ``v_new`` (nv,) (the new contact-frame velocities
    are ``U v_new``), ``released`` (nw,) bool, ``speed`` speed scale u (m/s),
    ``slip``, ``skid``, ``direction`` the instantaneous motion (``skid`` is
    not used: the skid angle is regularised here, see below), ``r`` (m),
    ``prm`` (:data:`PARAMS`).  Updated in place: ``zmax``, ``fmax`` (plastic
    memory, soilcontact.commit), ``anchor`` (nw, 2) (soilcontact.commit_anchor),
    ``slip_eff``, ``skid_eff``, ``dir_eff`` (transient values) and the pre-slip
    state ``slip_t``, ``dir_t`` (Simulator._relax).  ``split`` (0/1): the
    pre-slip state differs from the transient one; returns its new value.
    """
    nw = z.shape[0]
    nv = v_new.shape[0]
    dt = prm[0]
    ikx = prm[6]
    iky = prm[7]
    rest = prm[11]
    eps = prm[12]
    for i in range(nw):
        rr = r[i]
        # plastic memory: relaxes over the soil the wheel passes, centre
        # travel and rim slip alike (the speed scale u, as the sinkage slip):
        # a wheel spinning in place excavates its rut and digs in
        travel = speed[i] * dt
        zm = zmax[i]
        loading = z[i] >= zm
        z_new = max(z_eff[i], 0.0)
        normal = fn_load[i]
        f_new = max(fmax[i], normal)
        zp = max(z[i], 0.0)
        if not loading and z_new > 0.0:
            # fresh soil carries the elastic-branch load at a smaller sinkage:
            # relax toward it (loading curve ~ z^(1/_RUT_EXPONENT)), not toward z
            ratio = max(1.0 - prm[1] * (z_new - zp) / z_new, 0.0)
            zp = min(zp, z_new * ratio ** _RUT_EXPONENT)
        length = math.sqrt(max(z_new * (2.0 * rr - z_new), 1e-12))
        k = math.exp(-travel / length)
        zm = zp + (z_new - zp) * k
        zmax[i] = zm
        fmax[i] = normal + (f_new - normal) * k if zm > 0.0 else 0.0
        # static-friction anchor, advanced by the new slip velocity
        u0 = 0.0
        u1 = 0.0
        u3 = 0.0
        for p in range(nv):
            u0 += U[i, 0, p] * v_new[p]
            u1 += U[i, 1, p] * v_new[p]
            u3 += U[i, 3, p] * v_new[p]
        ax = anchor[i, 0] + dt * (u0 - rr * u3)
        ay = anchor[i, 1] + dt * u1
        e = math.sqrt((ax * ikx) ** 2 + (ay * iky) ** 2)
        sc = (1.0 / e if e > 1.0 else 1.0) * (0.0 if released[i] else 1.0)
        anchor[i, 0] = ax * sc
        anchor[i, 1] = ay * sc
        # transient slip, skid and travel sense
        ze = min(max(z_eff[i], 0.0), rr)
        length = max(math.sqrt(ze * (2.0 * rr - ze)), 0.05 * rr)
        k = math.exp(-(speed[i] / length + 1.0 / rest) * dt)
        s = slip[i]
        d = direction[i]
        slip_eff[i] = s + (slip_eff[i] - s) * k
        # skid angle of a wheel at rest: atan2(v_y, v_x) of vanishing speeds is
        # noise (+-pi/2 for v_x <= 0), so the target fades to 0 below the speed
        # scale v_rest (smoothstep; the instantaneous angle above it)
        # skid angle regularised like the slip (terramechanics.wheel_motion):
        # atan2(d v_y, max(d v_x, eps)), the instantaneous angle for d v_x >= eps
        # and 0 for a wheel at rest, where atan2(v_y, max(d v_x, 0)) of vanishing
        # speeds is rounding noise (+-pi/2)
        bi = math.atan2(d * vc[i, 1], max(d * vc[i, 0], eps))
        # the skid relaxes in the contact frame (d beta, continuous when the
        # travel sense d flips: a wheel sliding sideways with a spin that
        # chatters about zero), stored in the frame of the transient sense:
        # relaxing beta and d separately averaged both to ~0 there and took
        # the side force away (docs/engine.md, "Sideways slides")
        sg0 = -1.0 if dir_eff[i] < 0.0 else 1.0
        bc = d * bi + (sg0 * skid_eff[i] - d * bi) * k
        dir_eff[i] = d + (dir_eff[i] - d) * k
        skid_eff[i] = (-1.0 if dir_eff[i] < 0.0 else 1.0) * bc
        if split:
            # the pre-slip state also unwinds with the soil's shear displacement
            # (step.PRESLIP_UNWIND shear moduli of slip travel per e-fold)
            shear = prm[13] * math.sqrt(((u0 - rr * u3) * ikx) ** 2 + (u1 * iky) ** 2)
            k2 = k * math.exp(-shear * dt)
            slip_t[i] = s + (slip_t[i] - s) * k2
            dir_t[i] = d + (dir_t[i] - d) * k2
    if split:
        same = True
        for i in range(nw):
            if not (abs(slip_t[i] - slip_eff[i]) < 1e-9 and abs(dir_t[i] - dir_eff[i]) < 1e-9):
                same = False
        if same:
            split = 0
    if not split:
        for i in range(nw):
            slip_t[i] = slip_eff[i]
            dir_t[i] = dir_eff[i]
    return split


@_jit
def motor_kernel(command, speed, kp, ki, max_torque, max_speed, i_max, integral, dt, update,
                 band_frac, tau, damping):
    """Wheel-speed PI motors (actuators.WheelMotors.torque) on (nw,) arrays:
    writes ``tau`` (N m) and ``damping`` (= -d tau / d speed, N m s/rad); with
    ``update`` advances ``integral`` in place (anti-windup, clamp)."""
    n = command.shape[0]
    for i in range(n):
        ref = min(max(command[i], -max_speed[i]), max_speed[i])
        err = ref - speed[i]
        u = kp[i] * err + ki[i] * integral[i]
        t = min(max(u, -max_torque[i]), max_torque[i])
        saturated = u != t
        d = 0.0 if saturated else kp[i]
        # speed governor (back-EMF line): |tau| driving the wheel beyond
        # max_speed falls linearly to 0 over the last band of max_speed and
        # turns into braking beyond it, BRAKE_RATIO times steeper, so the motor
        # never drives the wheel past max_speed and holds it there while it is
        # back-driven; its slope enters the implicit step as damping
        band = band_frac * max_speed[i]
        g = max_torque[i] / band
        s_hi, s_lo = governor_slopes(speed[i], g, max_speed[i])
        hi = s_hi * (max_speed[i] - speed[i])
        lo = -s_lo * (max_speed[i] + speed[i])
        if t > hi:
            t = max(hi, -max_torque[i])
            d = s_hi if hi > -max_torque[i] else 0.0
            saturated = True
        elif t < lo:
            t = min(lo, max_torque[i])
            d = s_lo if lo < max_torque[i] else 0.0
            saturated = True
        tau[i] = t
        damping[i] = d
        if update:
            new = integral[i] + (0.0 if (saturated and err * u > 0.0) else err * dt)
            integral[i] = min(max(new, -i_max[i]), i_max[i])
