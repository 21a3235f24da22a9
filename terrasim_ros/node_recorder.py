"""The node's bag recorder, with fault containment.

:class:`Recorder` owns the simulator node's rosbag2 MCAP bag
(:class:`terrasim_ros.rosbag.BagWriter`): it starts a bag under a directory,
writes messages from any thread (the physics thread, command callbacks,
services) and stops.  Its contract with the node is that **a recording fault
never reaches the caller**:

- :meth:`Recorder.start` raises :class:`RecordingError` (a ``ValueError``) with
  one clear line when the directory is unusable (not creatable, not writable,
  a file, no space); nothing is left half-open;
- :meth:`Recorder.write` never raises: an I/O error (a full disk, a removed
  directory), a serialisation error or any other exception *stops the
  recording*: the bag is closed as far as it can be (the space reserve is
  released first so that the MCAP footer and ``metadata.yaml`` fit), and
  :attr:`Recorder.error` says what happened, when (simulation time) and how
  complete the bag is; the node puts it into its diagnostics as an ERROR;
- :meth:`Recorder.stop` never raises either (a failing close is reported the
  same way).

The space reserve: each bag directory holds a file :data:`RESERVE_NAME` of
:data:`RESERVE_BYTES` while recording; it is deleted when the bag is closed,
or when a write fails, which frees room for the footer on a full disk.

This module imports no rclpy (the messages it writes are rclpy objects that
:class:`~terrasim_ros.rosbag.BagWriter` serialises).
"""
from __future__ import annotations

import os
import threading
from datetime import datetime
from pathlib import Path
from typing import Callable, Optional

#: Bytes kept free for closing a bag (MCAP chunk in flight, summary, footer,
#: metadata.yaml); the default chunk is 128 KiB.
RESERVE_BYTES = 512 * 1024
#: Name of the reserve file inside the bag directory (deleted at close).
RESERVE_NAME = '.terrasim_space_reserve'


class RecordingError(ValueError):
    """A bag could not be started (the message names the directory and the cause)."""


