"""Command mapping and limits: where a body twist becomes wheel speeds and steering angles.

Two ideas live here, both free of the engine's state:

* :class:`TwistLimiter` -- velocity, acceleration and jerk limits on a
  commanded body twist ``(v_x, w_z)``, applied once per engine step, with the
  semantics of ros2_controllers' ``diff_drive_controller`` speed limiter
  (``linear.x.max_velocity``, ``max_acceleration``, ``max_deceleration``,
  ``max_jerk``; likewise ``angular.z``).  A limit of ``inf`` (or 0 in a rover
  file, meaning "none") switches that limit off.  Raw wheel-speed arrays
  bypass it, as they bypass diff_drive_controller in ros2_control.
* :func:`twist_to_wheels` -- the kinematic map of a body twist to wheel spin
  rates and steering angles through the zero-slip rolling radius ``r_s``
  (the shearing radius of the wheel-soil model: at zero slip the wheel
  advances ``r_s w`` per unit time), so the commanded speed is the driven
  speed at zero slip.

Units: m/s, rad/s, m/s^2, rad/s^2, m/s^3, rad/s^3, rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ['AxisLimits', 'TwistLimiter', 'twist_to_wheels']


@dataclass(frozen=True)
class AxisLimits:
    """Limits of one twist axis: ``max_velocity`` (m/s or rad/s),
    ``max_acceleration`` (speeding up, m/s^2 or rad/s^2), ``max_deceleration``
    (slowing toward zero; ``None`` = ``max_acceleration``), ``max_jerk``
    (m/s^3 or rad/s^3).  ``math.inf`` = no limit."""
    max_velocity: float = math.inf
    max_acceleration: float = math.inf
    max_deceleration: float = None
    max_jerk: float = math.inf

    def __post_init__(self):
        if self.max_deceleration is None:
            object.__setattr__(self, 'max_deceleration', self.max_acceleration)
        for name in ('max_velocity', 'max_acceleration', 'max_deceleration', 'max_jerk'):
            v = getattr(self, name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise ValueError(f'AxisLimits: {name} must be a number, got {v!r}') from None
            if math.isnan(v) or v <= 0.0:
                raise ValueError(f'AxisLimits: {name} must be > 0 (inf = no limit), got {v!r}')
            object.__setattr__(self, name, v)

    @property
    def unlimited(self) -> bool:
        """True if no acceleration or jerk limit applies (velocity may still be capped)."""
        return math.isinf(self.max_acceleration) and math.isinf(self.max_deceleration) \
            and math.isinf(self.max_jerk)


class TwistLimiter:
    """Rate limiter of a body twist ``(v_x, w_z)``, stepped at the engine rate.

    ``TwistLimiter(linear: AxisLimits, angular: AxisLimits, dt)``.  :meth:`step`
    moves the output one step ``dt`` (s) toward the target: first the target
    is clipped to ``max_velocity``; then the change of acceleration is limited
    by ``max_jerk``, the acceleration by ``max_acceleration`` (away from zero)
    or ``max_deceleration`` (toward zero), as diff_drive_controller's
    ``SpeedLimiter`` does; with a jerk limit the acceleration is also reduced
    in time to arrive at the target without overshoot (a trapezoidal
    acceleration profile).  State: ``value`` (2,) and ``rate`` (2,).
    """

    def __init__(self, linear: AxisLimits, angular: AxisLimits, dt: float):
        self.linear, self.angular, self.dt = linear, angular, float(dt)
        ax = (linear, angular)
        self._vmax = np.array([a.max_velocity for a in ax])
        self._acc = np.array([a.max_acceleration for a in ax])
        self._dec = np.array([a.max_deceleration for a in ax])
        self._jerk = np.array([a.max_jerk for a in ax])
        self.value = np.zeros(2)
        self.rate = np.zeros(2)
        self.target = np.zeros(2)

    @property
    def unlimited(self) -> bool:
        return self.linear.unlimited and self.angular.unlimited

    def reset(self, value=(0.0, 0.0)) -> None:
        """Output ``value`` (2,) at rest (zero rate); target = value."""
        self.value = np.array(value, dtype=float)
        self.rate = np.zeros(2)
        self.target = self.value.copy()

    def set_target(self, vx: float, wz: float) -> None:
        """Target twist (m/s, rad/s), clipped to the velocity limits."""
        self.target = np.clip(np.array([vx, wz], dtype=float), -self._vmax, self._vmax)

    @property
    def settled(self) -> bool:
        """True when the output equals the target at zero rate."""
        return bool(np.all(self.value == self.target) and np.all(self.rate == 0.0))

    def step(self) -> np.ndarray:
        """Advance one ``dt``; returns the limited twist (2,) (a new array)."""
        dt = self.dt
        v, a, tgt = self.value, self.rate, self.target
        err = tgt - v
        # deceleration limit while the speed moves toward zero, acceleration limit otherwise
        amax = np.where(v * err < 0.0, self._dec, self._acc)
        # with a jerk limit, |a| <= sqrt(2 J |err|) lets the acceleration be
        # brought back to zero by the time the target is reached
        with np.errstate(invalid='ignore'):
            a_lim = np.minimum(amax, np.sqrt(2.0 * self._jerk * np.abs(err)))
        a_new = np.clip(np.clip(err / dt, -a_lim, a_lim), a - self._jerk * dt, a + self._jerk * dt)
        v_new = v + a_new * dt
        # arrive: never pass the target (then at rest on it)
        done = (err == 0.0) | ((tgt - v_new) * err <= 0.0)
        self.value = np.where(done, tgt, v_new)
        self.rate = np.where(done, 0.0, a_new)
        return self.value.copy()


def twist_to_wheels(vx: float, wz: float, *, wheel_xy, rolling_radius, drive: str,
                    steer_xy, wheel_steer, steer_sign, heading_twist=None):
    """Wheel spin rates (nw,) rad/s and steering angles (ns,) rad for a body twist.

    ``wheel_xy`` (nw, 2) and ``steer_xy`` (ns, 2) m: wheel and steering-axis
    positions in the base frame at the nominal pose; ``rolling_radius`` (nw,)
    m: the zero-slip rolling radius ``r_s``; ``wheel_steer`` (nw,) int: the
    steering joint of each wheel (-1 = none); ``steer_sign`` (ns,) +-1: sign
    of each steering joint's axis along base z.

    Skid steer: wheel ``i`` at ``(x_i, y_i)`` spins at ``(vx - wz y_i) / r_s``.
    Explicit steering: each steered wheel points along its hub velocity
    ``(vx - wz y, wz x)`` (turned by 180 deg with reversed spin when that is
    closer) and spins at ``|v| / r_s``; unsteered wheels as skid steer.
    ``heading_twist`` ``(vx, wz)``: point the steered wheels for this twist
    instead (the target of a ramp, so the wheels steer once, not along the
    ramp) and spin them at the hub velocity of ``(vx, wz)`` projected on
    that heading.
    """
    x, y = wheel_xy[:, 0], wheel_xy[:, 1]
    speeds = (vx - wz * y) / rolling_radius
    ns = steer_xy.shape[0]
    angles = np.zeros(ns)
    if drive == 'explicit_steering' and ns:
        hvx, hwz = (vx, wz) if heading_twist is None else (float(heading_twist[0]),
                                                             float(heading_twist[1]))
        sx, sy = steer_xy[:, 0], steer_xy[:, 1]
        ang = np.arctan2(hwz * sx, hvx - hwz * sy)
        flip = np.abs(ang) > 0.5 * math.pi
        ang = np.where(flip, ang - np.copysign(math.pi, ang), ang)
        sign = np.where(flip, -1.0, 1.0)
        angles = ang * steer_sign
        for k in range(speeds.shape[0]):
            j = wheel_steer[k]
            if j >= 0:
                hx, hy = vx - wz * y[k], wz * x[k]
                if heading_twist is None:
                    speeds[k] = sign[j] * math.hypot(hx, hy) / rolling_radius[k]
                else:
                    speeds[k] = (hx * math.cos(ang[j]) + hy * math.sin(ang[j])) / rolling_radius[k]
    return speeds, angles
