"""Wheel-soil interaction (Ding et al. 2010, Sec. III, Eq. 16-20, 30).

Pure functions, vectorised over wheels (arrays of shape ``(n,)``); numpy only.
See docs/terramechanics.md for the derivation, the corrections to the printed
equations and every convention; the essentials are repeated here.

Frames and signs
----------------
The contact frame (Sec. IV) has x along the wheel heading, y to its left and
z along the terrain normal (up).  The model is evaluated in the *travel frame*:
the contact frame itself when the wheel travels forward (``direction = +1``)
or the contact frame turned 180 deg about z when it travels backward
(``direction = -1``), so driving backward is exactly the mirror image of
driving forward.  ``slip`` and ``skid`` are travel-frame quantities:

* slip ratio ``s`` in [-1, 1]: ``s > 0`` driving (wheel surface faster than
  the ground), ``s < 0`` braking/skidding, ``s = 0`` free rolling;
* skid angle ``beta`` in [-pi/2, pi/2] [rad]: the angle from the travel
  direction to the wheel-centre velocity, counter-clockwise about z; beta > 0
  means the wheel slides toward +y of the travel frame.

Outputs are in the contact frame: ``F_DP`` > 0 pushes forward (+x), ``F_S`` is
along +y and always opposes the lateral velocity (so, travelling forward,
``F_S < 0`` for ``beta > 0``), ``F_N`` > 0 pushes the wheel up,
``M_R`` > 0 is the soil's resistance moment magnitude, acting about -y when
travelling forward (against a positive spin), ``M_O = F_S r`` (Eq. 20),
``M_S = 0`` (the paper's steering-resistance model is "under development";
this module does not invent one).

Model summary (symbols as in the paper and READING_NOTES.md)
------------------------------------------------------------
``theta1 = acos(1 - z/r)``, ``theta_m = theta1/2``, ``theta2 = 0``,
``theta1' = acos((r - z)/R_i)``, ``N = n0 + n1 |s|``,
``K_s = k_c/b + k_phi``, ``sigma_m = K_s r^N (cos theta_m - cos theta1)^N``,
``j_m = r_s[(theta1' - theta_m) - (1 - s)(sin theta1' - sin theta_m)]``,
``D = sign(j_m)(1 - exp(-|j_m|/k))``, ``tau_m = (c + sigma_m tan phi) D``,
then Eq. 16 for ``F_N, M_R, F_DP`` and Eq. 17-19 (notes' corrected forms) for
``F_S`` by 2 x 8-node Gauss-Legendre quadrature split at ``theta_m`` (the
stress profiles have a kink there).  ``sign(j)|.|`` in D is the physical
reading for braking (the printed ``1 - exp(-j/k)`` grows without bound for
``j < 0``); for ``j >= 0`` it is the printed formula.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ['WheelSoilForces', 'WheelMotion', 'TerramechanicsInputError', 'wheel_soil_forces',
           'slip_and_skid', 'wheel_motion', 'contact_wrench', 'steady_state_sinkage',
           'DEFAULT_MAX_ENTRY_ANGLE', 'DEFAULT_SPEED_EPSILON', 'STANDARD_GRAVITY']

#: Largest entry angle theta1 [rad] the model is evaluated at (60 deg, i.e.
#: sinkage up to r/2).  Deeper sinkage is clamped to it and flagged.
DEFAULT_MAX_ENTRY_ANGLE = math.pi / 3.0
#: Speed scale [m/s] below which slip and the tangential forces are regularised.
DEFAULT_SPEED_EPSILON = 1.0e-3
STANDARD_GRAVITY = 9.80665

# Gauss-Legendre nodes on [0, 1], used on [0, theta_m] and [theta_m, theta1].
_NODES_PER_HALF = 8
_gl_x, _gl_w = np.polynomial.legendre.leggauss(_NODES_PER_HALF)
_T = 0.5 * (_gl_x + 1.0)
# theta = theta_m * _U, weight dtheta = theta_m * _W; _F = sigma / sigma_m
# (triangular normal-stress profile); _REM = (theta1 - theta) / theta_m.
_U = np.concatenate([_T, 1.0 + _T])
_W = np.concatenate([0.5 * _gl_w, 0.5 * _gl_w])
_F = np.concatenate([_T, 1.0 - _T])
_REM = 2.0 - _U
_W_FW = np.stack([_W, _F * _W], axis=1)   # (2q, 2)
for _a in (_U, _W, _F, _REM, _W_FW):
    _a.setflags(write=False)
_BETA_MAX = 0.5 * math.pi - 1e-9   # |tan(beta)| <= ~1e9: never inf
_TINY_LOAD = 1e-12                 # N: a mean normal force below this counts as zero


class TerramechanicsInputError(ValueError):
    """An input array to the wheel-soil model is malformed or non-finite."""


@dataclass(frozen=True)
class WheelSoilForces:
    """Soil forces on n wheels (each array ``(n,)``, contact frame, SI).

    normal F_N [N], drawbar_pull F_DP [N], resistance_moment M_R [N m],
    side F_S [N], steering_moment M_S [N m] (always 0), overturning_moment
    M_O [N m], theta1 / theta_m / theta1p [rad] (0 without contact),
    clamped (bool: sinkage exceeded the model's validity and was clamped).
    """

    normal: np.ndarray
    drawbar_pull: np.ndarray
    resistance_moment: np.ndarray
    side: np.ndarray
    steering_moment: np.ndarray
    overturning_moment: np.ndarray
    theta1: np.ndarray
    theta_m: np.ndarray
    theta1p: np.ndarray
    clamped: np.ndarray


@dataclass(frozen=True)
class WheelMotion:
    """Travel-frame kinematics of n wheels (see :func:`wheel_motion`).

    slip (n,) in [-1, 1]; skid (n,) [rad] in [-pi/2, pi/2]; direction (n,)
    +1.0 travelling forward / -1.0 backward; activity (n,) in [0, 1), the
    low-speed factor of the tangential forces (0 at rest).
    """

    slip: np.ndarray
    skid: np.ndarray
    direction: np.ndarray
    activity: np.ndarray


def wheel_soil_forces(*, sinkage, slip, skid, radius, width, lug_height, shearing_radius,
                      deformation_radius, soil, mean_normal_force=None, direction=None,
                      activity=None, gravity=STANDARD_GRAVITY,
                      max_entry_angle=DEFAULT_MAX_ENTRY_ANGLE,
                      sinkage_slip=None) -> WheelSoilForces:
    """Soil forces and moments on n wheels (Eq. 16-20).

    Args (arrays ``(n,)``; the wheel geometry may also be scalars):
        sinkage: z [m]; ``z <= 0`` is no contact (every output exactly 0).
            Sinkage above ``r (1 - cos max_entry_angle)`` is clamped to it and
            flagged in ``clamped``.
        slip: travel-frame slip ratio s [-], clipped to [-1, 1].
        skid: travel-frame skid angle beta [rad], clipped to [-pi/2, pi/2].
        radius: rim radius r [m] (> 0).  width: b [m] (> 0).
        lug_height: h [m] (>= 0; enters only through r_s and R_i, which the
            caller chooses in [r, r + h]).
        shearing_radius: r_s [m] (> 0).  deformation_radius: R_i [m] (> 0).
        soil: a :class:`terrasim_ros.core.soil.Soil`.
        mean_normal_force: W_bar [N], scalar or (n,).  ``None``: the mean of
            this call's F_N over all n wheels (wheels without contact count as
            0).  The correction terms use ``delta = (W_bar - F_N) / W_bar``
            clipped to [-1, 1]; when ``W_bar <= 1e-12 N`` (no wheel loaded),
            ``delta = 0``: no division by zero, corrections switched off.
        direction: +1 / -1 travel sense per wheel (:func:`wheel_motion`);
            ``None`` = all forward.  A value in (-1, 1) (an engine's
            continuous travel sense) blends the two mirror images of the
            travel frame: F_DP and M_R scale with it; F_S and M_O, the same
            in both images for the same contact-frame skid ``direction *
            skid``, take only its sign.
        activity: low-speed factor in [0, 1] applied to F_DP, M_R, F_S, M_O
            (:func:`wheel_motion`); ``None`` = 1.  F_N is never scaled.
        gravity: g [m/s^2] for the bulldozing soil weight rho g.
        max_entry_angle: bound on theta1 [rad], in (0, pi/2].
        sinkage_slip: the slip [-] (n,) whose magnitude sets the sinkage
            exponent ``N = n0 + n1 |s|`` (clipped to [-1, 1]); ``None`` = ``slip``.
            An engine passes a slip state that lags over wheel travel here
            (slip-sinkage needs the wheel to travel, docs/engine.md).  When
            given, the drawbar-pull slip correction ``1 + c_P1 + c_P2 s`` also
            uses the driving slip ``max(s, 0)``: the paper fitted it in
            driving tests, and extrapolated to braking it falls to 0.005
            (toyoura_slope) and 0.09 (toyoura_flat) at s = -1, so a wheel
            skidding at s = -1 would carry almost none of its shear strength
            (docs/engine.md, "Braking").  ``None``: Eq. 16 as printed.

    Returns a :class:`WheelSoilForces` (new arrays ``(n,)`` each call; treat as read-only).
    Raises :class:`TerramechanicsInputError` for non-finite or misshaped input
    or non-positive geometry.

    Float64 arrays of shape (n,) and Python/numpy scalars go to the compiled
    kernel ``_terramechanics_kernels.forces_kernel`` (numba; plain Python
    without it); anything else, and any input the kernel refuses (non-finite,
    non-positive geometry), goes to :func:`_wheel_soil_forces_reference`, the
    vectorised numpy reference the kernel is tested against (same results
    to rounding, same errors).
    """
    z = sinkage
    if (type(z) is np.ndarray and z.ndim == 1 and z.dtype == np.float64 and z.shape[0]
            and type(gravity) in _SCALARS and type(max_entry_angle) in _SCALARS
            and 0.0 < max_entry_angle <= 0.5 * math.pi):
        if not z.flags.carray:
            z = np.array(z)
        out = _forces_fast(z, slip, skid, radius, width, lug_height, shearing_radius,
                           deformation_radius, soil, mean_normal_force, direction, activity,
                           gravity, max_entry_angle, sinkage_slip)
        if out is not None:
            return out
    return _wheel_soil_forces_reference(
        sinkage=sinkage, slip=slip, skid=skid, radius=radius, width=width, lug_height=lug_height,
        shearing_radius=shearing_radius, deformation_radius=deformation_radius, soil=soil,
        mean_normal_force=mean_normal_force, direction=direction, activity=activity,
        gravity=gravity, max_entry_angle=max_entry_angle, sinkage_slip=sinkage_slip)


_SCALARS = (float, int, np.float64)
# size 0 = "None" for the kernel; writable like every other kernel argument
# (numba compiles one specialisation per array type, read-only is another type)
_EMPTY = np.zeros(0)
_FW = np.ascontiguousarray(_W_FW[:, 1])
_FW.setflags(write=False)
_FORCE_FIELDS = ('normal', 'drawbar_pull', 'resistance_moment', 'side', 'steering_moment',
                 'overturning_moment', 'theta1', 'theta_m', 'theta1p')


def _rows(a, n):
    """``a`` as a float64 (n,) array for a kernel, or None (then the reference handles it)."""
    t = type(a)
    if t is np.ndarray:
        if a.dtype == np.float64:
            if a.shape == (n,):
                # read-only or strided arrays would make numba compile another
                # specialisation: hand it a contiguous writable copy instead
                return a if a.flags.carray else np.array(a)
            if a.ndim == 0:
                return np.full(n, float(a))
        return None
    if t in _SCALARS:
        return np.full(n, float(a))
    return None


def _soil_params(soil):
    """The kernel's soil parameter vector, cached on the (frozen) soil instance."""
    d = getattr(soil, '__dict__', None)
    sp = d.get('_kernel_params') if d is not None else None
    if sp is None:
        from terrasim_ros.core._terramechanics_kernels import soil_params
        sp = soil_params(soil, soil_d1(soil), soil_d2(soil))
        sp.setflags(write=False)
        if d is not None:
            object.__setattr__(soil, '_kernel_params', sp)
    return sp


