"""A rover stopped on flat ground comes to rest and stays there (no energy
from the soil model), and a steering joint ends at its mechanical stop.

Reference: energy.  On flat ground with the wheel motors holding zero speed,
nothing can supply kinetic energy after the stop: the soil is dissipative
(shear and compaction) and the stored elastic energy (static-friction springs,
unloading line) is bounded by a few mJ, so 1.5 s after a stop from a few
tenths of a m/s the rover's speed must be far below its driving speed.  Before
the pre-slip state unwound with shear (step.PRESLIP_UNWIND), a held force
outlived the reversal of a sliding wheel and these drives kept moving at
0.2-0.7 m/s (yaw rates up to 1.9 rad/s) with every wheel commanded to zero.
"""
from __future__ import annotations

import numpy as np
import pytest

from terrasim_ros.core.engine import Simulator
from terrasim_ros.stress import random_drive


def _energy(sim):
    """Kinetic energy (J) of the base as a point mass, and the snapshot."""
    s = sim.snapshot()
    m = sim.model.total_mass
    return 0.5 * m * float(s.base_linear_velocity @ s.base_linear_velocity), s


def _drive_38():
    """stress.random_drive(38) (El-Dorado II, dry sand, flat): turns, reversals and
    a reverse turn at (-0.22 m/s, -0.56 rad/s) stopped at 17.97 s, after which the
    rover yawed at up to 1.9 rad/s with every wheel commanded to 0."""
    d = random_drive(38)
    assert (d.rover, d.soil, d.terrain) == ('el_dorado_ii', 'dry_sand_lll', 'flat')
    assert not any(raw for (*_, raw) in d.segments)
    return d.yaw, [(t, vx, wz) for (t, vx, wz, _) in d.segments if (vx, wz) != (0.0, 0.0) or t < 17.0]


@pytest.mark.parametrize('rover, soil, yaw, schedule', [
    ('el_dorado_ii', 'dry_sand_lll') + _drive_38(),
    # slow reverse then stop (rocker-bogie, dry sand, 50 mm sinkage, where the model's
    # drawbar pull is negative at every slip): the rover slid on at 0.1-0.17 m/s
    ('rocker_bogie_6w', 'dry_sand_lll', 0.42, [(3.4, -0.05, 0.0)]),
])
def test_a_stopped_rover_on_flat_ground_comes_to_rest(rover, soil, yaw, schedule):
    """``schedule``: (end time s, vx m/s, wz rad/s) body-twist segments, then a stop."""
    sim = Simulator(rover, soil, 'flat')
    sim.reset(0.5, 0.5, yaw)
    peak = 0.0
    for (t_end, vx, wz) in schedule:
        sim.set_body_twist(vx, wz)
        while sim.time < t_end - 1e-9:
            sim.step(1)
            peak = max(peak, _energy(sim)[0])
    sim.set_body_twist(0.0, 0.0)
    sim.step(int(round(1.5 / sim.dt)))
    worst_v = worst_w = 0.0
    for _ in range(int(round(1.5 / sim.dt))):
        sim.step(1)
        e, s = _energy(sim)
        # no kinetic energy from nowhere: never above what the drive had
        assert e <= peak + 1e-9
        worst_v = max(worst_v, float(np.linalg.norm(s.base_linear_velocity)))
        worst_w = max(worst_w, float(abs(s.base_angular_velocity[2])))
    # (before the fix: 0.68 m/s and 1.9 rad/s (El-Dorado II); 0.17 m/s (rocker-bogie))
    assert worst_v < 0.02 and worst_w < 0.05, (worst_v, worst_w)
    assert np.all(np.isfinite(s.base_position))


def test_a_steering_joint_ends_at_its_mechanical_stop():
    """Steering-joint stops (the URDF <limit>, +-1.5 rad on rocker_bogie_6w):
    a servo driven past the limit (its command range widened here to +-3 rad,
    as a mis-set controller or a soil moment larger than the servo's would)
    holds the joint at the limit, into it by max_torque / stiffness only."""
    sim = Simulator('rocker_bogie_6w', 'toyoura_flat', 'flat')
    sim.reset(0.5, 0.5, 0.0)
    sim._servos.lower[:] = -3.0
    sim._servos.upper[:] = 3.0
    sim._servos.max_rate[:] = 2.0
    sim.set_steering(np.array([2.5, -2.5, 2.5, -2.5]))
    idx = np.array([sim.snapshot().joint_names.index(s.joint) for s in sim.model.steering])
    lim = np.array([s.upper for s in sim.model.steering])
    sim.step(int(round(3.0 / sim.dt)))
    q = np.abs(sim.snapshot().joint_positions[idx])
    # the servo (40 N m) against the stop (step.JOINT_STOP_STIFFNESS = 2e4 N m/rad): 2 mrad
    assert np.all(q > lim - 0.01) and np.all(q < lim + 0.005), q
