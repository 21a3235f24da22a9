"""Compiled kernels of the engine's implicit step: solve, re-solve, integrate.

* :func:`implicit_kernel` -- the linearly implicit (semi-implicit Euler)
  system of one step, ``(H + dt C + dt^2 K) dv = dt (f - dt K v)``, and its
  solution (:func:`lu_solve`, Gaussian elimination with partial pivoting);
* :func:`active_set_kernel` -- the step's one-sided laws re-solved until the
  solution obeys them: plastic soil loading -> unloading, and the wheel
  motors' speed governor (:func:`_governor_segment`, :func:`_governor_choose`);
* :func:`integrate_kernel` -- positions from the new velocities, and the
  step's guards (speeds, flip).

Shared by the reference step (core/step.py) and the compiled one
(core/_step_kernel.py); plain Python without numba (``<kernel>.py_func`` is
the uncompiled function with it; test/test_engine_kernels.py compares).
"""
from __future__ import annotations

import math

import numpy as np

from terrasim_ros.core._numba import HAVE_NUMBA, jit as _jit

__all__ = ['HAVE_NUMBA', 'BRAKE_RATIO', 'governor_slopes', 'implicit_kernel', 'implicit_into',
           'active_set_kernel', 'active_set_into', 'integrate_kernel', 'lu_solve']

#: Speed governor of the wheel motors beyond ``max_speed``: the braking line
#: there is this many times steeper than the governor line below it, so a
#: back-driven wheel is held within ``SPEED_BAND / BRAKE_RATIO`` of
#: ``max_speed`` (0.1 %) while its motor's braking torque lasts (actuators.py).
BRAKE_RATIO = 100.0


@_jit
def lu_solve(A, b, x):
    """Solve ``A x = b`` (n, n) by Gaussian elimination with partial pivoting
    (``A`` and ``b`` are overwritten).  Returns 0, or 1 if a pivot is zero or
    not finite."""
    n = b.shape[0]
    for k in range(n):
        p = k
        best = abs(A[k, k])
        for i in range(k + 1, n):
            v = abs(A[i, k])
            if v > best:
                best = v
                p = i
        if not (best > 0.0) or not math.isfinite(best):
            return 1
        if p != k:
            for j in range(n):
                t = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = t
            t = b[k]
            b[k] = b[p]
            b[p] = t
        piv = A[k, k]
        for i in range(k + 1, n):
            f = A[i, k] / piv
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
                b[i] -= f * b[k]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i, j] * x[j]
        x[i] = s / A[i, i]
    return 0


@_jit
def governor_slopes(w, g, ms):
    """Slopes (N m s/rad) of the speed governor's upper and lower limits at the
    wheel speed ``w`` (rad/s): ``g`` up to ``max_speed`` ``ms`` (the governor
    line), ``BRAKE_RATIO g`` beyond it (the braking line); the limits are
    ``hi(w) = s_up (ms - w)`` and ``lo(w) = -s_down (ms + w)`` before clipping
    to the motor's torque (motor_kernel, :func:`_governor_segment`)."""
    s_up = g if w <= ms else BRAKE_RATIO * g
    s_down = g if w >= -ms else BRAKE_RATIO * g
    return s_up, s_down


@_jit
def _governor_segment(tau_w, damp_w, w0, w1, g, ms, tm):
    """The piece of wheel motor torque law that holds at ``w1`` (rad/s).

    The motor gives ``T(w) = clip(tau_w - damp_w (w - w0), lo(w), hi(w))`` with
    the governor limits ``hi(w) = clip(s (ms - w), -tm, tm)``, ``s = g`` up to
    ``ms`` and ``BRAKE_RATIO g`` beyond, and ``lo(w) = -hi(-w)``: a continuous,
    non-increasing function of the wheel speed ``w`` made of seven linear
    forms: 0 the law of the start of the step (``tau_w``, ``damp_w``), 1 the
    upper line ``g (ms - w)``, 5 the upper braking line ``BRAKE_RATIO g (ms -
    w)``, 2 the constant ``-tm``, 3 the lower line ``-g (ms + w)``, 6 the lower
    braking line, 4 the constant ``+tm`` (a limit clipped at ``-tm`` or ``+tm``
    is form 2 or 4, whichever limit it is).  Returns ``(form, its torque at w0
    (N m), its damping -dT/dw (N m s/rad))``.
    """
    tol = 1e-9 * tm
    t1 = tau_w - damp_w * (w1 - w0)
    s_up, s_down = governor_slopes(w1, g, ms)
    up_line = s_up * (ms - w1)
    down_line = -s_down * (ms + w1)
    if t1 > min(max(up_line, -tm), tm) + tol:
        line = up_line
        form = 1 if s_up == g else 5
    elif t1 < min(max(down_line, -tm), tm) - tol:
        line = down_line
        form = 3 if s_down == g else 6
    else:
        return 0, tau_w, damp_w
    if line > tm:
        return 4, tm, 0.0
    if line < -tm:
        return 2, -tm, 0.0
    tf, df = _governor_form(form, tau_w, damp_w, w0, g, ms, tm)
    return form, tf, df