def _forces_fast(z, slip, skid, radius, width, lug_height, shearing_radius, deformation_radius,
                 soil, mean_normal_force, direction, activity, gravity, max_entry_angle,
                 sinkage_slip=None):
    from terrasim_ros.core._terramechanics_kernels import forces_kernel
    n = z.shape[0]
    s = _rows(slip, n)
    beta = _rows(skid, n)
    r = _rows(radius, n)
    b = _rows(width, n)
    h = _rows(lug_height, n)
    rs = _rows(shearing_radius, n)
    ri = _rows(deformation_radius, n)
    if s is None or beta is None or r is None or b is None or h is None or rs is None or ri is None:
        return None
    if direction is None:
        dr = _EMPTY
    else:
        dr = _rows(direction, n)
        if dr is None:
            return None
    if activity is None:
        ac = _EMPTY
    else:
        ac = _rows(activity, n)
        if ac is None:
            return None
    if sinkage_slip is None:
        ss = _EMPTY
    else:
        ss = _rows(sinkage_slip, n)
        if ss is None:
            return None
    w = mean_normal_force
    if w is None:
        mode, wb = 0, _EMPTY
    elif type(w) in _SCALARS:
        mode, wb = 1, np.full(1, float(w))
    elif type(w) is np.ndarray and w.dtype == np.float64 and w.ndim == 0:
        mode, wb = 1, np.full(1, float(w))
    elif type(w) is np.ndarray and w.dtype == np.float64 and w.shape == (n,):
        mode, wb = 2, w if w.flags.carray else np.array(w)
    else:
        return None
    out = np.empty((9, n))
    clamped = np.empty(n, dtype=bool)
    if forces_kernel(z, s, beta, r, b, h, rs, ri, _soil_params(soil), mode, wb, dr, ac, ss,
                     float(gravity), math.cos(max_entry_angle), _BETA_MAX, _U, _W, _FW, _REM,
                     out, clamped):
        return None
    res = object.__new__(WheelSoilForces)
    d = res.__dict__
    d.update(zip(_FORCE_FIELDS, out))
    d['clamped'] = clamped
    return res