class Recorder:
    """The node's bag: ``start(root)``, ``write(topic, msg, t)``, ``stop()``; see the module docstring.

    ``add_topics(writer)`` adds the node's topics to a new bag; ``custom_data``
    goes into metadata.yaml; ``namespace`` resolves relative topic names;
    ``log`` is a callable returning a logger (``info``, ``warning``,
    ``error``), looked up at each use (the node's logger changes at shutdown).
    ``latched`` holds the last message of each latched topic; they are written
    at the start of every bag.
    """

    def __init__(self, *, add_topics: Callable, namespace: str = '/',
                 custom_data: Optional[dict] = None, log: Callable = None,
                 reserve_bytes: int = RESERVE_BYTES):
        self._add_topics = add_topics
        self._namespace = namespace
        self._custom_data = dict(custom_data or {})
        self._log = log
        self._reserve_bytes = int(reserve_bytes)
        self._lock = threading.RLock()
        self._bag = None
        self._path: Optional[Path] = None
        self._reserve: Optional[Path] = None
        self.latched: dict = {}
        #: '' while healthy; else what stopped the last recording.
        self.error = ''
        #: Number of recordings stopped by a fault since start-up.
        self.faults = 0

    # ------------------------------------------------------------------ state
    @property
    def active(self) -> bool:
        """True while a bag is open."""
        return self._bag is not None

    @property
    def path(self) -> Optional[Path]:
        """Directory of the current (or last) bag, or None."""
        return self._path

    def custom_data_update(self, **values) -> None:
        """Change metadata.yaml custom_data entries of the bags started from now on."""
        self._custom_data.update({k: str(v) for k, v in values.items()})

    # ------------------------------------------------------------------ start / stop
    def start(self, root, t: float) -> Path:
        """Open a new bag ``<root>/terrasim_<date>_<time>[_k]``; return its directory.

        A no-op returning the open bag's directory while recording.  Raises
        :class:`RecordingError` when the bag cannot be created.
        """
        from terrasim_ros.rosbag import BagError, BagWriter
        with self._lock:
            if self._bag is not None:
                return self._path
            root = Path(str(root)).expanduser()
            bag = None
            reserve = None
            try:
                root.mkdir(parents=True, exist_ok=True)
                if not os.access(root, os.W_OK | os.X_OK):
                    raise PermissionError(f'no write permission on {root}')
                stem = 'terrasim_' + datetime.now().strftime('%Y%m%d_%H%M%S')
                path = root / stem
                k = 1
                while path.exists():
                    path = root / f'{stem}_{k}'
                    k += 1
                bag = BagWriter(path, namespace=self._namespace,
                                custom_data=self._custom_data)
                reserve = bag.directory / RESERVE_NAME
                _write_reserve(reserve, self._reserve_bytes)
                self._add_topics(bag)
                for topic, msg in list(self.latched.items()):
                    bag.write_message(topic, msg, _ns(t))
                bag.flush()
            except (OSError, BagError, ValueError) as exc:
                if bag is not None:
                    _remove(reserve)
                    _quiet_close(bag)
                raise RecordingError(f'cannot record under {root}: {_describe(exc)}') from None
            self._bag, self._path, self._reserve = bag, bag.directory, reserve
            self.error = ''
        self._logger().info(f'recording to {self._path}')
        return self._path

    def stop(self) -> Optional[Path]:
        """Close the open bag (complete: footer and metadata.yaml); return its directory.

        Never raises: a failing close is reported in :attr:`error`.  Called
        when nothing is recording it clears :attr:`error` (acknowledges a fault).
        """
        with self._lock:
            bag, self._bag = self._bag, None
            path = self._path
            if bag is None:
                self.error = ''       # acknowledged: the next diagnostics are clean
                return path
            _remove(self._reserve)
            try:
                bag.close()
            except Exception as exc:  # noqa: BLE001 - reported, never raised
                self.faults += 1
                self.error = f'closing bag {path} failed: {_describe(exc)}'
                self._logger().error(self.error)
                return path
        self._logger().info(f'bag complete: {path}')
        return path

    # ------------------------------------------------------------------ writing
    def latch(self, topic: str, msg, t: float) -> None:
        """Remember ``msg`` as the latched message of ``topic`` and write it."""
        self.latched[topic] = msg
        self.write(topic, msg, t)

    def write(self, topic: str, msg, t: float) -> None:
        """Write ``msg`` (a ROS message, or its CDR ``bytes``) on ``topic`` at simulation time
        ``t`` (s); never raises."""
        if self._bag is None:
            return
        with self._lock:
            bag = self._bag
            if bag is None:
                return
            try:
                if isinstance(msg, bytes):
                    bag.write(topic, msg, _ns(t))
                else:
                    bag.write_message(topic, msg, _ns(t))
            except Exception as exc:  # noqa: BLE001 - contained: the recording stops
                self._fault(bag, exc, t)

    def _fault(self, bag, exc, t):
        """Stop the recording after ``exc``; close the bag as far as it can be."""
        self._bag = None
        self.faults += 1
        path = self._path
        _remove(self._reserve)
        try:
            bag.close()
            state = 'closed with its footer and metadata.yaml'
        except Exception as close_exc:  # noqa: BLE001
            state = (f'left incomplete ({_describe(close_exc)}; the messages before the fault '
                     f'can be recovered with an MCAP recover tool)')
        self.error = (f'recording stopped at t={t:.3f} s: {_describe(exc)}; bag {path} {state}')
        self._logger().error(self.error)

    def _logger(self):
        if self._log is None:
            return _PrintLog()
        return self._log()


def _ns(t: float) -> int:
    return max(0, int(round(float(t) * 1e9)))


def _describe(exc: BaseException) -> str:
    text = str(exc)
    return f'{type(exc).__name__}: {text}' if text else type(exc).__name__


def _write_reserve(path: Path, size: int) -> None:
    if size <= 0:
        return
    with open(path, 'wb') as fh:
        block = b'\0' * 65536
        left = size
        while left > 0:
            n = min(left, len(block))
            fh.write(block[:n])
            left -= n
        fh.flush()
        os.fsync(fh.fileno())


def _remove(path: Optional[Path]) -> None:
    if path is None:
        return
    try:
        path.unlink()
    except OSError:
        pass


def _quiet_close(bag) -> None:
    try:
        bag.close()
    except Exception:  # noqa: BLE001 - best effort on a bag that failed to start
        pass


class _PrintLog:
    def _p(self, level, msg):
        import sys
        print(f'[{level}] [terrasim.recorder]: {msg}', file=sys.stderr, flush=True)

    def info(self, msg, **_):
        self._p('INFO', msg)

    def warning(self, msg, **_):
        self._p('WARN', msg)

    def error(self, msg, **_):
        self._p('ERROR', msg)
