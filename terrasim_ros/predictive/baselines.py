"""Kinematic dead reckoning: the usual predictive-display baseline (no slip, no skid).

From the telemetry pose at ``t_tel``, integrate the unicycle
``xdot = v cos(psi), ydot = v sin(psi), psidot = w`` of the commanded twist
(``cmd_vel``) as the rover receives it (``stamp + uplink``, newest-wins, the
same command timeout as the rover) up to ``t_end``.  Exact per piece of
constant command (arcs), so no step size enters.
"""
from __future__ import annotations

import math
from typing import Sequence

from terrasim_ros.predictive.commands import TWIST, CommandEvent


def unicycle(x: float, y: float, psi: float, v: float, w: float, t: float) -> tuple:
    """Pose ``(x, y, psi)`` after ``t`` s of constant ``v`` m/s, ``w`` rad/s (exact arc)."""
    if abs(w) < 1e-12:
        return x + v * t * math.cos(psi), y + v * t * math.sin(psi), psi
    p1 = psi + w * t
    return x + v / w * (math.sin(p1) - math.sin(psi)), y - v / w * (math.cos(p1) - math.cos(psi)), p1


def dead_reckoning(x: float, y: float, psi: float, t_tel: float, t_end: float,
                   events: Sequence[CommandEvent], uplink: float, *, timeout: float = 0.5,
                   timeout_until: float = math.inf) -> tuple:
    """``(x, y, psi)`` at ``t_end`` from the pose at ``t_tel`` (twist commands only;
    before the first command, and after a timeout, the rover is taken to stand)."""
    tw = sorted(((e.stamp + uplink, e) for e in events if e.kind == TWIST), key=lambda p: p[0])
    v = w = 0.0
    last = -math.inf
    for a, e in tw:
        if a > t_tel:
            break
        v, w = e.values
        last = a
    if timeout > 0 and t_tel - last >= timeout and t_tel < timeout_until:
        v = 0.0
        w = 0.0
    t = t_tel
    pieces = [a for a in tw if t_tel < a[0] < t_end]
    for a, e in pieces + [(t_end, None)]:
        # a timeout inside the gap before this arrival
        if timeout > 0 and math.isfinite(last) and last + timeout < a and last + timeout < timeout_until:
            t_stop = max(t, last + timeout)
            x, y, psi = unicycle(x, y, psi, v, w, t_stop - t)
            t, v, w = t_stop, 0.0, 0.0
        x, y, psi = unicycle(x, y, psi, v, w, a - t)
        t = a
        if e is not None:
            v, w = e.values
            last = a
    return x, y, psi