def _wheel_soil_forces_reference(*, sinkage, slip, skid, radius, width, lug_height, shearing_radius,
                                 deformation_radius, soil, mean_normal_force=None, direction=None,
                                 activity=None, gravity=STANDARD_GRAVITY,
                                 max_entry_angle=DEFAULT_MAX_ENTRY_ANGLE,
                                 sinkage_slip=None) -> WheelSoilForces:
    """Vectorised numpy reference of :func:`wheel_soil_forces` (same arguments and result)."""
    z = np.asarray(sinkage, dtype=float)
    if z.ndim != 1:
        raise TerramechanicsInputError(f'wheel_soil_forces: sinkage must have shape (n,), got {z.shape}')
    n = z.shape[0]
    s = np.asarray(slip, dtype=float)
    beta = np.asarray(skid, dtype=float)
    r = np.asarray(radius, dtype=float)
    b = np.asarray(width, dtype=float)
    h = np.asarray(lug_height, dtype=float)
    rs = np.asarray(shearing_radius, dtype=float)
    ri = np.asarray(deformation_radius, dtype=float)
    if direction is not None:
        direction = np.asarray(direction, dtype=float)
    if activity is not None:
        activity = np.asarray(activity, dtype=float)
    if sinkage_slip is not None:
        sinkage_slip = np.asarray(sinkage_slip, dtype=float)
    named = (('sinkage', z), ('slip', s), ('skid', beta), ('radius', r), ('width', b),
             ('shearing_radius', rs), ('deformation_radius', ri), ('lug_height', h),
             ('mean_normal_force', mean_normal_force), ('direction', direction),
             ('activity', activity), ('sinkage_slip', sinkage_slip))
    _check_shapes(n, [item for item in named[1:] if item[1] is not None
                      and item[0] != 'mean_normal_force'])
    if not 0.0 < max_entry_angle <= 0.5 * math.pi:
        raise TerramechanicsInputError('wheel_soil_forces: max_entry_angle must be in (0, pi/2]')
    if n == 0:
        e = np.zeros(0)
        return WheelSoilForces(e, e, e, e, e, e, e, e, e, np.zeros(0, dtype=bool))
    # geometry must be positive (NaN fails this test too)
    if not min(r.min(), b.min(), rs.min(), ri.min()) > 0.0:
        for name, a in named[3:7]:
            if not a.min() > 0.0:
                raise TerramechanicsInputError(
                    f'wheel_soil_forces: {name} must be finite and > 0 m')
    if not h.min() >= 0.0:
        raise TerramechanicsInputError('wheel_soil_forces: lug_height must be finite and >= 0 m')

    s_raw, beta_raw = s, beta          # clipping below would hide an inf
    s = np.minimum(np.maximum(s, -1.0), 1.0)
    # geometry: clamp, and a positive stand-in (1e-100 m) where there is no
    # contact so every expression stays finite; those wheels are zeroed below.
    contact = z > 0.0
    z_max = r * (1.0 - math.cos(max_entry_angle))
    clamped = z > z_max
    zc = np.maximum(np.minimum(z, z_max), 1e-100)
    # theta1 = acos(1 - z/r) = 2 asin(sqrt(z / 2r)) (accurate for small z);
    # sqrt(z / 2r) = sin(theta1 / 2) = sin(theta_m)
    sin_m = np.sqrt(zc / (2.0 * r))
    tm = np.arcsin(sin_m)
    theta1 = 2.0 * tm
    # theta1' = acos((r - z)/R_i), same identity
    q = np.minimum(np.maximum((ri - r + zc) / (2.0 * ri), 0.0), 1.0)
    theta1p = 2.0 * np.arcsin(np.sqrt(q))
    # A, B (theta2 = 0, theta1 = 2 theta_m) and C = theta_m, without cancellation:
    # A = 2 sin(tm/2) (sin(3tm/2) - sin(tm/2)) / tm, B = (sin tm - 2 cos(3tm/2) sin(tm/2)) / tm
    sh = np.sin(0.5 * tm)
    x3 = 1.5 * tm
    s3h = np.sin(x3)
    two_inv_tm = 2.0 / tm
    A = sh * (s3h - sh) * two_inv_tm
    B = (0.5 * sin_m - np.cos(x3) * sh) * two_inv_tm
    C = tm
    depth_m = (s3h * sh) * (2.0 * r)                 # r (cos theta_m - cos theta1) [m]
    abs_s = np.abs(s if sinkage_slip is None
                   else np.minimum(np.maximum(sinkage_slip, -1.0), 1.0) + 0.0 * s)
    K_s = soil.k_phi if soil.k_c == 0.0 else soil.k_c / b + soil.k_phi
    sigma_m = K_s * depth_m ** (soil.n0 + soil.n1 * abs_s)
    tan_phi = math.tan(soil.friction_angle)
    c = soil.cohesion
    one_s = 1.0 - s
    j_m = rs * ((theta1p - tm) - one_s * (np.sin(theta1p) - sin_m))
    # D = sign(j)(1 - exp(-|j|/k)): -expm1(-|j|/k) carries the sign of j
    D = np.copysign(-np.expm1(np.abs(j_m) * (-1.0 / soil.k)), j_m)
    tau_m = (c + sigma_m * tan_phi) * D
    rA = r * A
    rsB = rs * B
    F_N = np.maximum(b * (rA * sigma_m + rsB * tau_m), 0.0) * contact

    # mean normal force coupling
    if mean_normal_force is None:
        w_bar = float(F_N.sum()) / n if n else 0.0
    else:
        w_bar = np.asarray(mean_normal_force, dtype=float)
        if w_bar.ndim == 0:
            w_bar = float(w_bar)
            if not math.isfinite(w_bar):
                raise TerramechanicsInputError('wheel_soil_forces: mean_normal_force is not finite')
        elif w_bar.shape != (n,) or not np.all(np.isfinite(w_bar)):
            raise TerramechanicsInputError(
                f'wheel_soil_forces: mean_normal_force must be a finite scalar or ({n},)')
    if isinstance(w_bar, float):
        if w_bar > _TINY_LOAD:
            delta = np.minimum(np.maximum((w_bar - F_N) * (1.0 / w_bar), -1.0), 1.0)
        else:
            delta = 0.0
    else:
        ok = w_bar > _TINY_LOAD
        delta = np.where(ok, np.clip((w_bar - F_N) / np.where(ok, w_bar, 1.0), -1.0, 1.0), 0.0)

    inv_A = 1.0 / A
    k1 = tan_phi * inv_A / r                          # tan(phi) / (r A)
    D_k1 = D * k1
    denom = np.maximum(1.0 + rsB * D_k1, 1e-6)
    load_term = F_N * k1 if soil.c_M == 0.0 else (1.0 + soil.c_M * delta) * F_N * k1
    M_R = (rs * rs * C) * D * (b * c + load_term) / denom
    # drawbar-pull slip correction (Eq. 16); with ``sinkage_slip`` given (an
    # engine's slip states) the fit identified in driving tests sees the
    # driving slip max(s, 0) only, as N does (docs/engine.md, "Braking")
    s_c = s if sinkage_slip is None else np.maximum(s, 0.0)
    corr = 1.0 + soil.c_P1 + soil.c_P2 * s_c
    if soil.c_P3 != 0.0:
        corr = corr * (1.0 + soil.c_P3 * delta)
    F_DP = (M_R * (A * A + B * B) * inv_A / (rs * C) - B * inv_A * F_N) * corr

    # Side force, Eq. 17-19 (notes' forms) by quadrature on the travel frame.
    # lateral mobilisation at node i: 1 - exp(-r (1-s)(theta1 - theta_i)|tan beta| / k_y);
    # em = exp(..) - 1 = -mobilisation (the sign is restored at the end).
    beta = np.minimum(np.maximum(beta, -_BETA_MAX), _BETA_MAX)
    alpha = (r * tm) * one_s * np.abs(np.tan(beta)) * (-1.0 / soil.k_y)
    em = np.expm1(alpha[:, None] * _REM)                          # (n, 2q)
    # shear part r b int (c + sigma tan phi) mob dtheta = r b theta_m (c em.W + sigma_m tan phi em.FW)
    sums = em @ _W_FW                                              # (n, 2)
    shear = (r * b) * (c * sums[:, 0] + (sigma_m * tan_phi) * sums[:, 1])
    # bulldozing part int R_b (r - h cos theta) mob dtheta with h = r g,
    # g = cos theta - cos theta1: R_b (r - h cos) = D1 r^2 g (c + kappa g)(1 - g cos theta),
    # kappa = rho grav D2 r / 2 (Eq. 19 as corrected in the notes)
    cos_n = np.cos(tm[:, None] * _U)
    g = cos_n - np.cos(theta1)[:, None]
    kappa = (0.5 * soil.density * gravity * soil_d2(soil)) * r
    kappa_col = kappa[:, None] if kappa.ndim else kappa
    bull = (g * (c + kappa_col * g) * (1.0 - g * cos_n) * em) @ _W
    side_neg = tm * (shear + (soil_d1(soil) * r * r) * bull)      # = -|F_S| (travel frame)

    scale = contact if direction is None else contact * direction
    # a fractional travel sense blends the two mirror images (d = +1, -1) of
    # the travel frame: F_DP and M_R change sign between them, the side force
    # (same in both for the same contact-frame skid d beta) does not, so it
    # takes the sign of the direction only
    scale_s = contact if direction is None else contact * np.where(direction < 0.0, -1.0, 1.0)
    if activity is not None:
        act = np.minimum(np.maximum(activity, 0.0), 1.0)
        scale = scale * act
        scale_s = scale_s * act
    F_S = np.copysign(side_neg, -beta) * scale_s + 0.0   # opposes the lateral velocity; + 0.0: no -0
    F_DP = F_DP * scale
    M_R = M_R * scale
    M_O = F_S * r
    # Non-finite input (NaN or inf in any argument) propagates into these
    # sums; then name the culprit instead of returning NaN.
    chk = F_N + F_DP + M_R + F_S + s_raw + beta_raw
    if activity is not None:
        chk = chk + activity           # clipped above, so an inf would be hidden
    if not math.isfinite(chk.sum()):
        _diagnose(named)
    zero = np.zeros(n)
    if M_O.shape != (n,):
        M_O = M_O + zero
    # A frozen dataclass __init__ sets ten fields through object.__setattr__;
    # filling the instance dict directly is equivalent and several times faster.
    out = object.__new__(WheelSoilForces)
    out.__dict__.update(
        normal=F_N, drawbar_pull=F_DP, resistance_moment=M_R, side=F_S, steering_moment=zero,
        overturning_moment=M_O, theta1=theta1 * contact, theta_m=tm * contact,
        theta1p=theta1p * contact, clamped=clamped)
    return out