@_jit
def _governor_form(form, tau_w, damp_w, w0, g, ms, tm):
    """Form ``form`` of :func:`_governor_segment`: ``(torque at w0, damping)``."""
    if form == 1:
        return g * (ms - w0), g
    if form == 2:
        return -tm, 0.0
    if form == 3:
        return -g * (ms + w0), g
    if form == 4:
        return tm, 0.0
    if form == 5:
        return BRAKE_RATIO * g * (ms - w0), BRAKE_RATIO * g
    if form == 6:
        return -BRAKE_RATIO * g * (ms + w0), BRAKE_RATIO * g
    return tau_w, damp_w


@_jit
def _governor_choose(cur, tc, dc, beta, tau_w, damp_w, w0, w1, g, ms, tm):
    """The form of the governed motor law to solve on next.

    ``w1`` is the end-of-step speed the last solve gave with form ``cur``
    (torque ``tc`` at ``w0``, damping ``dc``); ``beta`` (rad/s per N m) the
    wheel's response to its own torque in that solve (``dt / A_ww``).  Moving
    to the form at ``w1`` can cycle when a step crosses several pieces (a raw
    reversal: the saturated law throws the wheel far past ``-max_speed``, the
    ``+tm`` piece there throws it back: stress seed 145).  The law is monotone,
    so the scalar model ``w = w1 + beta (T_f(w) - T_c(w))`` has its solution on
    exactly one form: the first form whose predicted speed it holds at, the
    current one first; the form at ``w1`` if none (ties).
    """
    for k in range(8):
        f = cur if k == 0 else k - 1
        if k > 0 and f == cur:
            continue
        tf, df = _governor_form(f, tau_w, damp_w, w0, g, ms, tm)
        den = 1.0 + beta * (df - dc)
        if not den > 0.0:
            continue
        w = (w1 + beta * (tf - tc + (df - dc) * w0)) / den
        piece, _t, _d = _governor_segment(tau_w, damp_w, w0, w, g, ms, tm)
        if piece == f:
            return f
    piece, _t, _d = _governor_segment(tau_w, damp_w, w0, w1, g, ms, tm)
    return piece


@_jit
def active_set_kernel(A, Kt, fgen, v, dt, loading, nJ, Kw, fn, z_eff, mw, kappa, zeta,
                      wheel_dof, tau_w, damp_w, max_speed, max_torque, band, governor, v_new,
                      rising, ku, cu, gov, tau_gov, d_gov):
    """The step's one-sided laws, re-solved until the solution obeys them.

    The first solve (implicit_kernel) linearises each law at the start of the
    step; a step may carry a wheel across a kink of one of them:

    * plastic soil, loading -> unloading: a wheel evaluated on the loading
      branch or held at the peak of its elastic line (``loading`` (nw,) bool;
      either way without sinkage stiffness) whose contact point rises after the solve
      (``nJ v_new > 0``) goes on its elastic unloading line: stiffness ``ku =
      kappa F_N / z_eff`` (N/m) along ``nJ`` in place of the loading tangent
      ``Kw nJ^T``, and damping ``cu = 2 zeta sqrt(ku m_w)`` (N s/m); this set
      only grows;
    * the wheel motors' speed governor (``governor``; not while settling): the
      torque is ``clip(tau_w - damp_w (w - w0), lo(w), hi(w))`` with the
      governor limits ``hi(w) = clip(s (max_speed - w), -max_torque,
      max_torque)``, ``s = g = max_torque / (band max_speed)`` up to
      ``max_speed`` and ``BRAKE_RATIO g`` beyond, ``lo(w) = -hi(-w)``; each wheel is re-solved on the piece
      its own response to the last solve puts its end-of-step speed on
      (:func:`_governor_choose`; ``gov`` set, torque ``tau_gov`` at the start
      of the step, damping ``d_gov``) until the speed holds on the piece solved
      on (:func:`_governor_segment`): a torque-saturated motor, which has no
      damping in the first solve, can no longer carry its wheel through the
      governor band past ``max_speed``.

    Repeated until no choice changes, at most ``2 nw + 2`` solves (the last
    one is kept).  ``A``, ``Kt`` (nv, nv), ``fgen`` (nv,): the first solve's
    system, ``v`` (nv,) velocities at the start of the step, ``dt`` (s);
    ``nJ``, ``Kw`` (nw, nv); ``fn``, ``z_eff``, ``mw`` (nw,); ``wheel_dof``
    (nw,) int, ``tau_w`` (N m), ``damp_w`` (N m s/rad), ``max_speed`` (rad/s),
    ``max_torque`` (N m) (nw,).  Updated: ``v_new`` (nv,); written:
    ``rising``, ``gov`` (nw,) bool and ``ku``, ``cu``, ``tau_gov``, ``d_gov``
    (nw,).  Returns 0, or 1 if a re-solve is singular.
    """
    nv = v.shape[0]
    return active_set_into(A, Kt, fgen, v, dt, loading, nJ, Kw, fn, z_eff, mw, kappa, zeta,
                           wheel_dof, tau_w, damp_w, max_speed, max_torque, band, governor, v_new,
                           rising, ku, cu, gov, tau_gov, d_gov, np.empty((nv, nv)),
                           np.empty((nv, nv)), np.empty(nv), np.empty(nv))


