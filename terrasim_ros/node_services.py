"""The simulator node's services (``~/reset``, ``~/set_paused``, ``~/step``,
``~/set_recording``, ``~/load_dem``, the ``~/inject_error`` test hook) and
the hand-off of work to the physics thread at a step boundary.

A mixin of :class:`terrasim_ros.node.SimulatorNode`: the handlers use the
node's state (``_lock``, ``_wake``, ``_requests``, ``_fault``, ``_mux``,
``_recorder``, ``_paused``, ...), created in ``SimulatorNode.__init__``.
Service names and semantics: docs/node.md.
"""
from __future__ import annotations

import threading
from pathlib import Path

from nav_msgs.srv import LoadMap

from terrasim_ros.node_faults import INJECTED_CAUSE
from terrasim_ros.node_recorder import RecordingError

__all__ = ['ServicesMixin']


class ServicesMixin:
    """Service handlers of the simulator node (see the module docstring)."""

    def _call_in_loop(self, func, timeout=10.0):
        """Run ``func(sim)`` in the physics thread at a step boundary; return its result."""
        done = threading.Event()
        box = []
        with self._lock:
            self._requests.append((func, done, box))
        self._wake.set()
        if not done.wait(timeout):
            raise TimeoutError(f'the physics thread did not answer within {timeout} s')
        result, error = box[0]
        if error is not None:
            raise error
        return result

    def _srv_reset(self, request, response):
        x, y, yaw = self._initial_pose

        def do_reset(sim):
            offset = self._time_offset + float(sim.time)
            sim.reset(x, y, yaw)
            self._time_offset = offset
            self._mux.clear()
            return self._fault.clear()
        try:
            cleared = self._call_in_loop(do_reset)
        except Exception as exc:  # noqa: BLE001 - reported to the caller
            response.success = False
            response.message = f'reset failed: {exc}'
            return response
        self._wake.set()
        response.success = True
        response.message = f'reset to x={x:g} m, y={y:g} m, yaw={yaw:g} rad at t={self._sim_time:.3f} s'
        if cleared:
            response.message += ('; error cleared, ' +
                                 ('still paused' if self._paused else 'running'))
        return response

    def _srv_inject_error(self, request, response):
        """Test hook (TERRASIM_TEST_HOOKS=1): the next physics step raises a SimulationError."""
        self._fault.inject = True
        self._wake.set()
        response.success = True
        response.message = f'the next step fails: {INJECTED_CAUSE}'
        return response

    def _srv_set_paused(self, request, response):
        self._paused = bool(request.data)
        self._wake.set()
        response.success = True
        response.message = ('paused' if self._paused else 'running') + f' at t={self._sim_time:.3f} s'
        return response

    def _srv_step(self, request, response):
        if self._fault.active:
            response.success = False
            response.message = (f'simulation stopped by an error {self._fault.message}; '
                                f'call ~/reset first')
            return response
        if not self._paused:
            response.success = False
            response.message = 'not paused: call ~/set_paused true first'
            return response
        done = threading.Event()
        with self._lock:
            self._step_periods += 1
            self._step_events.append(done)
        self._wake.set()
        if not done.wait(10.0):
            response.success = False
            response.message = 'the step did not complete within 10 s'
            return response
        if self._fault.active:
            response.success = False
            response.message = f'the step failed {self._fault.message}; call ~/reset'
            return response
        response.success = True
        response.message = f'stepped to t={self._sim_time:.6f} s'
        return response

    def _srv_set_recording(self, request, response):
        try:
            path = self._start_recording() if request.data else self._stop_recording()
        except RecordingError as exc:
            response.success = False
            response.message = f'recording failed: {exc}'
            return response
        response.success = True
        response.message = str(path) if path is not None else 'not recording'
        return response

    def _srv_load_dem(self, request, response):
        from terrasim_ros.core.terrain import (DEMDataError, DEMMetadataError,
                                               DEMNotFoundError, load_dem)
        from terrasim_ros.paths import resolve_package_url
        url = request.map_url.strip()
        log = self.get_logger()
        with self._dem_lock:
            try:
                if not url:
                    raise DEMNotFoundError('empty map_url')
                try:
                    path = resolve_package_url(url)
                except (FileNotFoundError, ValueError) as exc:
                    raise DEMNotFoundError(str(exc)) from exc
                if not Path(path).is_file():
                    raise DEMNotFoundError(f'DEM file not found: {path}')
                dem = load_dem(path)       # this executor thread, not the physics thread
                marker = self._rm.terrain_marker(dem, frame_id=self._odom_frame)
                grid = self._rm.occupancy_grid_preview(dem, frame_id=self._odom_frame)
            except self._rm.SnapshotError as exc:   # non-finite heights etc.
                response.result = LoadMap.Response.RESULT_INVALID_MAP_DATA
                log.error(f'load_dem {url!r}: {exc}')
                return response
            except DEMNotFoundError as exc:
                response.result = LoadMap.Response.RESULT_MAP_DOES_NOT_EXIST
                log.error(f'load_dem {url!r}: {exc}')
                return response
            except DEMMetadataError as exc:
                response.result = LoadMap.Response.RESULT_INVALID_MAP_METADATA
                log.error(f'load_dem {url!r}: {exc}')
                return response
            except (DEMDataError, ValueError, OSError) as exc:
                response.result = LoadMap.Response.RESULT_INVALID_MAP_DATA
                log.error(f'load_dem {url!r}: {exc}')
                return response
            try:
                self._call_in_loop(lambda sim: sim.set_terrain(dem))
            except Exception as exc:  # noqa: BLE001 - the old terrain stays
                response.result = LoadMap.Response.RESULT_UNDEFINED_FAILURE
                log.error(f'load_dem {url!r}: could not place the rover on it: {exc}')
                return response
            self._dem = dem
            grid.header.stamp = self._rm.stamp(self._sim_time)
            grid.info.map_load_time = grid.header.stamp
            marker.header.stamp = grid.header.stamp
            self._publish_latched(self._rm.TERRAIN, marker)
            response.map = grid
            response.result = LoadMap.Response.RESULT_SUCCESS
            self._recorder.custom_data_update(terrain=str(path))
            log.info(f'load_dem: terrain is now {path} at t={self._sim_time:.3f} s')
            return response