def soil_d1(soil) -> float:
    """Eq. 19 factor D1 = cot X_c + tan(X_c + phi), X_c = pi/4 - phi/2 [-]."""
    x_c = 0.25 * math.pi - 0.5 * soil.friction_angle
    return 1.0 / math.tan(x_c) + math.tan(x_c + soil.friction_angle)


def soil_d2(soil) -> float:
    """Eq. 19 factor D2 = cot X_c + cot^2 X_c / cot phi [-]."""
    x_c = 0.25 * math.pi - 0.5 * soil.friction_angle
    cot_xc = 1.0 / math.tan(x_c)
    return cot_xc + cot_xc * cot_xc * math.tan(soil.friction_angle)


def _check_shapes(n, named):
    for name, a in named:
        if a.ndim != 0 and a.shape != (n,):
            raise TerramechanicsInputError(
                f'wheel_soil_forces: {name} must have shape ({n},) or be a scalar, got {a.shape}')


def _diagnose(named):
    """Slow path: name the first input with a non-finite element."""
    for name, a in named:
        if a is None:
            continue
        bad = np.flatnonzero(~np.isfinite(np.asarray(a, dtype=float).ravel()))
        if bad.size:
            raise TerramechanicsInputError(
                f'wheel_soil_forces: {name} has non-finite elements at {bad.tolist()}')
    raise TerramechanicsInputError('wheel_soil_forces: non-finite result from finite input '
                                   '(please report: this is a bug)')


