"""The compiled step (core._step_kernel via core.compiled) against the reference step.

The reference is the Python stages of core.step (``Simulator(compiled=False)``),
the engine as it was before the compiled call existed: the same scenario run
both ways must agree to 1e-11 (relative; absolute near zero) in the state (positions, orientation, joint
coordinates and all velocities) and to rounding in the reported forces, over
the things users do: drive, stop, reverse, turn in place, slopes, raw wheel
commands, explicit steering, an external force; both rovers.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from terrasim_ros.core import compiled as compiled_mod
from terrasim_ros.core.engine import Simulator
from terrasim_ros.stress import command

pytestmark = pytest.mark.skipif(not compiled_mod.HAVE_NUMBA, reason='needs numba')


def _state(sim):
    s = sim.state
    return np.concatenate([s.base_position, s.base_quaternion, s.q, s.base_linear_velocity,
                           s.base_angular_velocity, s.qdot])


def _drive(compiled, rover, soil, terrain, yaw, script, chunk):
    # both from the reference set-down (compared on its own below), so the
    # drives start from one state
    sim = Simulator(rover, soil, terrain, compiled=False)
    sim.reset(0.5, 0.5, yaw)
    sim._compiled = compiled
    out = []
    for kind, a, b, steps in script:
        if kind in ('twist', 'raw'):
            command(sim, a, b, kind == 'raw')
        elif kind == 'force':
            sim.set_external_force([a, b, 0.0])
        done = 0
        while done < steps:
            k = min(chunk, steps - done)
            sim.step(k)
            done += k
            out.append(_state(sim))
    return sim, np.array(out)


SCENARIOS = {
    'el_dorado_rough_drive_stop_reverse_turn': (
        'el_dorado_ii', 'toyoura_flat', 'random:7', 0.3,
        [('twist', 0.2, 0.0, 200), ('twist', 0.0, 0.0, 100), ('twist', -0.15, 0.3, 150),
         ('twist', 0.0, 0.6, 100)]),
    'el_dorado_downhill_stop_raw': (
        'el_dorado_ii', 'toyoura_slope', 'slope:12', math.pi,
        [('twist', 0.1, 0.0, 150), ('raw', 0.0, 0.0, 150), ('raw', 0.2, -0.3, 100)]),
    'rocker_steering_across_slope': (
        'rocker_bogie_6w', 'dry_sand_lll', 'slope:10', 0.5 * math.pi,
        [('twist', 0.1, 0.2, 150), ('twist', -0.1, 0.0, 100), ('twist', 0.0, 0.4, 100),
         ('raw', 0.08, -0.2, 100)]),
    'rocker_lunar_pushed': (
        'rocker_bogie_6w', 'lunar_regolith', 'random:3', 0.0,
        [('twist', 0.1, 0.0, 100), ('force', 20.0, -10.0, 150), ('twist', 0.0, 0.0, 100)]),
}


@pytest.mark.parametrize('name', sorted(SCENARIOS))
def test_compiled_step_reproduces_the_reference_step(name):
    rover, soil, terrain, yaw, script = SCENARIOS[name]
    ref, a = _drive(False, rover, soil, terrain, yaw, script, 25)
    fast, b = _drive(True, rover, soil, terrain, yaw, script, 25)
    assert a.shape == b.shape
    # The two paths round differently (numpy stages against scalar loops, ~1e-16
    # per step); over these 350-550-step drives the difference grows to
    # up to 4e-12 (El-Dorado II's turn in place after the reversal); a wrong
    # stage would differ by orders more.
    np.testing.assert_allclose(b, a, rtol=1e-11, atol=1e-11)
    sa, sb = ref.snapshot(), fast.snapshot()
    assert sa.time == sb.time and sa.step == sb.step and sa.mobility == sb.mobility
    weight = ref._weight
    for field in ('normal_forces', 'drawbar_pull', 'side_force', 'wheel_wrenches'):
        np.testing.assert_allclose(getattr(sb, field), getattr(sa, field), rtol=0,
                                   atol=1e-11 * weight, err_msg=field)
    for field in ('sinkage', 'slip', 'skid', 'contact_points', 'contact_frames', 'theta_cl',
                  'plastic_sinkage', 'friction_anchor', 'commanded_wheel_speeds',
                  'commanded_steering'):
        np.testing.assert_allclose(getattr(sb, field), getattr(sa, field), rtol=0, atol=1e-11,
                                   err_msg=field)
    np.testing.assert_allclose(sb.motor_torques, sa.motor_torques, rtol=0, atol=1e-9)
    assert sb.energy_used == pytest.approx(sa.energy_used, rel=1e-12, abs=1e-12)
    assert fast.substep_retries == ref.substep_retries


def test_step_n_in_one_call_equals_n_single_steps():
    """The run length of a compiled call does not change the trajectory (bit for bit)."""
    script = SCENARIOS['rocker_steering_across_slope'][4]
    _, a = _drive(True, 'rocker_bogie_6w', 'dry_sand_lll', 'slope:10', 0.5 * math.pi, script, 1)
    _, b = _drive(True, 'rocker_bogie_6w', 'dry_sand_lll', 'slope:10', 0.5 * math.pi, script, 50)
    # a (chunk 1) has one row per step; keep the rows at b's chunk ends
    ends = []
    n = 0
    for *_, steps in script:
        for k in range(0, steps, 50):
            n += min(50, steps - k)
            ends.append(n - 1)
    np.testing.assert_array_equal(a[ends], b)


def test_set_soil_switches_the_forces_and_keeps_the_state():
    """set_soil: the state carries on; with the soil it already has nothing changes
    (bit for bit); another soil changes the forces; a bad soil changes nothing."""
    a = Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    b = Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    for s in (a, b):
        s.set_body_twist(0.15, 0.0)
        s.step(100)
    b.set_soil('toyoura_flat')
    a.step(100)
    b.step(100)
    np.testing.assert_array_equal(_state(a), _state(b))
    before = _state(b)
    b.set_soil('lunar_regolith')
    np.testing.assert_array_equal(_state(b), before)
    assert b.soil.name == 'lunar_regolith'
    with pytest.raises(Exception):
        b.set_soil('no_such_soil_name')
    assert b.soil.name == 'lunar_regolith'
    a.step(100)
    b.step(100)
    assert not np.allclose(a.snapshot().slip, b.snapshot().slip, atol=1e-4)


def test_steps_the_kernel_hands_back_are_retried_by_the_reference_path():
    """El-Dorado II dropped from 0.2 m onto toyoura_flat: the touch-down step
    trips a guard at the full step (the only retry found once the active-set
    re-solve stopped the wheel overshoots that used to need them: 0 in the first
    100 stress drives); the compiled path leaves that step to the reference
    path's substep retries, and the two runs agree."""
    out = {}
    for compiled in (True, False):
        sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat', compiled=compiled)
        sim.reset(0.0, 0.0, 0.0, drop_height=0.2)
        rows = []
        for _ in range(8):
            sim.step(25)
            rows.append(_state(sim))
        out[compiled] = (sim.substep_retries, np.array(rows))
    assert out[True][0] == out[False][0] >= 1
    # the impact amplifies the two paths' rounding (1.2e-10 m/s on 2.4e-4 m/s
    # wheel-centre rates 50 steps after touch-down)
    np.testing.assert_allclose(out[True][1], out[False][1], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize('rover,soil,terrain,yaw', [
    ('el_dorado_ii', 'toyoura_flat', 'random:7', 0.3),
    ('rocker_bogie_6w', 'lunar_regolith', 'slope:15', 2.0)])
def test_compiled_set_down_reproduces_the_reference_set_down(rover, soil, terrain, yaw):
    """The set-down's settling loop runs compiled too: same rest state, same holding
    torques, and the drive after it agrees."""
    sims = {}
    for compiled in (False, True):
        sim = Simulator(rover, soil, terrain, compiled=compiled)
        sim.reset(0.5, 0.5, yaw)
        sims[compiled] = sim
    a, b = sims[False], sims[True]
    np.testing.assert_allclose(_state(b), _state(a), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b._motors.integral, a._motors.integral, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(b.snapshot().normal_forces, a.snapshot().normal_forces,
                               rtol=0, atol=1e-9 * a._weight)
    assert b.time == a.time == 0.0 and b.steps == a.steps == 0
    for s in (a, b):
        s.set_body_twist(0.1, 0.1)
        s.step(100)
    np.testing.assert_allclose(_state(b), _state(a), rtol=1e-12, atol=1e-12)
