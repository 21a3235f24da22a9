"""The simulator node's diagnostics (``/diagnostics``, once per wall-clock
second): the loop's achieved real-time factor and rate, the command, error,
recording and pause state, and one status per wheel (slip, skid, sinkage,
wrench).  A mixin of :class:`terrasim_ros.node.SimulatorNode`; keys: docs/node.md.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

__all__ = ['DiagnosticsMixin', 'LoopStats']


class LoopStats:
    """Counters of the physics loop over one diagnostics window."""

    def __init__(self, wall0, sim0):
        self.wall0 = wall0
        self.sim0 = sim0
        self.steps = 0
        self.step_seconds = 0.0
        self.lagging = False
        self.paused = False
        self.achieved = None


class DiagnosticsMixin:
    """Publishes the node's diagnostics (see the module docstring)."""

    def _maybe_diagnostics(self, snap):
        stats = self._stats
        now = time.monotonic()
        if now - stats.wall0 < 1.0:
            return
        dwall = now - stats.wall0
        dsim = self._sim_time - stats.sim0
        rtf = dsim / dwall
        physics_rate = stats.steps / dwall
        step_ms = 1e3 * stats.step_seconds / stats.steps if stats.steps else 0.0
        target = self._rtf
        status = DiagnosticStatus(name=f'{self.get_name()}: simulator',
                                  hardware_id=self._model.name)
        fault, rec = self._fault, self._recorder
        if fault.active:
            status.level = DiagnosticStatus.ERROR
            status.message = f'simulation stopped {fault.message}; call ~/reset'
        elif rec.error:
            status.level = DiagnosticStatus.ERROR
            status.message = rec.error
        elif stats.paused:
            status.level = DiagnosticStatus.OK
            status.message = 'paused'
        elif target > 0 and (stats.lagging or rtf < 0.9 * target):
            status.level = DiagnosticStatus.WARN
            status.message = (f'cannot keep up: running as fast as possible, real-time factor '
                              f'{rtf:.3g} of {target:g}')
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'running' if target > 0 else 'running as fast as possible'
        mux = self._mux
        last = mux.last
        values = {
            'real_time_factor': f'{rtf:.4f}',
            'real_time_factor_target': f'{target:g}',
            'physics_rate': f'{physics_rate:.2f}',
            'physics_rate_target': f'{self._param("physics_rate"):g}',
            'step_time_ms': f'{step_ms:.4f}',
            'sim_time': f'{self._sim_time:.6f}',
            'command_age': f'{mux.age(self._sim_time):.3f}',
            'command_source': last.source if last is not None else '',
            'commands_accepted': str(mux.accepted),
            'commands_rejected': str(mux.rejected),
            'commands_clamped': str(mux.clamped),
            'last_rejection': mux.last_error,
            'paused': str(bool(stats.paused)).lower(),
            'recording': str(rec.path) if rec.active else '',
            'recording_error': rec.error,
            'error': fault.message,
            'error_clock_time': '' if fault.clock_time is None else f'{fault.clock_time:.6f}',
            'auto_resets': str(fault.auto_resets),
            'last_auto_reset_error': fault.last_auto_reset,
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr = DiagnosticArray(status=[status])
        if snap is not None:
            for i, name in enumerate(snap.wheel_names):
                w = DiagnosticStatus(name=f'{self.get_name()}: wheel {name}',
                                     hardware_id=self._model.name, level=DiagnosticStatus.OK,
                                     message='')
                f = snap.wheel_wrenches[i]
                w.values = [KeyValue(key=k, value=f'{v:.5g}') for k, v in (
                    ('slip', snap.slip[i]), ('skid_angle', snap.skid[i]),
                    ('sinkage', snap.sinkage[i]), ('drawbar_pull', f[0]),
                    ('side_force', f[1]), ('normal_force', f[2]),
                    ('commanded_speed', snap.commanded_wheel_speeds[i]))]
                arr.status.append(w)
        arr.header.stamp = self._rm.stamp(self._sim_time)
        self._diag_pub.publish(arr)
        self._refresh_heard()
        rec.write(self._rm.DIAGNOSTICS, arr, self._sim_time)
        self._stats = LoopStats(now, self._sim_time)
        self._stats.paused = stats.paused
        self._stats.achieved = (rtf, physics_rate, step_ms)