def wheel_motion(*, v_contact, omega, radius, speed_epsilon=DEFAULT_SPEED_EPSILON) -> WheelMotion:
    """Slip, skid, travel sense and low-speed activity of n wheels.

    Args:
        v_contact: (n, 3) wheel-centre velocity [m/s] in the contact frame
            (x along the wheel heading, y left, z normal).
        omega: (n,) wheel spin rate [rad/s], positive = rolling forward.
        radius: (n,) or scalar: the radius of the slip definition [m].  For a
            lugged wheel pass the shearing radius r_s (Ding et al. define the
            slip of a lugged wheel with this equivalent radius; it is the
            radius that multiplies (1 - s) in the shear displacement of D).
        speed_epsilon: regularising speed [m/s] (> 0).

    Definitions (u = d v_x, a = d r omega, l = d v_y in the travel frame):
        d = +1 if r omega + v_x >= 0 else -1 (the larger of the wheel-surface
        and ground speeds sets the travel sense, so backward driving mirrors
        forward driving exactly);
        s = (a - u) / max(|a|, |u|, eps), clipped to [-1, 1]: this is
        (r w - v)/(r w) while driving and (r w - v)/v while braking, and goes
        linearly to 0 as both speeds drop below eps;
        beta = atan2(l, max(u, 0)) (in [-pi/2, pi/2]; 0 at rest);
        activity = w^2 / (w^2 + eps^2), w^2 = (r omega)^2 + v_x^2 + v_y^2: a
        smooth factor that takes the tangential soil forces to zero at rest
        (the steady-rolling model has a nonzero rolling resistance and
        resistance moment at s = 0, which must not act on a wheel at rest).
    All outputs are finite for finite input.

    Float64 arrays go to the compiled ``_terramechanics_kernels.motion_kernel``;
    :func:`_wheel_motion_reference` is the numpy reference (same results and errors).
    """
    v = v_contact
    w = omega
    if (type(v) is np.ndarray and type(w) is np.ndarray and v.dtype == np.float64
            and w.dtype == np.float64 and v.ndim == 2 and v.shape[1] == 3 and w.ndim == 1
            and w.shape[0] == v.shape[0] and type(speed_epsilon) in _SCALARS
            and speed_epsilon > 0):
        n = w.shape[0]
        r = _rows(radius, n)
        if r is not None:
            from terrasim_ros.core._terramechanics_kernels import motion_kernel
            if not v.flags.carray:
                v = np.array(v)
            if not w.flags.carray:
                w = np.array(w)
            out = np.empty((4, n))
            if not motion_kernel(v, w, r, float(speed_epsilon), out):
                res = object.__new__(WheelMotion)
                res.__dict__.update(slip=out[0], skid=out[1], direction=out[2], activity=out[3])
                return res
    return _wheel_motion_reference(v_contact=v_contact, omega=omega, radius=radius,
                                   speed_epsilon=speed_epsilon)