@_jit
def active_set_into(A, Kt, fgen, v, dt, loading, nJ, Kw, fn, z_eff, mw, kappa, zeta,
                    wheel_dof, tau_w, damp_w, max_speed, max_torque, band, governor, v_new,
                    rising, ku, cu, gov, tau_gov, d_gov, A2, K2, rhs, dv):
    """:func:`active_set_kernel` with its scratch arrays passed in: ``A2``, ``K2``
    (nv, nv), ``rhs``, ``dv`` (nv,)."""
    nw = nJ.shape[0]
    nv = v.shape[0]
    seg = np.zeros(nw, dtype=np.int64)
    diag = np.empty(nw)     # A_ww of the last solve: the wheel's response dt / A_ww
    for i in range(nw):
        diag[i] = A[wheel_dof[i], wheel_dof[i]]
        rising[i] = False
        ku[i] = 0.0
        cu[i] = 0.0
        gov[i] = False
        tau_gov[i] = tau_w[i]
        d_gov[i] = damp_w[i]
    for _it in range(2 * nw + 2):
        changed = False
        for i in range(nw):
            if loading[i] and not rising[i]:
                s = 0.0
                for p in range(nv):
                    s += nJ[i, p] * v_new[p]
                if s > 0.0:
                    rising[i] = True
                    changed = True
                    k = kappa * fn[i] / z_eff[i]
                    ku[i] = k
                    cu[i] = 2.0 * zeta * math.sqrt(k * mw[i])
        if governor:
            for i in range(nw):
                wd = wheel_dof[i]
                tm = max_torque[i]
                ms = max_speed[i]
                g = tm / (band * ms)
                piece = _governor_choose(seg[i], tau_gov[i], d_gov[i], dt / diag[i], tau_w[i],
                                         damp_w[i], v[wd], v_new[wd], g, ms, tm)
                if piece != seg[i]:
                    seg[i] = piece
                    changed = True
                    gov[i] = piece != 0
                    tau_gov[i], d_gov[i] = _governor_form(piece, tau_w[i], damp_w[i], v[wd],
                                                          g, ms, tm)
        if not changed:
            return 0
        for p in range(nv):
            for q in range(nv):
                A2[p, q] = A[p, q]
                K2[p, q] = Kt[p, q]
        for i in range(nw):
            if rising[i]:
                for p in range(nv):
                    for q in range(nv):
                        o = nJ[i, p] * nJ[i, q]
                        dk = ku[i] * o - Kw[i, p] * nJ[i, q]
                        K2[p, q] += dk
                        A2[p, q] += dt * dt * dk + dt * cu[i] * o
        for p in range(nv):
            s = 0.0
            for q in range(nv):
                s += K2[p, q] * v[q]
            rhs[p] = dt * (fgen[p] - dt * s)
        for i in range(nw):
            if gov[i]:
                wd = wheel_dof[i]
                A2[wd, wd] += dt * (d_gov[i] - damp_w[i])
                rhs[wd] += dt * (tau_gov[i] - tau_w[i])
        for i in range(nw):
            diag[i] = A2[wheel_dof[i], wheel_dof[i]]
        if lu_solve(A2, rhs, dv):
            return 1
        for p in range(nv):
            v_new[p] = v[p] + dv[p]
    return 0


