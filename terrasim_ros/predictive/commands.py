"""Operator commands stamped at send time, and what the remote rover executes when.

A command is one :class:`CommandEvent` (``kind`` ``'twist'`` = (v_x m/s,
w_z rad/s), ``'wheels'`` = spin rates (nw,) rad/s, ``'steering'`` = angles
(ns,) rad, as the simulator node's three command topics).  The rover applies
it at its first step boundary at or after ``stamp + uplink`` (s, rover clock),
newest-wins, and, like the simulator node (``cmd_timeout``), commands its
wheels to stop when no command has arrived for ``timeout`` s (steering holds).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Optional, Sequence

import numpy as np

TWIST = 'twist'
WHEELS = 'wheels'
STEERING = 'steering'
KINDS = (TWIST, WHEELS, STEERING)


class CommandHistoryError(ValueError):
    """A command rejected by the history (bad kind/shape, non-finite, out of order)."""


@dataclass(frozen=True)
class CommandEvent:
    """One command: ``stamp`` = send time (s), ``kind`` (see module), ``values`` (tuple)."""
    stamp: float
    kind: str
    values: tuple

    def apply(self, sim) -> None:
        """Set this command on a :class:`~terrasim_ros.core.engine.Simulator`."""
        if self.kind == TWIST:
            sim.set_body_twist(*self.values)
        elif self.kind == WHEELS:
            sim.set_wheel_speeds(np.asarray(self.values, dtype=float))
        else:
            sim.set_steering(np.asarray(self.values, dtype=float))

    def body_twist(self, wheel_radius: float = 1.0) -> Optional[tuple]:
        """``(v_x, w_z)`` for a twist command, else None."""
        return tuple(self.values) if self.kind == TWIST else None


def make_event(stamp, kind, values, *, nw: Optional[int] = None,
               ns: Optional[int] = None) -> CommandEvent:
    """Validate and build a :class:`CommandEvent` (raises :class:`CommandHistoryError`)."""
    try:
        stamp = float(stamp)
    except (TypeError, ValueError):
        raise CommandHistoryError(f'command stamp must be a number of seconds, got {stamp!r}') from None
    if not math.isfinite(stamp):
        raise CommandHistoryError(f'command stamp is {stamp}, not finite')
    if kind not in KINDS:
        raise CommandHistoryError(f'command kind must be one of {KINDS}, got {kind!r}')
    arr = np.asarray(values, dtype=float).ravel()
    want = {TWIST: 2, WHEELS: nw, STEERING: ns}[kind]
    if want is not None and arr.shape[0] != want:
        raise CommandHistoryError(f'{kind} command needs {want} values, got {arr.shape[0]}')
    if not np.all(np.isfinite(arr)):
        raise CommandHistoryError(f'{kind} command has non-finite values {arr.tolist()}')
    return CommandEvent(stamp, kind, tuple(float(v) for v in arr))


class CommandHistory:
    """Commands in send order, pruned to what a prediction can still need.

    ``add`` rejects (raises :class:`CommandHistoryError`, keeps nothing) a
    command stamped before the newest one (out of order) and bad values.
    ``keep`` (s): events older than ``newest - keep`` are dropped, except the
    newest twist/wheels and steering command before that point (they set the
    rover's command state at the start of any window still of interest).
    """

    def __init__(self, *, nw: Optional[int] = None, ns: Optional[int] = None, keep: float = 60.0):
        self.nw, self.ns, self.keep = nw, ns, float(keep)
        self._events: list[CommandEvent] = []

    def __len__(self) -> int:
        return len(self._events)

    @property
    def events(self) -> tuple:
        return tuple(self._events)

    @property
    def newest(self) -> Optional[CommandEvent]:
        return self._events[-1] if self._events else None

    def add(self, stamp, kind, values) -> CommandEvent:
        ev = make_event(stamp, kind, values, nw=self.nw, ns=self.ns)
        if self._events and ev.stamp < self._events[-1].stamp:
            raise CommandHistoryError(
                f'{kind} command stamped {ev.stamp:.3f} s is older than the newest command '
                f'({self._events[-1].stamp:.3f} s): out of order, ignored')
        self._events.append(ev)
        self._prune(ev.stamp - self.keep)
        return ev

    def _prune(self, before: float) -> None:
        ev = self._events
        if not ev or ev[0].stamp >= before:
            return
        old = [e for e in ev if e.stamp < before]
        keep = []
        for group in ((TWIST, WHEELS), (STEERING,)):
            last = [e for e in old if e.kind in group]
            if last:
                keep.append(last[-1])
        if old and old[-1] not in keep:
            keep.append(old[-1])            # the newest old event dates the timeout
        self._events = sorted(set(keep), key=lambda e: e.stamp) + [e for e in ev if e.stamp >= before]


@dataclass(frozen=True)
class Schedule:
    """Commands as the rover receives them: ``arrivals`` (n,) s (rover clock), ``events``.

    ``timeout`` (s, 0 = none): the wheels are commanded to stop at the first
    boundary at least ``timeout`` after the newest arrival, until ``timeout_until``
    (s; beyond it the operator is assumed to keep sending, i.e. no timeout).
    """
    arrivals: np.ndarray
    events: tuple
    timeout: float = 0.0
    timeout_until: float = math.inf

    @classmethod
    def from_events(cls, events: Iterable[CommandEvent], uplink: float, *, timeout: float = 0.0,
                    timeout_until: float = math.inf) -> 'Schedule':
        ev = tuple(events)
        arr = np.array([e.stamp + uplink for e in ev], dtype=float)
        order = np.argsort(arr, kind='stable')
        return cls(arr[order], tuple(ev[i] for i in order), float(timeout), float(timeout_until))

    def extended(self, events: Sequence[tuple]) -> 'Schedule':
        """This schedule plus ``events`` = [(arrival s, CommandEvent)] (e.g. a what-if)."""
        arr = np.concatenate([self.arrivals, [a for a, _ in events]])
        ev = self.events + tuple(e for _, e in events)
        order = np.argsort(arr, kind='stable')
        return Schedule(arr[order], tuple(ev[i] for i in order), self.timeout, self.timeout_until)


class ScheduleCursor:
    """Walks a :class:`Schedule` forward in time, applying commands to a Simulator."""

    def __init__(self, schedule: Schedule, sim, t0: float, *, eps: float = 1e-9):
        self.s, self.sim, self.eps = schedule, sim, eps
        self.i = 0
        self.last_arrival = -math.inf
        self.timed_out = True
        # the command state at t0: every event arrived by then, in order
        self.advance(t0)

    def advance(self, t: float) -> None:
        """Apply every command arrived by boundary time ``t`` (s), then the timeout rule."""
        s = self.s
        while self.i < len(s.events) and s.arrivals[self.i] <= t + self.eps:
            self._check_timeout(float(s.arrivals[self.i]))
            s.events[self.i].apply(self.sim)
            self.last_arrival = float(s.arrivals[self.i])
            self.timed_out = False
            self.i += 1
        self._check_timeout(t)

    def due(self, t: float) -> bool:
        """True if :meth:`advance` at boundary time ``t`` (s) would change a command."""
        s = self.s
        if self.i < len(s.events) and s.arrivals[self.i] <= t + self.eps:
            return True
        return (not self.timed_out and s.timeout > 0.0 and t < s.timeout_until - self.eps
                and t - self.last_arrival >= s.timeout)

    def next_time(self) -> float:
        """Earliest time (s) at which :meth:`due` can become true (inf: never): the next
        arrival or the command timeout, whichever comes first."""
        s = self.s
        t = float(s.arrivals[self.i]) - self.eps if self.i < len(s.events) else math.inf
        if not self.timed_out and s.timeout > 0.0:
            t = min(t, self.last_arrival + s.timeout)
        return t

    def _check_timeout(self, t: float) -> None:
        s = self.s
        if (not self.timed_out and s.timeout > 0.0 and t < s.timeout_until - self.eps
                and t - self.last_arrival >= s.timeout):
            self.sim.set_wheel_speeds(np.zeros(self.sim.nw))
            self.timed_out = True