def _wheel_motion_reference(*, v_contact, omega, radius, speed_epsilon=DEFAULT_SPEED_EPSILON):
    """Vectorised numpy reference of :func:`wheel_motion` (same arguments and result)."""
    v = np.asarray(v_contact, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3:
        raise TerramechanicsInputError(f'wheel_motion: v_contact must have shape (n, 3), got {v.shape}')
    w = np.asarray(omega, dtype=float)
    if w.shape != (v.shape[0],):
        raise TerramechanicsInputError(
            f'wheel_motion: omega must have shape ({v.shape[0]},), got {w.shape}')
    r = np.asarray(radius, dtype=float)
    if r.ndim != 0 and r.shape != w.shape:
        raise TerramechanicsInputError(
            f'wheel_motion: radius must have shape ({w.shape[0]},) or be a scalar, got {r.shape}')
    if not math.isfinite(v.sum() + w.sum() + r.sum()):
        raise TerramechanicsInputError('wheel_motion: non-finite v_contact, omega or radius')
    if r.size and not r.min() > 0.0:
        raise TerramechanicsInputError('wheel_motion: radius must be > 0')
    if not speed_epsilon > 0:
        raise TerramechanicsInputError('wheel_motion: speed_epsilon must be > 0')
    rw = r * w
    vx = v[:, 0]
    vy = v[:, 1]
    # d = +1 where r omega + v_x >= 0 (the + 0.0 turns a -0.0 into +0.0)
    d = np.copysign(1.0, (rw + vx) + 0.0)
    a = d * rw
    u = d * vx
    den = np.maximum(np.maximum(np.abs(a), np.abs(u)), speed_epsilon)
    slip = np.minimum(np.maximum((a - u) / den, -1.0), 1.0)
    skid = np.arctan2(d * vy, np.maximum(u, 0.0))
    w2 = rw * rw + vx * vx + vy * vy
    act = w2 / (w2 + speed_epsilon * speed_epsilon)
    return WheelMotion(slip=slip, skid=skid, direction=d, activity=act)


def slip_and_skid(*, v_contact, omega, radius, speed_epsilon=DEFAULT_SPEED_EPSILON):
    """``(slip (n,), skid (n,))`` of :func:`wheel_motion` (travel frame).

    Pass ``wheel_motion(...).direction`` and ``.activity`` to
    :func:`wheel_soil_forces` as well: without them backward travel is
    treated as forward and the rolling-resistance terms act at rest.
    """
    m = wheel_motion(v_contact=v_contact, omega=omega, radius=radius, speed_epsilon=speed_epsilon)
    return m.slip, m.skid


def contact_wrench(forces: WheelSoilForces, radius) -> np.ndarray:
    """Eq. 30: the soil wrench on n wheels in the contact frame, (n, 6).

    Columns: force (F_DP, F_S, F_N) [N], moment (M_O - r F_S, -M_R + r F_DP,
    M_S) [N m] (the moment about the contact point of the soil moments given
    about the wheel centre).  ``radius`` [m] (n,) or scalar is the rim radius r.
    """
    f = forces
    n = f.normal.shape[0]
    r = _rows(radius, n)
    if r is not None:
        a = (f.drawbar_pull, f.side, f.normal, f.resistance_moment, f.steering_moment,
             f.overturning_moment)
        if all(type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (n,) for x in a):
            from terrasim_ros.core._terramechanics_kernels import wrench_kernel
            out = np.empty((n, 6))
            wrench_kernel(*[x if x.flags.carray else np.array(x) for x in a], r, out)
            return out
    return _contact_wrench_reference(forces, radius)


def _contact_wrench_reference(forces: WheelSoilForces, radius) -> np.ndarray:
    """Numpy reference of :func:`contact_wrench`."""
    r = np.asarray(radius, dtype=float)
    n = forces.normal.shape[0]
    out = np.empty((n, 6))
    out[:, 0] = forces.drawbar_pull
    out[:, 1] = forces.side
    out[:, 2] = forces.normal
    out[:, 3] = forces.overturning_moment - r * forces.side
    out[:, 4] = r * forces.drawbar_pull - forces.resistance_moment
    out[:, 5] = forces.steering_moment
    return out


def steady_state_sinkage(*, load, slip, soil, radius, width, lug_height, shearing_radius,
                         deformation_radius, max_entry_angle=DEFAULT_MAX_ENTRY_ANGLE,
                         xtol=1e-12):
    """The sinkage z [m] at which one wheel carries ``load`` [N] at ``slip`` (scalars).

    Solves ``F_N(z, s) = load`` with scipy's brentq on (0, z_max] (F_N does not
    depend on the skid angle nor on W_bar).  Raises ValueError if ``load <= 0``
    or the load exceeds what the wheel carries at the clamp sinkage
    ``r (1 - cos max_entry_angle)``.
    """
    from scipy.optimize import brentq

    if not (math.isfinite(load) and load > 0):
        raise ValueError(f'steady_state_sinkage: load must be a finite positive force, got {load}')
    z_max = radius * (1.0 - math.cos(max_entry_angle))

    def excess(z):
        f = wheel_soil_forces(
            sinkage=np.array([z]), slip=np.array([slip]), skid=np.zeros(1), radius=radius,
            width=width, lug_height=lug_height, shearing_radius=shearing_radius,
            deformation_radius=deformation_radius, soil=soil, mean_normal_force=load,
            max_entry_angle=max_entry_angle)
        return float(f.normal[0]) - load

    top = excess(z_max)
    if top < 0:
        raise ValueError(
            f'steady_state_sinkage: load {load} N exceeds the {top + load:.6g} N the wheel carries '
            f'at the largest valid sinkage {z_max:.6g} m (theta1 = {math.degrees(max_entry_angle):g} deg) '
            f'at slip {slip}')
    lo = z_max * 1e-12
    if excess(lo) > 0:
        return lo
    return brentq(excess, lo, z_max, xtol=xtol, rtol=4 * np.finfo(float).eps, maxiter=200)
