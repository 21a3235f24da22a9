"""Compiled kernels of the wheel-soil model (``terramechanics``).

Scalar loops over wheels doing what the vectorised references in
``terramechanics`` (``_wheel_soil_forces_reference``,
``_wheel_motion_reference``, ``_contact_wrench_reference``) do, with the same
operation order, so they agree to rounding (~1e-15 relative; numpy's and
LLVM's sin/exp may differ in the last bit).  Compiled with numba
(``cache=True``) lazily on the first call when numba is installed;
plain Python otherwise (``<kernel>.py_func`` is the uncompiled function when
numba is present).

Soil parameter vector ``sp`` (see ``soil_params``): k_c, k_phi, n0, n1,
cohesion, tan(phi), k, k_y, c_P1, c_P2, c_P3, c_M, 0.5 rho, D1, D2
(kappa = 0.5 rho gravity D2 r, in the reference's order).
"""
from __future__ import annotations

import math

import numpy as np

from terrasim_ros.core._numba import HAVE_NUMBA, jit as _jit

__all__ = ['HAVE_NUMBA', 'forces_kernel', 'motion_kernel', 'wrench_kernel']

_TINY_LOAD = 1e-12


@_jit
def forces_kernel(z, s_in, beta_in, r, b, h, rs, ri, sp, wmode, wbar, direction, activity,
                  sink_slip, gravity, cos_max, beta_max, U, W, FW, REM, out, clamped):
    """Eq. 16-20 on n wheels.  Returns 0, or 1 if an input or a result is not
    finite or the geometry is not positive (outputs undefined: the caller runs
    the reference, which raises the precise error).

    Inputs (n,): z, s_in, beta_in, r, b, h (only checked >= 0), rs, ri;
    ``wmode`` 0: W_bar = mean F_N of this call, 1: scalar ``wbar[0]``,
    2: per-wheel ``wbar`` (n,); ``direction`` / ``activity`` / ``sink_slip``
    (the slip whose magnitude sets N) (n,) or size 0 (= None).  ``out`` (9, n): F_N, F_DP, M_R, F_S, M_S, M_O, theta1, theta_m,
    theta1p; ``clamped`` (n,) bool.
    """
    n = z.shape[0]
    has_dir = direction.shape[0] > 0
    has_act = activity.shape[0] > 0
    has_ss = sink_slip.shape[0] > 0
    for i in range(n):
        if not (math.isfinite(z[i]) and math.isfinite(s_in[i]) and math.isfinite(beta_in[i])):
            return 1
        if not (r[i] > 0.0 and b[i] > 0.0 and rs[i] > 0.0 and ri[i] > 0.0 and h[i] >= 0.0):
            return 1
        if not (math.isfinite(r[i]) and math.isfinite(b[i]) and math.isfinite(rs[i])
                and math.isfinite(ri[i]) and math.isfinite(h[i])):
            return 1
        if has_dir and not math.isfinite(direction[i]):
            return 1
        if has_act and not math.isfinite(activity[i]):
            return 1
        if has_ss and not math.isfinite(sink_slip[i]):
            return 1
        if wmode == 2 and not math.isfinite(wbar[i]):
            return 1
    if wmode == 1 and not math.isfinite(wbar[0]):
        return 1
    k_c = sp[0]
    k_phi = sp[1]
    n0 = sp[2]
    n1 = sp[3]
    c = sp[4]
    tan_phi = sp[5]
    k = sp[6]
    k_y = sp[7]
    c_P1 = sp[8]
    c_P2 = sp[9]
    c_P3 = sp[10]
    c_M = sp[11]
    kappa0 = sp[12] * gravity * sp[14]
    d1 = sp[13]
    nq = U.shape[0]
    # pass 1: geometry and F_N (kept in out rows for pass 2)
    # scratch for pass 2: out[1] = A, out[2] = B, out[3] = sigma_m, out[4] = D
    fsum = 0.0
    for i in range(n):
        zi = z[i]
        ri_ = r[i]
        contact = 1.0 if zi > 0.0 else 0.0
        z_max = ri_ * (1.0 - cos_max)
        clamped[i] = zi > z_max
        zc = max(min(zi, z_max), 1e-100)
        sin_m = math.sqrt(zc / (2.0 * ri_))
        tm = math.asin(sin_m)
        q = (ri[i] - ri_ + zc) / (2.0 * ri[i])
        q = min(q if q > 0.0 else 0.0, 1.0)
        theta1p = 2.0 * math.asin(math.sqrt(q))
        sh = math.sin(0.5 * tm)
        x3 = 1.5 * tm
        s3h = math.sin(x3)
        two_inv_tm = 2.0 / tm
        A = sh * (s3h - sh) * two_inv_tm
        B = (0.5 * sin_m - math.cos(x3) * sh) * two_inv_tm
        depth_m = (s3h * sh) * (2.0 * ri_)
        s = min(max(s_in[i], -1.0), 1.0)
        K_s = k_phi if k_c == 0.0 else k_c / b[i] + k_phi
        s_n = min(max(sink_slip[i], -1.0), 1.0) if has_ss else s
        sigma_m = K_s * depth_m ** (n0 + n1 * abs(s_n))
        one_s = 1.0 - s
        j_m = rs[i] * ((theta1p - tm) - one_s * (math.sin(theta1p) - sin_m))
        D = math.copysign(-math.expm1(abs(j_m) * (-1.0 / k)), j_m)
        tau_m = (c + sigma_m * tan_phi) * D
        fn = b[i] * ((ri_ * A) * sigma_m + (rs[i] * B) * tau_m)
        fn = (fn if fn > 0.0 else 0.0) * contact
        out[0, i] = fn
        out[1, i] = A
        out[2, i] = B
        out[3, i] = sigma_m
        out[4, i] = D
        out[6, i] = 2.0 * tm
        out[7, i] = tm
        out[8, i] = theta1p
        fsum += fn
    wsc = 0.0
    if wmode == 0:
        wsc = fsum / n if n else 0.0
    elif wmode == 1:
        wsc = wbar[0]
    for i in range(n):
        ri_ = r[i]
        rsi = rs[i]
        bi = b[i]
        zi = z[i]
        contact = 1.0 if zi > 0.0 else 0.0
        fn = out[0, i]
        A = out[1, i]
        B = out[2, i]
        sigma_m = out[3, i]
        D = out[4, i]
        theta1 = out[6, i]
        tm = out[7, i]
        theta1p = out[8, i]
        C = tm
        s = min(max(s_in[i], -1.0), 1.0)
        one_s = 1.0 - s
        if wmode == 2:
            w = wbar[i]
            if w > _TINY_LOAD:
                delta = min(max((w - fn) / w, -1.0), 1.0)
            else:
                delta = 0.0
        elif wsc > _TINY_LOAD:
            delta = min(max((wsc - fn) * (1.0 / wsc), -1.0), 1.0)
        else:
            delta = 0.0
        inv_A = 1.0 / A
        k1 = tan_phi * inv_A / ri_
        D_k1 = D * k1
        rsB = rsi * B
        denom = max(1.0 + rsB * D_k1, 1e-6)
        if c_M == 0.0:
            load_term = fn * k1
        else:
            load_term = (1.0 + c_M * delta) * fn * k1
        M_R = (rsi * rsi * C) * D * (bi * c + load_term) / denom
        # with sink_slip (engine mode) the driving-test fit sees max(s, 0) only
        corr = 1.0 + c_P1 + c_P2 * (max(s, 0.0) if has_ss else s)
        if c_P3 != 0.0:
            corr = corr * (1.0 + c_P3 * delta)
        F_DP = (M_R * (A * A + B * B) * inv_A / (rsi * C) - B * inv_A * fn) * corr
        # side force (Eq. 17-19) by the 2 x 8-node Gauss-Legendre rule
        beta = min(max(beta_in[i], -beta_max), beta_max)
        alpha = (ri_ * tm) * one_s * abs(math.tan(beta)) * (-1.0 / k_y)
        cos1 = math.cos(theta1)
        kappa = kappa0 * ri_
        s0 = 0.0
        s1 = 0.0
        bull = 0.0
        # alpha = 0 (no skid) gives em = 0 at every node, and a wheel without
        # contact is scaled by 0 below: the sums are then exactly 0, skip them
        for j in range(nq if (alpha != 0.0 and contact != 0.0) else 0):
            em = math.expm1(alpha * REM[j])
            s0 += em * W[j]
            s1 += em * FW[j]
            cos_n = math.cos(tm * U[j])
            g = cos_n - cos1
            bull += (g * (c + kappa * g) * (1.0 - g * cos_n) * em) * W[j]
        shear = (ri_ * bi) * (c * s0 + (sigma_m * tan_phi) * s1)
        side_neg = tm * (shear + (d1 * ri_ * ri_) * bull)
        scale = contact * direction[i] if has_dir else contact
        # the side force takes the travel sense's sign only (terramechanics:
        # a fractional direction blends the two mirror images)
        scale_s = (contact * (-1.0 if direction[i] < 0.0 else 1.0)) if has_dir else contact
        if has_act:
            act = min(max(activity[i], 0.0), 1.0)
            scale = scale * act
            scale_s = scale_s * act
        F_S = math.copysign(side_neg, -beta) * scale_s + 0.0
        F_DP = F_DP * scale
        M_R = M_R * scale
        if not (math.isfinite(F_DP) and math.isfinite(F_S) and math.isfinite(M_R)
                and math.isfinite(fn)):
            return 1
        out[1, i] = F_DP
        out[2, i] = M_R
        out[3, i] = F_S
        out[4, i] = 0.0
        out[5, i] = F_S * ri_
        out[6, i] = theta1 * contact
        out[7, i] = tm * contact
        out[8, i] = theta1p * contact
    return 0


