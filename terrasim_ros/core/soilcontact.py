"""Engine-side wheel-soil contact laws: plastic normal response and rest regularisation.

The terramechanics model (Eq. 16-20) gives the soil forces for a wheel that
is *sinking into* soil at the current sinkage (the loading curve).  Two
things it does not say, and which an engine needs, live here.

Plastic soil (unloading gives no energy back)
---------------------------------------------
Each wheel remembers ``z_max``, the deepest sinkage its soil has been pressed
to.  With the geometric sinkage ``z`` of this step:

* loading, ``z >= z_max``: the paper's forces at ``z`` (``z_max`` follows);
* unloading/reloading, ``z < z_max``: the normal force falls from the
  remembered peak ``F_max`` (the force carried when ``z_max`` was reached)
  along a steep straight unloading line

      F_N = clip(F_max - kappa F_max (z_max - z) / z_max + c zdot, 0, F_max)

  of stiffness ``kappa F_max / z_max`` (``kappa`` times the secant stiffness
  of the loading curve; contact is lost after the wheel rises by
  ``z_max / kappa``); the other forces are the paper's forces at ``z_max``
  (the rut the wheel has carved) scaled by ``F_N / F_N,paper(z_max)``.
  ``c`` is a viscous term on that elastic branch only,
  ``c = 2 zeta sqrt(k_u m_w)`` with ``m_w`` the rover mass per wheel and
  ``zdot`` the sinkage rate (> 0 sinking).  The energy stored on the elastic
  line is ``1 / kappa`` of the loading work at most, and damped, so a dropped
  rover does not bounce.
* the memory relaxes as the wheel passes over soil: after a step in which
  the wheel covers ``d = u dt`` of soil, ``u = |(v_x, v_y, r w)|`` the speed
  scale (centre travel and rim slip alike, the travel of the sinkage slip,
  so a wheel spinning in place excavates its rut and digs in),
  ``z_max <- z+ + (z_max - z+) exp(-d / L)`` with ``z+ = max(z, 0)`` (and
  ``F_max`` likewise toward the loading-curve force) and
  ``L = sqrt(z_max (2 r - z_max))`` (the length of the front half of the
  contact patch).  At rest (``d = 0``) the memory is permanent.

Rest regularisation: static friction (no creep, no sliding on slopes)
--------------------------------------------------------------------
At zero slip the paper's drawbar pull is a nonzero compaction resistance, and
slip itself is a ratio of two vanishing speeds, so at rest the Eq. 16-20
tangential forces are not defined physically.  With ``u = |(v_x, v_y, r w)|``
the wheel's speed scale in the contact frame (m/s), the tangential outputs
(``F_DP``, ``F_S``, ``M_R``, ``M_O``, ``M_S``) are blended

    F = w(u) F_paper + (1 - w(u)) F_stick,   w = S(u / (2 v_eps)),

with the C1 smoothstep ``S(t) = t^2 (3 - 2 t)`` on [0, 1]: the paper's
forces exactly above ``u = 2 v_eps`` and smoothly zero at rest.

``F_stick`` is *static friction*: an elasto-plastic spring-damper anchored
where the rim point touched the soil.  Each wheel keeps the tangential
displacement ``d = (d_x, d_y)`` (m, contact frame) of its contact point since
it stuck, integrated from the contact-point slip velocity
``v_s = (v_x - r w, v_y)``.  With the soil's shear strength over the contact
patch (Mohr-Coulomb, the Coulomb-like limit)

    F_lim = (c + sigma tan phi) A = c A + F_N tan phi,   A = b r theta1,

the spring stiffness is the initial slope of the Janosi-Hanamoto shear curve
``tau = tau_max (1 - exp(-j/k))`` (``F_lim / k`` along x, ``F_lim / k_y``
along y: the soil's own shear moduli), critically damped for the rover mass
per wheel ``m_w``:

    F_trial = -F_lim (d_x / k, d_y / k_y) - c_s v_s,   c_s = 2 sqrt(m_w F_lim / k),
    F_stick = F_trial  if |F_trial| <= F_lim,  else F_lim F_trial / |F_trial|  (sliding).

The displacement is integrated implicitly (``d + dt v_s`` at the new
velocity, so the spring is a damper ``c_s + dt F_lim / k`` in the engine's
linearly implicit step) and kept within the elastic range
(``|(d_x / k, d_y / k_y)| <= 1``: beyond it the contact slides and the anchor
moves along).  The anchor is released (``d = 0``) when the terramechanics
forces have fully taken over (``w = 1``) or the wheel leaves the soil, so it
re-forms at the next stop.  A wheel at rest on a slope of angle theta is held
with ``d_x = k sin(theta) m g / (nw F_lim)``, a few mm, without creeping; it
slides only where ``tan(theta) > tan(phi)``, i.e. where sand would too.
The moments about the wheel centre are those of a force at the contact point
(``M_R = r F_x``, ``M_O = r F_y``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from terrasim_ros.core._engine_kernels import _RUT_EXPONENT

__all__ = ['PlasticSoilContact', 'smoothstep', 'DEFAULT_V_EPS', 'DEFAULT_KAPPA',
           'DEFAULT_ZETA', 'DEFAULT_ZETA_STICK']

DEFAULT_V_EPS = 0.05      # m/s (paper forces exactly above a speed scale of 2 v_eps = 0.1 m/s)
DEFAULT_KAPPA = 30.0       # -, unloading stiffness / loading secant stiffness
DEFAULT_ZETA = 0.5      # -, damping ratio of the elastic branch
DEFAULT_ZETA_STICK = 1.0   # -, damping ratio of the static-friction spring


def smoothstep(t: np.ndarray) -> np.ndarray:
    """C1 smoothstep ``t^2 (3 - 2 t)`` of ``t`` clipped to [0, 1] (any shape)."""
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


@dataclass
class PlasticSoilContact:
    """Per-wheel soil memory and the plastic/regularised contact laws.

    ``radius`` (nw,) m, ``wheel_mass`` (nw,) kg (rover mass per wheel),
    ``friction`` tan(phi) (-), ``cohesion`` c (Pa), ``width`` (nw,) m (for the
    contact area), ``shear_modulus`` ``(k, k_y)`` (m).  State: ``z_max``,
    ``f_max`` (nw,) (plastic memory), ``anchor`` (nw, 2) m (static-friction
    displacement, contact frame).
    """
    radius: np.ndarray
    wheel_mass: np.ndarray
    friction: float
    cohesion: float = 0.0
    width: np.ndarray = None
    shear_modulus: tuple = (0.01, 0.01)
    kappa: float = DEFAULT_KAPPA
    zeta: float = DEFAULT_ZETA
    v_eps: float = DEFAULT_V_EPS
    zeta_stick: float = DEFAULT_ZETA_STICK
    z_max: np.ndarray = None

    def __post_init__(self):
        self.radius = np.asarray(self.radius, dtype=float).copy()
        self.wheel_mass = np.asarray(self.wheel_mass, dtype=float).copy()
        if self.z_max is None:
            self.z_max = np.zeros_like(self.radius)
        self.f_max = np.zeros_like(self.radius)
        self.width = (np.zeros_like(self.radius) if self.width is None
                      else np.asarray(self.width, dtype=float).copy())
        kx, ky = (float(v) for v in self.shear_modulus)
        if not (kx > 0.0 and ky > 0.0):
            raise ValueError(f'PlasticSoilContact: shear_modulus must be two positive lengths (m), '
                             f'got {self.shear_modulus!r}')
        self._inv_k = (1.0 / kx, 1.0 / ky)
        self.anchor = np.zeros((self.radius.shape[0], 2))

    def reset(self) -> None:
        """Fresh soil under every wheel (no memory, no static-friction anchor)."""
        self.z_max = np.zeros_like(self.radius)
        self.f_max = np.zeros_like(self.radius)
        self.anchor = np.zeros((self.radius.shape[0], 2))

    def effective_sinkage(self, z: np.ndarray) -> np.ndarray:
        """Sinkage (nw,) m at which the loading curve is evaluated: ``max(z, z_max)``."""
        return np.maximum(z, self.z_max)

    def plastic_normal(self, z, z_eff, fn_load, zdot, *, wheel_mass=None, f_max=None) -> np.ndarray:
        """Normal force (rows,) N of the plastic soil.

        ``z`` geometric sinkage, ``z_eff`` = max(z, z_max) (m), ``fn_load`` the
        loading-curve normal force at ``z_eff`` (N), ``zdot`` sinkage rate (m/s).
        On the loading branch (``z >= z_max``) it is ``max(fn_load, F_max)``;
        below, the unloading line through the peak ``(z_max, F_pk)``,
        ``F_pk = max(F_max, fn_load)``, with stiffness ``kappa F_pk / z_max``
        plus the elastic-branch damping, clipped to ``[0, F_pk]``.  Both
        branches meet at ``z_max``, so the force is continuous in ``z`` even
        when the remembered ``F_max`` and the loading curve's force at
        ``z_max`` differ (they do while the memory relaxes over travel, or
        when the slip states change the loading curve).  ``wheel_mass`` and
        ``f_max`` override the per-wheel values (for stacked rows).
        """
        mw = self.wheel_mass if wheel_mass is None else wheel_mass
        fm = self.f_max if f_max is None else f_max
        unloading = (z < z_eff) & (z_eff > 0.0) & (fm > 0.0)
        zs = np.where(z_eff > 0.0, z_eff, 1.0)
        fs = np.maximum(np.where(fm > 0.0, fm, 1.0), fn_load)
        k_u = self.kappa * fs / zs
        c = 2.0 * self.zeta * np.sqrt(k_u * mw)
        f_el = np.clip(fs - k_u * (z_eff - z) + c * zdot, 0.0, fs)
        return np.where(unloading, f_el, np.where(z_eff > 0.0, np.maximum(fn_load, fm), 0.0))

    def commit(self, z, z_eff, fn_load, travel) -> None:
        """Update the memory after a step with sinkage ``z``, ``z_eff`` (m), the
        loading-curve normal force at ``z_eff`` (N) and the soil the wheel
        passed, ``u dt`` (m, the speed scale times the step): loading moves the
        peak ``(z_max, F_max)``; the peak force is the one the step carried
        there, ``max(F_max, F_load)`` (:meth:`plastic_normal`); travel relaxes
        it toward fresh soil at the current sinkage (``z_max -> z``, ``F_max ->
        F_load``) over the contact-patch length."""
        normal = fn_load
        loading = z >= self.z_max
        z_new = np.maximum(z_eff, 0.0)
        f_new = np.maximum(self.f_max, normal)
        zp = np.maximum(z, 0.0)
        # On the elastic branch the stiff unloading line holds z just below
        # z_max; fresh soil carries that load at a smaller sinkage, so relax
        # toward it (loading curve ~ z^(1/0.8)), else a rolling wheel would
        # creep out of an old rut over tens of metres.
        unloading = ~loading & (z_new > 0.0)
        ratio = np.maximum(1.0 - self.kappa * (z_new - zp) / np.where(z_new > 0.0, z_new, 1.0), 0.0)
        zp = np.where(unloading, np.minimum(zp, z_new * ratio ** _RUT_EXPONENT), zp)
        length = np.sqrt(np.maximum(z_new * (2.0 * self.radius - z_new), 1e-12))
        k = np.exp(-travel / length)
        self.z_max = zp + (z_new - zp) * k
        self.f_max = np.where(self.z_max > 0.0, normal + (f_new - normal) * k, 0.0)

    def blend_weight(self, speed_scale) -> np.ndarray:
        """``w(u)`` (nw,): 1 = the paper's tangential forces, 0 = stick (at rest)."""
        return smoothstep(speed_scale / (2.0 * self.v_eps))

    def friction_limit(self, normal, theta1, width, radius) -> np.ndarray:
        """Shear strength of the contact patch ``c A + F_N tan(phi)`` (rows,) N with
        ``A = b r theta1`` (m^2) from the normal force (N), entry angle (rad), width
        and radius (m) (all (rows,))."""
        return self.cohesion * width * radius * theta1 + self.friction * np.maximum(normal, 0.0)

    def stick_forces(self, anchor_x, anchor_y, slip_velocity_x, slip_velocity_y, limit, dt,
                     *, wheel_mass=None):
        """Static-friction forces ``(fx, fy)`` (rows,) N at the contact point.

        ``anchor_x``, ``anchor_y``: displacement since sticking (m) at the start of
        the step; ``slip_velocity_*``: contact-point slip velocity (m/s), contact
        frame; ``limit``: :meth:`friction_limit` (N); ``dt`` (s).  The spring acts on
        the implicitly integrated displacement ``d + dt v_s``; the total force is
        capped at ``limit`` (sliding).  ``wheel_mass`` overrides the per-wheel
        values (stacked rows).
        """
        mw = self.wheel_mass if wheel_mass is None else wheel_mass
        ikx, iky = self._inv_k
        kx = limit * ikx
        ky = limit * iky
        fx = -kx * (anchor_x + dt * slip_velocity_x) - 2.0 * self.zeta_stick * np.sqrt(kx * mw) * slip_velocity_x
        fy = -ky * (anchor_y + dt * slip_velocity_y) - 2.0 * self.zeta_stick * np.sqrt(ky * mw) * slip_velocity_y
        mag2 = fx * fx + fy * fy
        lim2 = limit * limit
        scale = np.where(mag2 > lim2, limit / np.sqrt(np.where(mag2 > 0.0, mag2, 1.0)), 1.0)
        return fx * scale, fy * scale

    def commit_anchor(self, slip_velocity_x, slip_velocity_y, dt, released) -> None:
        """Advance the anchors (nw,) by the new contact-point slip velocity (m/s) over
        ``dt`` (s), keep them in the elastic range, and release (zero) them where
        ``released`` (nw,) bool (terramechanics fully in charge, or no contact)."""
        ax = self.anchor[:, 0] + dt * slip_velocity_x
        ay = self.anchor[:, 1] + dt * slip_velocity_y
        ikx, iky = self._inv_k
        e = np.sqrt((ax * ikx) ** 2 + (ay * iky) ** 2)
        scale = np.where(e > 1.0, 1.0 / np.where(e > 0.0, e, 1.0), 1.0) * (~released)
        self.anchor = np.stack([ax * scale, ay * scale], axis=1)
