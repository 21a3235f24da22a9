"""Mobility state of the rover: what the physics says it is doing.

Where the terrain or soil forbids a motion, the engine shows it physically
(wheels spin in place, the body slides, the rover tips over); this module
names it, for the Snapshot, the node's diagnostics and headless summaries.

``MobilityMonitor.update(...)`` is called once per step with the commanded
and measured motion and returns one of :data:`STATES`:

* ``'ok'``          -- the rover goes where its wheels take it (or rests);
* ``'immobilised'`` -- the wheels are driven (commanded rim speed > 0.02 m/s)
  but the body moves at less than 10 % of the rim speed, sustained (1 s
  exponential average): stalled, wheels spinning or digging in;
* ``'sliding'``     -- the wheels are commanded to rest (rim speed < 0.01 m/s)
  but the body moves at > 0.02 m/s, sustained (0.5 s average): sliding down
  a slope too steep or too soft to hold;
* ``'tipped'``      -- the base z axis is more than 60 deg from vertical.

Units: m/s, s.
"""
from __future__ import annotations

import math

__all__ = ['STATES', 'MobilityMonitor']

STATES = ('ok', 'immobilised', 'sliding', 'tipped')


class MobilityMonitor:
    """Smoothed indicators of immobilisation and sliding (see module docstring)."""

    def __init__(self, dt: float):
        self.dt = float(dt)
        self.reset()

    def reset(self) -> None:
        self._stall = 0.0
        self._slide = 0.0
        self.state = 'ok'

    def update(self, *, commanded_rim_speed: float, rim_speed: float, body_speed: float,
               up_z: float) -> str:
        """``commanded_rim_speed``, ``rim_speed`` (mean |r_s w| of the wheels),
        ``body_speed`` (m/s); ``up_z`` the vertical component of the base z axis."""
        a1 = 1.0 - math.exp(-self.dt / 1.0)
        a2 = 1.0 - math.exp(-self.dt / 0.5)
        stalled = commanded_rim_speed > 0.02 and body_speed < 0.1 * max(rim_speed, 0.02)
        sliding = commanded_rim_speed < 0.01 and rim_speed < 0.01 and body_speed > 0.02
        self._stall += a1 * ((1.0 if stalled else 0.0) - self._stall)
        self._slide += a2 * ((1.0 if sliding else 0.0) - self._slide)
        if up_z < 0.5:
            self.state = 'tipped'
        elif self._stall > 0.8:
            self.state = 'immobilised'
        elif self._slide > 0.8:
            self.state = 'sliding'
        else:
            self.state = 'ok'
        return self.state
