"""Headless-run support: interrupts at any instant, and the summary computed as samples arrive.

- :class:`Interrupts`: SIGINT and SIGTERM become a flag (``stop.flag``) that
  the run checks at step boundaries; whatever the run is doing when a signal
  arrives (set-up, a step, a bag write, the summary, the plots) finishes, so
  the bag, metadata.yaml and summary.json are complete and consistent.  A
  *second* signal interrupts at once, but only inside :meth:`Interrupts.steps`
  (the physics, where nothing is half-written); elsewhere it is noted only.
- :class:`RunningSummary`: the statistics of ``summary.json`` (path length,
  displacement, per-wheel slip and sinkage means and peaks, sample count)
  updated one sample at a time, so a run's memory does not grow with its
  duration (:func:`terrasim_ros.headless.summarize` computes the same from a
  kept series, with numpy).

No rclpy here.
"""
from __future__ import annotations

import contextlib
import math
import signal
import threading

import numpy as np

#: Exit status of a run ended by each signal (128 + signal number).
EXIT_CODES = {signal.SIGINT: 130, signal.SIGTERM: 143}


class Interrupts:
    """SIGINT/SIGTERM -> :attr:`flag` (main thread only); see the module docstring."""

    def __init__(self, signals=(signal.SIGINT, signal.SIGTERM)):
        self.flag = threading.Event()
        self.signum = None
        self._signals = tuple(signals)
        self._old = {}
        self._hard = False

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in self._signals:
                try:
                    self._old[sig] = signal.signal(sig, self._handler)
                except (ValueError, OSError):
                    pass
        return self

    def _handler(self, signum, frame):
        if self.flag.is_set() and self._hard:
            raise KeyboardInterrupt
        if self.signum is None:
            self.signum = signum
        self.flag.set()

    @property
    def signal_name(self):
        """``'SIGINT'``/``'SIGTERM'`` of the first signal, or None."""
        return signal.Signals(self.signum).name if self.signum is not None else None

    @property
    def exit_code(self) -> int:
        """130 after SIGINT, 143 after SIGTERM (0 when no signal came)."""
        return EXIT_CODES.get(self.signum, 130) if self.signum is not None else 0

    @contextlib.contextmanager
    def steps(self):
        """Inside: a second signal raises KeyboardInterrupt at once (physics steps only)."""
        self._hard = True
        try:
            yield
        finally:
            self._hard = False

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            try:
                signal.signal(sig, old)
            except (ValueError, OSError, TypeError):
                pass
        self._old = {}
        return False


class RunningSummary:
    """Per-sample statistics of a run (what summary.json reports), O(1) memory.

    :meth:`add` one Snapshot per recorded sample.  ``distance`` (m): 3-D path
    length through the samples; ``displacement`` (m): planar distance first to
    last; per wheel ``slip_mean``, ``slip_peak`` (largest ``|slip|``),
    ``sinkage_mean``, ``sinkage_peak`` (m, negative sinkage counted as 0).
    """

    def __init__(self):
        self.samples = 0
        self.distance = 0.0
        self.first = None
        self.last = None
        self.last_time = -1.0
        self.last_snapshot = None
        self.wheel_names = ()
        self._slip_sum = self._slip_peak = self._sink_sum = self._sink_peak = None

    def add(self, snap) -> None:
        pos = np.array(snap.base_position, dtype=float)
        slip = np.asarray(snap.slip, dtype=float)
        sink = np.maximum(np.asarray(snap.sinkage, dtype=float), 0.0)
        if self.samples == 0:
            self.first = pos
            self.wheel_names = tuple(snap.wheel_names)
            n = len(self.wheel_names)
            self._slip_sum, self._sink_sum = np.zeros(n), np.zeros(n)
            self._slip_peak, self._sink_peak = np.zeros(n), np.zeros(n)
        else:
            self.distance += float(np.linalg.norm(pos - self.last))
        self.last = pos
        self.samples += 1
        self.last_time = float(snap.time)
        self.last_snapshot = snap
        self._slip_sum += slip
        self._sink_sum += sink
        np.maximum(self._slip_peak, np.abs(slip), out=self._slip_peak)
        np.maximum(self._sink_peak, sink, out=self._sink_peak)

    @property
    def displacement(self) -> float:
        if self.samples == 0:
            return 0.0
        return float(math.hypot(*(self.last[:2] - self.first[:2])))

    def wheels(self) -> dict:
        n = max(1, self.samples)
        return {name: {'slip_mean': float(self._slip_sum[i] / n),
                       'slip_peak': float(self._slip_peak[i]),
                       'sinkage_mean': float(self._sink_sum[i] / n),
                       'sinkage_peak': float(self._sink_peak[i])}
                for i, name in enumerate(self.wheel_names)}
