"""Fault containment for the simulator node: error state, guarded callbacks, test hook.

- :class:`ErrorState`: the node's explicit error state after a
  :class:`~terrasim_ros.core.engine.SimulationError` (or any other failure of
  a physics step): the cause, the ``/clock`` time (s) it happened at (the
  engine's own time restarts at each reset, ``/clock`` does not), whether the
  node was paused before, and how many times ``auto_reset`` reset the node.
- :func:`guarded`: wraps a service handler or a subscription callback so that
  an unexpected exception becomes a failed response (``success=False`` with
  the reason, or LoadMap ``RESULT_UNDEFINED_FAILURE``) and an error log line,
  never an exception in the executor (which would stop it, and the node).
- The test hook: with the environment variable :data:`TEST_HOOKS_ENV` set to
  ``1`` the node offers ``~/test/inject_simulation_error``
  (std_srvs/Trigger): the next physics step raises a SimulationError whose
  cause is :data:`INJECTED_CAUSE`.  The tests and ``bench/faults.py`` use it;
  it is not part of the node's public interface.

No rclpy import here (the wrapped handlers receive rclpy objects).
"""
from __future__ import annotations

import functools
import os
import threading

#: Environment variable that enables the node's test-only services.
TEST_HOOKS_ENV = 'TERRASIM_TEST_HOOKS'
#: Name of the test-only service that provokes a SimulationError.
INJECT_SERVICE = '~/test/inject_simulation_error'
#: Cause of the provoked SimulationError.
INJECTED_CAUSE = 'injected by ~/test/inject_simulation_error (test hook)'


def test_hooks_enabled(environ=None) -> bool:
    """True when :data:`TEST_HOOKS_ENV` is ``1`` (or ``true``/``yes``)."""
    value = (environ if environ is not None else os.environ).get(TEST_HOOKS_ENV, '')
    return value.strip().lower() in ('1', 'true', 'yes')


class ErrorState:
    """Why the node stopped stepping; see the module docstring.

    Thread-safe for its small updates (the physics thread enters it, service
    threads clear it and read it).
    """

    def __init__(self):
        self._lock = threading.Lock()
        self.message = ''          # '' = no error
        self.cause = ''
        self.clock_time = None     # /clock time (s) of the failed step
        self.paused_before = False
        self.auto_resets = 0
        self.last_auto_reset = ''  # the error an auto-reset cleared
        self.inject = False        # test hook: fail the next step

    @property
    def active(self) -> bool:
        return bool(self.message)

    def enter(self, exc: BaseException, *, clock_time: float, paused: bool) -> str:
        """Record ``exc`` raised by the step ending after ``clock_time`` (s); return the message."""
        cause = getattr(exc, 'cause', None) or f'{type(exc).__name__}: {exc}'
        step = getattr(exc, 'step', None)
        where = f' (engine step {step})' if step is not None else ''
        with self._lock:
            self.cause = str(cause)
            self.clock_time = float(clock_time)
            self.paused_before = bool(paused)
            self.message = f'at /clock t={clock_time:.6f} s{where}: {cause}'
            return self.message

    def clear(self) -> bool:
        """Leave the error state; return True when there was an error."""
        with self._lock:
            had = bool(self.message)
            self.message = ''
            self.cause = ''
            self.clock_time = None
            return had


def guarded(handler, log, name: str):
    """``handler(*args)`` whose unexpected exceptions become a failed response.

    For services (``handler(request, response)``) the response gets
    ``success=False`` and ``message`` (Trigger, SetBool) or ``result =
    RESULT_UNDEFINED_FAILURE`` (nav_msgs LoadMap); for subscriptions the
    message is dropped.  ``log`` is a callable returning the logger.
    """
    @functools.wraps(handler)
    def wrapper(*args):
        try:
            return handler(*args)
        except Exception as exc:  # noqa: BLE001 - contained: the node stays up
            text = f'{name}: {type(exc).__name__}: {exc}'
            try:
                log().error(f'{text} (contained; the simulation goes on)',
                            throttle_duration_sec=1.0)
            except Exception:  # noqa: BLE001 - logging must not fail the handler
                pass
            if len(args) == 2:           # a service: fill the response
                response = args[1]
                if hasattr(response, 'success'):
                    response.success = False
                    response.message = text
                elif hasattr(response, 'result') and hasattr(response,
                                                             'RESULT_UNDEFINED_FAILURE'):
                    response.result = response.RESULT_UNDEFINED_FAILURE
                return response
            return None
    return wrapper
