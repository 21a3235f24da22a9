"""BatchSimulator: K rollouts in one call equal K single Simulator runs."""
from __future__ import annotations

import numpy as np
import pytest

from terrasim_ros.core import compiled as compiled_mod
from terrasim_ros.core.batch import BatchSimulator
from terrasim_ros.core.engine import Simulator

SOILS = ['toyoura_flat', 'dry_sand_lll', 'toyoura_flat', 'lunar_regolith']
SCHEDULES = [[(0.0, 0.2, 0.0), (1.0, 0.0, 0.3), (2.0, 0.0, 0.0)],
             [(0.0, 0.1, 0.1)],
             [(0.0, -0.2, 0.0), (0.5, 0.2, 0.0)],
             [(0.0, 0.0, 0.6), (1.5, 0.25, 0.0), (2.2, 0.0, 0.0)]]


def _single(rover, soil, terrain, schedule, steps, stride):
    """The same inputs through one Simulator, one public call per step."""
    sim = Simulator(rover, soil, terrain)
    dt = sim.dt
    m = 0
    pos = []
    for s in range(steps):
        while m < len(schedule) and schedule[m][0] <= s * dt + 1e-9:
            sim.set_body_twist(schedule[m][1], schedule[m][2])
            m += 1
        sim.step(1)
        if (s + 1) % stride == 0:
            st = sim.state
            pos.append(np.concatenate([st.base_position, st.base_quaternion, st.phidot, st.q]))
    return sim, np.array(pos)


@pytest.mark.parametrize('threads', [1, 2])
def test_each_rollout_equals_a_single_simulator_run(threads):
    b = BatchSimulator('el_dorado_ii', SOILS, 'random:7', 4, threads=threads)
    b.set_command_schedules(SCHEDULES)
    res = b.run(3.0, sample_dt=0.25)
    assert res.base_position.shape == (4, 12, 3) and res.times[-1] == pytest.approx(3.0)
    assert res.error == [''] * 4
    for k in range(4):
        sim, ref = _single('el_dorado_ii', SOILS[k], 'random:7', SCHEDULES[k], 600, 50)
        got = np.concatenate([res.base_position[k], res.base_quaternion[k], res.velocity[k],
                              res.q[k]], axis=1)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.sims[k].snapshot().normal_forces,
                                   sim.snapshot().normal_forces, rtol=0, atol=1e-9)
        assert res.mobility[k, -1] == sim.snapshot().mobility
    # a second run continues from where the first ended (empty schedules: commands held)
    b.set_command_schedules([])
    res2 = b.run(0.5, sample_dt=0.5)
    assert res2.base_position.shape == (4, 1, 3)
    assert np.all(np.isfinite(res2.base_position))


def test_rocker_batch_with_steering_and_one_soil():
    sched = [(0.0, 0.1, 0.3), (1.0, -0.08, 0.0)]
    b = BatchSimulator('rocker_bogie_6w', 'dry_sand_lll', 'slope:8', 2)
    b.set_command_schedules([sched, [(0.0, 0.0, 0.4)]])
    res = b.run(2.0, sample_dt=1.0)
    _, ref = _single('rocker_bogie_6w', 'dry_sand_lll', 'slope:8', sched, 400, 200)
    got = np.concatenate([res.base_position[0], res.base_quaternion[0], res.velocity[0],
                          res.q[0]], axis=1)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


def test_set_states_and_bad_schedules():
    b = BatchSimulator('el_dorado_ii', 'toyoura_flat', 'flat', 2, settle_time=0.5)
    src = Simulator('el_dorado_ii', 'toyoura_flat', 'flat', settle_time=0.5)
    src.set_body_twist(0.2, 0.0)
    src.step(200)
    b.set_states(src.state)
    for sim in b.sims:
        np.testing.assert_array_equal(sim.state.base_position, src.state.base_position)
    with pytest.raises(ValueError, match='start at 0'):
        b.set_command_schedules([(0.5, 0.1, 0.0)])
    with pytest.raises(ValueError, match='non-finite'):
        b.set_command_schedules([(0.0, float('nan'), 0.0)])
    with pytest.raises(ValueError, match='3 schedules'):
        b.set_command_schedules([[(0.0, 0.1, 0.0)]] * 3)
    with pytest.raises(ValueError):
        BatchSimulator('el_dorado_ii', ['toyoura_flat'], 'flat', 2)


@pytest.mark.skipif(not compiled_mod.HAVE_NUMBA, reason='needs numba')
def test_kernel_batch_equals_reference_path_batch():
    """The batch through the kernel equals the batch through the reference step."""
    a = BatchSimulator('el_dorado_ii', 'toyoura_flat', 'random:2', 2)
    b = BatchSimulator('el_dorado_ii', 'toyoura_flat', 'random:2', 2)
    for s in b.sims:
        s._compiled = False
    for x in (a, b):
        x.set_command_schedules([[(0.0, 0.2, 0.1)], [(0.0, -0.1, -0.3), (0.6, 0.0, 0.0)]])
    ra, rb = a.run(1.2, sample_dt=0.3), b.run(1.2, sample_dt=0.3)
    assert rb.fallback_steps.tolist() == [240, 240] and ra.fallback_steps.tolist() == [0, 0]
    np.testing.assert_allclose(ra.base_position, rb.base_position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ra.velocity, rb.velocity, rtol=0, atol=1e-12)