@_jit
def implicit_kernel(H, C, Kg, E, tau, bw, ww, J, K, D, v, dt, has_f, fgen, A, Kt, v_new):
    """Linearly implicit Euler step: ``(H + dt C + dt^2 Kt + dt diag(D)) dv = dt (f - dt Kt v)``
    with ``Kt = Kg + diag(K)``, ``v_new = v + dv``.

    With ``has_f`` the generalized force is assembled here, ``f = -E + [bw;
    tau] + sum_w J_w^T ww_w`` (``dynamics.DynamicsTerms.generalized_forces``)
    and written to ``fgen`` (nv,); else ``fgen`` is read.  Writes ``A`` (the
    system matrix, before factorisation), ``Kt`` (nv, nv) and ``v_new``.
    Returns 0, or 1 if the system is singular or not finite.
    """
    nv = v.shape[0]
    return implicit_into(H, C, Kg, E, tau, bw, ww, J, K, D, v, dt, has_f, fgen, A, Kt, v_new,
                         np.empty((nv, nv)), np.empty(nv), np.empty(nv))


@_jit
def implicit_into(H, C, Kg, E, tau, bw, ww, J, K, D, v, dt, has_f, fgen, A, Kt, v_new, M, rhs,
                  dv):
    """:func:`implicit_kernel` with its scratch arrays passed in: ``M`` (nv, nv),
    ``rhs``, ``dv`` (nv,)."""
    nv = v.shape[0]
    nw = J.shape[0]
    nq = nv - 6
    if has_f:
        for p in range(nv):
            fgen[p] = -E[p]
        for p in range(nq):
            fgen[6 + p] += tau[p]
        for p in range(6):
            fgen[p] += bw[p]
        for p in range(nv):
            s = 0.0
            for w in range(nw):
                for j in range(6):
                    s += ww[w, j] * J[w, j, p]
            fgen[p] += s
    dt2 = dt * dt
    for p in range(nv):
        for q in range(nv):
            Kt[p, q] = Kg[p, q]
        Kt[p, p] += K[p]
    for p in range(nv):
        s = 0.0
        for q in range(nv):
            a = H[p, q] + dt * C[p, q] + dt2 * Kt[p, q]
            A[p, q] = a
            s += Kt[p, q] * v[q]
        A[p, p] += dt * D[p]
        rhs[p] = dt * (fgen[p] - dt * s)
    for p in range(nv):
        for q in range(nv):
            M[p, q] = A[p, q]
    if lu_solve(M, rhs, dv):
        return 1
    for p in range(nv):
        v_new[p] = v[p] + dv[p]
    return 0


@_jit
def integrate_kernel(pos, quat, q, v, dt, wheel_dof, speed_limit, pos_out, quat_out, q_out, stats):
    """Positions with the new velocities ``v`` (nv,): ``p + dt v0``, the
    orientation by the exact exponential map of ``w0 dt`` (xyzw, renormalised;
    engine._quat_step), ``q + dt qdot``.  ``stats`` (4,): base speed (m/s),
    base rate (rad/s), index of the first wheel (``wheel_dof`` (nw,)) spinning
    faster than ``speed_limit`` (nw,) or -1, base z axis' vertical component.
    Returns 0, 1 if ``v`` is not finite, 2 if the positions are not.
    """
    nv = v.shape[0]
    s = 0.0
    for p in range(nv):
        s += v[p]
    if not math.isfinite(s):
        return 1
    for k in range(3):
        pos_out[k] = pos[k] + dt * v[k]
    wx = v[3]
    wy = v[4]
    wz = v[5]
    th = math.sqrt(wx * wx + wy * wy + wz * wz) * dt
    if th < 1e-12:
        a = 0.5 * dt
        dx = a * wx
        dy = a * wy
        dz = a * wz
        dw = 1.0
    else:
        kk = math.sin(0.5 * th) * dt / th
        dx = kk * wx
        dy = kk * wy
        dz = kk * wz
        dw = math.cos(0.5 * th)
    x = quat[0]
    y = quat[1]
    z = quat[2]
    c = quat[3]
    ox = dw * x + dx * c + dy * z - dz * y
    oy = dw * y - dx * z + dy * c + dz * x
    oz = dw * z + dx * y - dy * x + dz * c
    ow = dw * c - dx * x - dy * y - dz * z
    n = math.sqrt(ox * ox + oy * oy + oz * oz + ow * ow)
    quat_out[0] = ox / n
    quat_out[1] = oy / n
    quat_out[2] = oz / n
    quat_out[3] = ow / n
    s = pos_out[0] + pos_out[1] + pos_out[2] + quat_out[0] + quat_out[1] + quat_out[2] + quat_out[3]
    for p in range(q.shape[0]):
        q_out[p] = q[p] + dt * v[6 + p]
        s += q_out[p]
    if not math.isfinite(s):
        return 2
    stats[0] = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    stats[1] = math.sqrt(wx * wx + wy * wy + wz * wz)
    stats[2] = -1.0
    for i in range(wheel_dof.shape[0]):
        if abs(v[wheel_dof[i]]) > speed_limit[i]:
            stats[2] = i
            break
    stats[3] = 1.0 - 2.0 * (quat_out[0] ** 2 + quat_out[1] ** 2)
    return 0
