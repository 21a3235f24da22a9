"""Actuators of the engine: wheel-speed PI motors and steering position loops.

Both are discrete controllers sampled once per engine step of ``dt`` seconds;
they read the joint state at the start of the step and return a joint torque
held constant over the step (zero-order hold), as a motor driver would.

Wheel motors (one per wheel, arrays ``(nw,)``)::

    w_ref = clip(w_cmd, -max_speed, max_speed)              rad/s
    e     = w_ref - w                                        rad/s
    u     = kp e + ki I                                      N m
    tau   = clip(u, -max_torque, max_torque)                 N m
    tau   = clip(tau, lo(w), hi(w))                          speed governor:
            hi(w) = s (max_speed - w), s = g up to max_speed, BRAKE_RATIO g
            beyond, g = max_torque / (SPEED_BAND max_speed); lo(w) = -hi(-w):
            never driven past max_speed, held within 0.1 % of it when back-driven
    I    += e dt      unless saturated and e drives further into saturation

The integral is also clamped so that ``|ki I| <= max_torque`` (anti-windup).
Each controller also returns its local derivatives (``-d tau / d w`` = kp
for a motor that is not saturated, 0 when it is; ``-d tau/d q`` = kp and
``-d tau / d qdot`` = kd for a steering servo): the engine's linearly implicit
integrator uses them so that stiff loops stay stable at any step size.

Steering joints (arrays ``(ns,)``): the commanded angle is clipped to
``[lower, upper]``, a reference slews toward it at most ``max_rate`` rad/s,
and a PD loop ``tau = kp (q_ref - q) + kd (qdot_ref - qdot)`` clipped to
``max_torque`` drives the joint.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from terrasim_ros.core._implicit_kernels import BRAKE_RATIO

__all__ = ['WheelMotors', 'SteeringServos', 'SPEED_BAND', 'BRAKE_RATIO']

#: Speed governor of the wheel motors (a voltage-limited drive's back-EMF
#: line): the torque that drives a wheel faster falls linearly from
#: ``max_torque`` at ``(1 - SPEED_BAND) max_speed`` to 0 at ``max_speed`` and
#: brakes beyond it (slope ``max_torque / (SPEED_BAND max_speed)`` below
#: ``max_speed``, ``BRAKE_RATIO`` times that beyond), so a motor never drives
#: its wheel past ``max_speed`` and, while its braking torque lasts, holds a
#: back-driven wheel within ``SPEED_BAND / BRAKE_RATIO`` (0.1 %) of it.
SPEED_BAND = 0.1


@dataclass
class WheelMotors:
    """Wheel-speed PI controllers with torque/speed limits and anti-windup.

    ``kp`` (N m s/rad), ``ki`` (N m/rad), ``max_torque`` (N m), ``max_speed``
    (rad/s): (nw,).
    ``integral`` (rad): the integrated speed error, the controller's state.
    """
    kp: np.ndarray
    ki: np.ndarray
    max_torque: np.ndarray
    max_speed: np.ndarray
    dt: float
    integral: np.ndarray = None

    def __post_init__(self):
        self.kp = np.asarray(self.kp, dtype=float).copy()
        self.ki = np.asarray(self.ki, dtype=float).copy()
        self.max_torque = np.asarray(self.max_torque, dtype=float).copy()
        self.max_speed = np.asarray(self.max_speed, dtype=float).copy()
        with np.errstate(divide='ignore'):
            self._i_max = np.where(self.ki > 0, self.max_torque / np.where(self.ki > 0, self.ki, 1.0), 0.0)
        if self.integral is None:
            self.integral = np.zeros_like(self.kp)

    def reset(self) -> None:
        """Zero the integrators."""
        self.integral[:] = 0.0

    def hold(self, torque: np.ndarray) -> None:
        """Preset the integrators so that at zero speed error each motor gives
        ``torque`` (nw,) N m (clipped to ``max_torque``; motors with ``ki = 0``
        get 0): used when the rover is set down holding its wheels."""
        t = np.clip(np.asarray(torque, dtype=float), -self.max_torque, self.max_torque)
        self.integral = np.where(self.ki > 0, t / np.where(self.ki > 0, self.ki, 1.0), 0.0)

    def torque(self, command: np.ndarray, speed: np.ndarray, *, update: bool = True):
        """``(tau (nw,) N m, damping (nw,) N m s/rad)`` for commanded and measured
        spin rates (nw,) rad/s; ``damping = -d tau / d speed``.

        With ``update`` the integrator advances by one step ``dt``.
        """
        n = self.kp.shape[0]
        if (type(command) is np.ndarray and type(speed) is np.ndarray
                and command.dtype == np.float64 and speed.dtype == np.float64
                and command.shape == (n,) and speed.shape == (n,)):
            from terrasim_ros.core._engine_kernels import motor_kernel
            integral = np.array(self.integral, dtype=float).reshape(n)
            tau = np.empty(n)
            damping = np.empty(n)
            # the PI law of _torque_reference as one scalar loop (compiled; plain
            # Python without numba)
            motor_kernel(np.ascontiguousarray(command), np.ascontiguousarray(speed), self.kp,
                         self.ki, self.max_torque, self.max_speed, self._i_max, integral,
                         float(self.dt), bool(update), SPEED_BAND, tau, damping)
            if update:
                self.integral = integral
            return tau, damping
        return self._torque_reference(command, speed, update=update)

    def _torque_reference(self, command, speed, *, update: bool = True):
        """The numpy formulation of :meth:`torque` (any broadcastable inputs)."""
        ref = np.clip(command, -self.max_speed, self.max_speed)
        err = ref - speed
        u = self.kp * err + self.ki * self.integral
        tau = np.clip(u, -self.max_torque, self.max_torque)
        saturated = u != tau
        damp = np.where(saturated, 0.0, self.kp)
        g = self.max_torque / (SPEED_BAND * self.max_speed)
        s_hi = np.where(speed <= self.max_speed, g, BRAKE_RATIO * g)
        s_lo = np.where(speed >= -self.max_speed, g, BRAKE_RATIO * g)
        hi = s_hi * (self.max_speed - speed)
        lo = -s_lo * (self.max_speed + speed)
        up, down = tau > hi, tau < lo
        damp = np.where(up, np.where(hi > -self.max_torque, s_hi, 0.0), damp)
        damp = np.where(down & ~up, np.where(lo < self.max_torque, s_lo, 0.0), damp)
        tau = np.where(up, np.maximum(hi, -self.max_torque),
                       np.where(down, np.minimum(lo, self.max_torque), tau))
        saturated = saturated | up | down
        if update:
            windup = saturated & (err * u > 0.0)
            new = self.integral + np.where(windup, 0.0, err * self.dt)
            self.integral = np.clip(new, -self._i_max, self._i_max)
        return tau, damp


@dataclass
class SteeringServos:
    """Steering-joint position loops with angle, rate and torque limits.

    ``lower``, ``upper`` (rad), ``max_rate`` (rad/s), ``kp`` (N m/rad), ``kd``
    (N m s/rad), ``max_torque`` (N m): (ns,).  ``reference`` (rad): the rate-limited set point (state).
    """
    lower: np.ndarray
    upper: np.ndarray
    max_rate: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    max_torque: np.ndarray
    dt: float
    reference: np.ndarray = None

    def __post_init__(self):
        for name in ('lower', 'upper', 'max_rate', 'kp', 'kd', 'max_torque'):
            setattr(self, name, np.asarray(getattr(self, name), dtype=float).copy())
        if self.reference is None:
            self.reference = np.zeros_like(self.kp)

    def reset(self, position: np.ndarray) -> None:
        """Put the rate-limited reference at the current joint positions (ns,) rad."""
        self.reference = np.clip(np.asarray(position, dtype=float), self.lower, self.upper)

    def torque(self, command: np.ndarray, position: np.ndarray, velocity: np.ndarray,
               *, update: bool = True):
        """``(tau, stiffness, damping)`` (ns,) for commanded angles and joint state (ns,):
        torques N m, ``-d tau/d q`` N m/rad, ``-d tau/d qdot`` N m s/rad.

        With ``update`` the reference slews toward the command by one step.
        """
        target = np.clip(command, self.lower, self.upper)
        step = np.clip(target - self.reference, -self.max_rate * self.dt, self.max_rate * self.dt)
        ref = self.reference + step
        ref_rate = step / self.dt
        u = self.kp * (ref - position) + self.kd * (ref_rate - velocity)
        tau = np.clip(u, -self.max_torque, self.max_torque)
        free = u == tau
        if update:
            self.reference = ref
        return tau, np.where(free, self.kp, 0.0), np.where(free, self.kd, 0.0)
