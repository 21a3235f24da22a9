"""Command handling of the simulator node, without ROS: validation, clamping, newest-wins.

The node receives commands from three topics (``cmd_vel``,
``wheel_velocity_controller/commands``, ``steering_position_controller/commands``)
in its physics thread (taken at the start of each publish period,
:mod:`terrasim_ros.node_polled`) and applies them there at step boundaries.
This module holds the logic in between, as plain Python so it is tested
without rclpy:

- :func:`check_twist` and :func:`check_array_command` validate one message the
  way ros2_control's forward command controller does (a wrong length or a
  non-finite entry rejects the whole message; values beyond the joint limits
  are clamped);
- :class:`CommandMux` keeps the newest accepted command across all sources and
  tells the physics thread when a ``cmd_vel`` command has timed out.  As in
  ros2_control, the timeout is diff_drive_controller's (``cmd_vel`` only):
  wheel and steering arrays hold until the next command, like
  forward_command_controller's.

Times are simulation times in seconds (the node stamps each command with the
simulation time at which it arrived, so a paused simulation never times out).
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

TWIST = 'twist'
WHEELS = 'wheels'
STEERING = 'steering'


class CommandError(ValueError):
    """A command message that is rejected as a whole; the message says why."""


@dataclass(frozen=True)
class Command:
    """One accepted command.

    ``kind`` is ``'twist'`` (``values`` = (v_x m/s, w_z rad/s) in the base
    frame), ``'wheels'`` (wheel spin rates, rad/s, shape (nw,), in the model's
    wheel order) or ``'steering'`` (steering angles, rad, shape (ns,), in the
    model's steering order).  ``stamp`` is the simulation time of arrival (s).
    """

    kind: str
    values: tuple
    stamp: float
    source: str
    clamped: int = 0


def check_twist(linear_x: float, angular_z: float, *, source: str = 'cmd_vel') -> tuple:
    """Return ``(v_x, w_z)`` as floats, or raise CommandError for a non-finite entry."""
    vx = float(linear_x)
    wz = float(angular_z)
    bad = [name for name, v in (('linear.x', vx), ('angular.z', wz)) if not math.isfinite(v)]
    if bad:
        raise CommandError(f'{source}: non-finite {", ".join(bad)} ({vx}, {wz}); message rejected')
    return vx, wz


def twist_limits(wheel_xy, radius, max_speed) -> tuple:
    """``(max_vx m/s, max_wz rad/s)`` beyond which every wheel is saturated anyway.

    ``wheel_xy`` (nw, 2) nominal wheel positions in the base frame (m),
    ``radius`` and ``max_speed`` (nw,) (m, rad/s).  A twist clamped to these
    bounds drives the rover exactly as the unclamped one would (the motors
    clip each wheel to ``max_speed``), but keeps every product finite.
    """
    v = np.asarray(max_speed, dtype=float) * np.asarray(radius, dtype=float)
    y = np.abs(np.asarray(wheel_xy, dtype=float)[:, 1])
    max_vx = float(np.max(v)) * 2.0
    off = y > 1e-6
    max_wz = float(np.max(v[off] / y[off])) * 2.0 if off.any() else 100.0
    return max_vx, max_wz


def clamp_twist(vx: float, wz: float, max_vx: float, max_wz: float) -> tuple:
    """``((vx, wz), n_clamped)`` with ``|vx| <= max_vx`` and ``|wz| <= max_wz`` (finite input)."""
    cx = min(max(vx, -max_vx), max_vx)
    cz = min(max(wz, -max_wz), max_wz)
    return (cx, cz), int(cx != vx) + int(cz != wz)


def check_array_command(data: Sequence[float], *, names: Sequence[str], lower: np.ndarray,
                        upper: np.ndarray, order: Optional[np.ndarray] = None,
                        source: str = 'commands', unit: str = '') -> tuple:
    """Validate and clamp one Float64MultiArray command.

    ``data`` is in the order of ``names`` (the ``wheel_joints`` or
    ``steering_joints`` parameter, length n); ``lower``/``upper`` (n,) are the
    limits in that same order.  ``order`` (n,) maps message index i to model
    index ``order[i]`` (identity when None).  Returns ``(values, n_clamped)``
    with ``values`` (n,) in model order.  Raises CommandError for a wrong length
    or a non-finite entry, naming the element and joint.
    """
    n = len(names)
    arr = np.asarray(data, dtype=float).ravel()
    if arr.shape[0] != n:
        raise CommandError(
            f'{source}: expected {n} values (one per joint: {", ".join(names)}), '
            f'got {arr.shape[0]}; message rejected')
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise CommandError(
            f'{source}: element {i} ({names[i]}) is {arr[i]}, not finite; message rejected')
    clipped = np.clip(arr, lower, upper)
    n_clamped = int(np.count_nonzero(clipped != arr))
    if order is not None:
        out = np.empty(n)
        out[np.asarray(order)] = clipped
        clipped = out
    return clipped, n_clamped


@dataclass
class CommandMux:
    """Newest-wins command slot shared by the subscription threads and the physics thread.

    ``timeout`` (s of simulation time; 0 disables it): when the newest
    command is a twist (``cmd_vel``) and nothing newer has arrived for that
    long, :meth:`poll` reports the timeout once, and the physics thread
    commands the wheels to stop while steering holds.  A newest command that
    is a wheel or steering array never times out (it holds).
    """

    timeout: float = 0.5
    accepted: int = 0
    rejected: int = 0
    clamped: int = 0
    last: Optional[Command] = None
    last_error: str = ''
    _pending: Optional[Command] = None
    _timed_out: bool = True
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def submit(self, command: Command) -> None:
        """Store an accepted command; it replaces any command not yet applied."""
        with self._lock:
            self._pending = command
            self.last = command
            self.accepted += 1
            self.clamped += command.clamped

    def reject(self, error: str) -> None:
        """Count a rejected message (``error`` is kept for diagnostics)."""
        with self._lock:
            self.rejected += 1
            self.last_error = error

    def clear(self) -> None:
        """Forget every command (used by reset: the rover is at rest afterwards)."""
        with self._lock:
            self._pending = None
            self.last = None
            self._timed_out = True

    def poll(self, now: float) -> tuple:
        """Return ``(command or None, timed_out_now)`` for the physics thread.

        ``command`` is the newest command not yet applied; ``timed_out_now``
        is True exactly once, at the first poll at which the newest command is
        a twist older than ``timeout``.
        """
        with self._lock:
            command, self._pending = self._pending, None
            if command is not None:
                self._timed_out = False
            timed_out = False
            last = self.last
            if (not self._timed_out and self.timeout > 0.0 and last is not None
                    and last.kind == TWIST and now - last.stamp >= self.timeout):
                self._timed_out = True
                timed_out = True
            return command, timed_out

    def age(self, now: float) -> float:
        """Simulation seconds since the newest command (inf when there was none)."""
        last = self.last
        return math.inf if last is None else max(0.0, now - last.stamp)


def type_mismatch_warnings(topic: str, expected: str, publishers, seen: set) -> list:
    """Warnings for publishers on ``topic`` whose type is not ``expected`` (each once).

    ``publishers``: iterable of ``(node_namespace, node_name, type_name)``;
    ``seen`` (mutated) holds the publishers already warned about.  DDS never
    matches endpoints of different types, so without this a TwistStamped
    publisher against a Twist subscription moves nothing and says nothing.
    Type names as rclpy's graph API gives them (``geometry_msgs/msg/Twist``).
    """
    out = []
    for ns, name, type_name in publishers:
        key = (ns, name, type_name)
        if type_name == expected or key in seen:
            continue
        seen.add(key)
        node = (ns.rstrip('/') + '/' + name) if name else '(unknown node)'
        hint = ''
        if {type_name, expected} == {'geometry_msgs/msg/Twist', 'geometry_msgs/msg/TwistStamped'}:
            hint = (f'; set the parameter cmd_vel_stamped:={str(type_name.endswith("Stamped")).lower()}'
                    ' (or change the publisher)')
        out.append(f'{topic}: {node} publishes {type_name} but this node subscribes '
                   f'{expected}: its messages are not received{hint}')
    return out


def qos_mismatch_warnings(topic: str, reliable: bool, publishers, seen: set) -> list:
    """Warnings for publishers on ``topic`` that a ``reliable`` subscription never hears (each once).

    ``publishers``: iterable of ``(node_namespace, node_name, best_effort)``
    (``best_effort``: the publisher offers BEST_EFFORT reliability); a
    RELIABLE subscription is not matched with a BEST_EFFORT publisher (the
    only way a VOLATILE, KEEP_LAST subscription can be incompatible).
    ``seen`` (mutated) holds the publishers already warned about.
    """
    out = []
    if not reliable:
        return out
    for ns, name, best_effort in publishers:
        key = (topic, ns, name)
        if not best_effort or key in seen:
            continue
        seen.add(key)
        node = (ns.rstrip('/') + '/' + name) if name else '(unknown node)'
        out.append(f'{topic}: {node} publishes BEST_EFFORT but this node subscribes RELIABLE '
                   '(incompatible QoS): its messages are not received; publish RELIABLE')
    return out
