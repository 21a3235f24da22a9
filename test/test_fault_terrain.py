"""Transactional terrain change (issue 13): a rejected terrain leaves the simulator exactly as it was.

The reference is a twin simulator built and driven identically that never saw
the bad terrain: after the failed ``set_terrain`` both must agree bit for bit,
now and after further steps (state, soil memory, controllers, time, steps).
"""
from dataclasses import fields

import numpy as np
import pytest

from terrasim_ros.core.engine import Simulator
from terrasim_ros.core.terrain import DEM, MAX_ABS_HEIGHT, DEMDataError, load_dem


def _pair():
    sims = [Simulator('el_dorado_ii', 'toyoura_flat', 'flat') for _ in range(2)]
    for sim in sims:
        sim.set_body_twist(0.1, 0.0)
        sim.step(50)
    return sims


#: Spikes (m) under a wheel; the set-down on some of them fails (today the
#: largest: the sinkage reaches the wheel radius).  Which ones is the engine's
#: business: the test needs at least one failure to check the rollback.
SPIKES = (MAX_ABS_HEIGHT, 5e5, 2e5, 1e5)


def _spike_under_wheel(sim, value):
    """The simulator's terrain with one cell of ``value`` m under wheel 0's contact point."""
    d = sim.terrain
    cp = sim.snapshot().contact_points[0]
    h = np.array(d.heights)
    j = int(round((cp[1] - d.origin[1]) / d.resolution))
    i = int(round((cp[0] - d.origin[0]) / d.resolution))
    h[j, i] = value
    return DEM(h, d.origin, d.resolution, source=f'spike of {value:g} m')


def _assert_same(a, b):
    sa, sb = a.snapshot(), b.snapshot()
    for f in fields(sa):
        va, vb = getattr(sa, f.name), getattr(sb, f.name)
        if isinstance(va, np.ndarray):
            assert va.tobytes() == vb.tobytes() and va.shape == vb.shape, f.name
        else:
            assert va == vb, f.name
    assert a.time == b.time and a.steps == b.steps
    assert a.terrain is not None and a.terrain.heights.tobytes() == b.terrain.heights.tobytes()
    for name in ('z_max', 'f_max'):
        assert getattr(a._soilc, name).tobytes() == getattr(b._soilc, name).tobytes(), name
    sta, stb = a.state, b.state
    for name in ('base_position', 'base_quaternion', 'q', 'base_linear_velocity',
                 'base_angular_velocity', 'qdot'):
        assert getattr(sta, name).tobytes() == getattr(stb, name).tobytes(), name


def _failing_spike():
    """(a, b, bad DEM, exception): a pair where ``a.set_terrain(bad)`` raised."""
    for value in SPIKES:
        a, b = _pair()
        bad = _spike_under_wheel(a, value)
        try:
            a.set_terrain(bad)
        except Exception as exc:  # noqa: BLE001 - any failure must roll back
            return a, b, bad, exc
    pytest.fail(f'no set-down failed on spikes of {SPIKES} m: the rollback is untested')


def test_failed_set_down_restores_everything_bit_for_bit():
    a, b, bad, exc = _failing_spike()
    assert a.terrain is not bad
    _assert_same(a, b)
    for sim in (a, b):                               # and the future is the same too
        sim.step(60)
    _assert_same(a, b)


def test_rejected_dem_file_changes_nothing(tmp_path):
    """The issue's .asc with one finite cell of 1e308: rejected by the loader, naming the file."""
    path = tmp_path / 'big.asc'
    rows = ['0 0 0 0', '0 1e308 0 0', '0 0 0 0', '0 0 0 0']
    path.write_text('ncols 4\nnrows 4\nxllcorner 0\nyllcorner 0\ncellsize 1\n'
                    + '\n'.join(rows) + '\n')
    with pytest.raises(DEMDataError, match=str(path)):
        load_dem(path)
    a, b = _pair()
    with pytest.raises(DEMDataError):
        a.set_terrain(str(path))
    _assert_same(a, b)


def test_good_terrain_after_a_rejected_one_is_adopted():
    a, b, _, _ = _failing_spike()
    a.set_terrain('slope:5')
    b.set_terrain('slope:5')
    _assert_same(a, b)
    a.step(20)
    assert np.all(np.isfinite(a.snapshot().base_position))


def test_a_set_down_tipped_over_by_a_spike_is_rejected_and_reset_still_works():
    """A tall spike under one wheel tilts the set-down plane past 60 deg: rejected
    (accepted, it left a terrain on which every later reset failed)."""
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    bad = _spike_under_wheel(sim, 1.0e3)
    with pytest.raises(Exception, match='tilted by|wheel radius'):   # noqa: B017
        sim.set_terrain(bad)
    sim.reset(0.0, 0.0, 0.0)
    sim.set_body_twist(0.1, 0.0)
    sim.step(20)
    assert np.all(np.isfinite(sim.snapshot().base_position))