@_jit
def motion_kernel(v, omega, r, eps, out):
    """wheel_motion on n wheels: out (4, n) = slip, skid, direction, activity.

    Returns 0, or 1 (outputs undefined) if ``v`` (n, 3), ``omega`` or ``r``
    (n,) is non-finite or a radius is <= 0.
    """
    n = omega.shape[0]
    for i in range(n):
        if not (math.isfinite(v[i, 0]) and math.isfinite(v[i, 1]) and math.isfinite(v[i, 2])
                and math.isfinite(omega[i]) and math.isfinite(r[i]) and r[i] > 0.0):
            return 1
    eps2 = eps * eps
    for i in range(n):
        rw = r[i] * omega[i]
        vx = v[i, 0]
        vy = v[i, 1]
        d = math.copysign(1.0, (rw + vx) + 0.0)
        a = d * rw
        u = d * vx
        den = max(max(abs(a), abs(u)), eps)
        out[0, i] = min(max((a - u) / den, -1.0), 1.0)
        out[1, i] = math.atan2(d * vy, u if u > 0.0 else 0.0)   # +0.0 like np.maximum(-0.0, 0.0)
        out[2, i] = d
        w2 = rw * rw + vx * vx + vy * vy
        out[3, i] = w2 / (w2 + eps2)
    return 0


@_jit
def wrench_kernel(fdp, fs, fn, mr, ms, mo, r, out):
    """Eq. 30: out (n, 6) = (F_DP, F_S, F_N, M_O - r F_S, r F_DP - M_R, M_S)."""
    n = fn.shape[0]
    for i in range(n):
        out[i, 0] = fdp[i]
        out[i, 1] = fs[i]
        out[i, 2] = fn[i]
        out[i, 3] = mo[i] - r[i] * fs[i]
        out[i, 4] = r[i] * fdp[i] - mr[i]
        out[i, 5] = ms[i]


def soil_params(soil, d1, d2):
    """Soil parameter vector (15,) of ``forces_kernel`` (see the module docstring)."""
    return np.array([soil.k_c, soil.k_phi, soil.n0, soil.n1, soil.cohesion,
                     math.tan(soil.friction_angle), soil.k, soil.k_y, soil.c_P1, soil.c_P2,
                     soil.c_P3, soil.c_M, 0.5 * soil.density, d1, d2], dtype=float)
