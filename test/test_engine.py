"""Tests of the simulation engine (terrasim_ros.core.engine) on the real modules.

References are independent of the engine: the terramechanics steady-state
solver (sinkage that carries a load, slip where F_DP = 0), exact identities
(the differential q1 = -q2, byte-identical reruns), and physical orderings
(more pull or a steeper slope gives more slip, positive wz turns left).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from terrasim_ros.core import terramechanics as tm
from terrasim_ros.core.actuators import SteeringServos, WheelMotors
from terrasim_ros.core.engine import (DEFAULT_DT, CommandError, SimulationError, Simulator,
                                      Snapshot)
from terrasim_ros.core.rover import load_rover
from terrasim_ros.core.spatial import quat_to_matrix
from terrasim_ros.core.terrain import terrain_from_spec


def _yaw(snap: Snapshot) -> float:
    R = quat_to_matrix(snap.base_quaternion)
    return math.atan2(R[1, 0], R[0, 0])


def _drive(sim: Simulator, speed: float, t_ramp: float, t_total: float) -> None:
    """Ramp all wheel commands from 0 to ``speed`` rad/s over ``t_ramp`` s, then hold."""
    n_ramp = max(1, int(round(t_ramp / 0.05)))
    per = int(round(0.05 / sim.dt))
    for k in range(n_ramp):
        sim.set_wheel_speeds(np.full(sim.nw, speed * (k + 1) / n_ramp))
        sim.step(per)
    sim.step(int(round((t_total - t_ramp) / sim.dt)))


@pytest.fixture(scope='module')
def flat_sim():
    return Simulator('el_dorado_ii', 'toyoura_flat', 'flat')


# ---------------------------------------------------------------- set-down, drop, rest

def test_reset_carries_the_weight_at_rest(flat_sim):
    sim = flat_sim
    sim.reset(0.0, 0.0, 0.3)
    s = sim.snapshot()
    assert s.time == 0.0 and s.step == 0
    assert abs(_yaw(s) - 0.3) < 1e-6
    assert np.all(s.in_contact)
    assert math.isclose(s.normal_forces.sum(), sim._weight, rel_tol=0.02)
    # each wheel sinks about the steady-state sinkage of its static load (independent solver)
    m = sim.model
    w = m.wheels[0]
    for k in range(sim.nw):
        z_ref = tm.steady_state_sinkage(load=float(s.normal_forces[k]), slip=0.0, soil=sim.soil,
                                        radius=w.radius, width=w.width, lug_height=w.lug_height,
                                        shearing_radius=w.shearing_radius,
                                        deformation_radius=w.deformation_radius)
        assert s.sinkage[k] == pytest.approx(z_ref, abs=1.5e-3)


@pytest.mark.parametrize('rover', ['rocker_bogie_6w', 'el_dorado_ii'])
def test_set_down_on_rough_terrain_conforms(rover):
    """Set-down on rough ground (random:0, random:7; (0, 0) is on rough ground for the
    1.4 m rocker-bogie): no error, every wheel in contact, each sinkage within 3x the
    flat-ground one and near the steady-state sinkage of its own load (independent
    solver), the wheels carry the weight."""
    ref = Simulator(rover, 'toyoura_flat', 'flat').snapshot().sinkage
    w = load_rover(rover).wheels[0]
    for terrain in ('random:0', 'random:7'):
        sim = Simulator(rover, 'toyoura_flat', terrain)          # set down at (0, 0), yaw 0
        for pose in (None, (2.0, 1.5, 1.0), (4.0, 3.0, -2.0)):
            if pose is not None:
                sim.reset(*pose)
            s = sim.snapshot()
            where = f'{rover} on {terrain} at {pose or (0.0, 0.0, 0.0)}'
            assert np.all(s.in_contact) and np.all(s.normal_forces > 0.0), where
            assert np.all(s.sinkage > 0.2 * ref.min()), (where, s.sinkage)
            assert np.all(s.sinkage < 3.0 * ref.max()), (where, s.sinkage)
            assert math.isclose(s.normal_forces.sum(), sim._weight, rel_tol=0.05), where
            for k in range(sim.nw):
                z_ref = tm.steady_state_sinkage(load=float(s.normal_forces[k]), slip=0.0,
                                                soil=sim.soil, radius=w.radius, width=w.width,
                                                lug_height=w.lug_height,
                                                shearing_radius=w.shearing_radius,
                                                deformation_radius=w.deformation_radius)
                assert s.sinkage[k] == pytest.approx(z_ref, abs=3e-3), (where, k)


def test_drop_from_5cm_no_bounce_no_creep():
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    sim.reset(0.0, 0.0, 0.0, drop_height=0.05)
    z, fn, sink, xy = [], [], [], []
    for _ in range(int(round(4.0 / sim.dt))):
        sim.step()
        s = sim.snapshot()
        z.append(s.base_position[2])
        fn.append(s.normal_forces.sum())
        sink.append(s.sinkage.min())
        xy.append(s.base_position[:2].copy())
    z, fn, sink, xy = np.array(z), np.array(fn), np.array(sink), np.array(xy)
    touch = int(np.argmax(fn > 0.0))
    assert 0 < touch < int(0.2 / sim.dt)                  # free fall ~0.1 s
    # no bounce: after the first touch no wheel leaves the soil (geometric
    # sinkage of every wheel > 0) and the soil never stops carrying the rover ...
    assert np.all(sink[touch + 1:] > 0.0)
    assert np.all(fn[touch:] > 0.0)
    # ... and the body does not rebound: after its lowest point it rises by the
    # elastic recovery of the unloading line only (<= z_max / kappa ~ 0.7 mm)
    low = int(np.argmin(z))
    assert np.max(z[low:]) - z[low] < 1.5e-3
    assert np.max(z[low:]) - z[-1] < 1e-3
    # at rest within 2 s: the body is still, the wheels carry the weight
    k2 = int(round(2.0 / sim.dt)) - 1
    s = sim.snapshot()
    assert np.abs(z[k2:] - z[-1]).max() < 2e-4
    assert np.linalg.norm(s.base_linear_velocity) < 1e-3
    assert math.isclose(s.normal_forces.sum(), sim._weight, rel_tol=0.02)
    # no creep over the last 2 s
    assert np.max(np.hypot(*(xy[k2:] - xy[k2]).T)) < 2e-4


# ---------------------------------------------------------------- driving

@pytest.mark.slow
def test_straight_steady_state_matches_terramechanics():
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    _drive(sim, 3.0, 1.0, 12.0)
    s = sim.snapshot()
    W = sim._weight
    assert s.base_linear_velocity[0] > 0.2
    assert abs(s.base_linear_velocity[1]) < 0.01
    # (no sign check on the slip: with r_s = r + h the model's free-rolling slip is
    # slightly negative; the reference below decides)
    # the soil pushes as much as it resists: sum of drawbar pulls ~ 0
    assert abs(s.drawbar_pull.sum()) < 0.02 * W
    # per wheel: the slip at which a wheel carrying this load has F_DP = 0
    w = sim.model.wheels[0]
    geom = dict(radius=w.radius, width=w.width, lug_height=w.lug_height,
                shearing_radius=w.shearing_radius, deformation_radius=w.deformation_radius)
    wbar = float(s.normal_forces.mean())
    for k in range(sim.nw):
        load = float(s.normal_forces[k])

        def dp(slip):
            z = tm.steady_state_sinkage(load=load, slip=slip, soil=sim.soil, **geom)
            f = tm.wheel_soil_forces(sinkage=np.array([z]), slip=np.array([slip]),
                                     skid=np.zeros(1), soil=sim.soil, mean_normal_force=wbar, **geom)
            return float(f.drawbar_pull[0])

        s_ref = brentq(dp, -0.3, 0.9)
        assert s.slip[k] == pytest.approx(s_ref, abs=0.03), k


def test_skid_steer_positive_wz_turns_left(flat_sim):
    sim = flat_sim
    sim.reset(0.0, 0.0, 0.0)
    sim.set_body_twist(0.15, 0.3)
    sim.step(20)       # the command limits ramp the twist up
    cmd = sim.snapshot().commanded_wheel_speeds
    left = sim.model.wheel_position_nominal[:, 1] > 0
    assert np.all(cmd[~left] > cmd[left])
    sim.step(int(round(3.0 / sim.dt)))
    s = sim.snapshot()
    assert _yaw(s) > 0.1
    sim.reset(0.0, 0.0, 0.0)
    sim.set_body_twist(0.15, -0.3)
    sim.step(int(round(3.0 / sim.dt)))
    assert _yaw(sim.snapshot()) < -0.1


def _steady_slip(soil, terrain, force, t=6.0):
    """Mean slip after driving at 3 rad/s for ``t`` s; ``force`` (N) is applied once moving."""
    sim = Simulator('el_dorado_ii', soil, terrain)
    _drive(sim, 3.0, 1.0, 2.0)
    sim.set_external_force(force)
    sim.step(int(round((t - 2.0) / sim.dt)))
    return float(np.mean(sim.snapshot().slip))


@pytest.mark.slow
def test_external_backward_force_increases_slip():
    s0 = _steady_slip('toyoura_flat', 'flat', [0.0, 0.0, 0.0])
    s1 = _steady_slip('toyoura_flat', 'flat', [-30.0, 0.0, 0.0])
    assert s1 > s0 + 0.05


@pytest.mark.slow
def test_slope_slip_grows_with_slope():
    s0 = _steady_slip('toyoura_slope', 'slope:0', [0.0, 0.0, 0.0])
    s6 = _steady_slip('toyoura_slope', 'slope:4', [0.0, 0.0, 0.0])
    assert s6 > s0 + 0.03


# ---------------------------------------------------------------- exactness, determinism

def _run_bytes():
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'random:3', dt=DEFAULT_DT)
    sim.reset(1.0, 1.0, 0.5)
    sim.set_body_twist(0.2, 0.1)
    sim.step(150)
    s = sim.snapshot()
    return b''.join(np.ascontiguousarray(getattr(s, f)).tobytes() for f in (
        'base_position', 'base_quaternion', 'base_linear_velocity', 'base_angular_velocity',
        'joint_positions', 'joint_velocities', 'joint_efforts', 'wheel_wrenches', 'slip',
        'sinkage')), s


def test_determinism_and_differential_exact():
    a, s = _run_bytes()
    b, _ = _run_bytes()
    assert a == b
    names = s.joint_names
    q1 = s.joint_positions[names.index('rocker_left_joint')]
    q2 = s.joint_positions[names.index('rocker_right_joint')]
    assert q1 != 0.0 and q1 == -q2
    assert s.joint_velocities[names.index('rocker_left_joint')] == \
        -s.joint_velocities[names.index('rocker_right_joint')]


def test_world_wrench_matches_contact_module():
    from terrasim_ros.core.contact import wrench_to_world
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'random:2')
    sim.reset(1.0, 1.0, 0.3)
    sim.set_body_twist(0.2, 0.2)
    sim.step(60)
    info = sim._last
    ref = wrench_to_world(info['con'], info['wc'], radius=sim.model.wheel_radius)
    np.testing.assert_allclose(info['ww'], ref, rtol=1e-12, atol=1e-12)


def test_snapshot_is_frozen_and_shaped(flat_sim):
    s = flat_sim.snapshot()
    nw = flat_sim.nw
    assert s.contact_points.shape == (nw, 3) and s.contact_frames.shape == (nw, 3, 3)
    assert s.wheel_wrenches.shape == (nw, 6)
    assert len(s.joint_names) == flat_sim.model.nq_full == s.joint_positions.shape[0]
    for k in range(nw):
        F = s.contact_frames[k]
        np.testing.assert_allclose(F.T @ F, np.eye(3), atol=1e-12)
    with pytest.raises(ValueError):
        s.base_position[0] = 1.0
    with pytest.raises(Exception):
        s.time = 3.0
    # Eq. 30 layout: force (F_DP, F_S, F_N)
    np.testing.assert_array_equal(s.wheel_wrenches[:, 2], s.normal_forces)
    np.testing.assert_array_equal(s.wheel_wrenches[:, 0], s.drawbar_pull)


# ---------------------------------------------------------------- errors

def _state_bytes(sim):
    st = sim.state
    return b''.join(np.asarray(getattr(st, f)).tobytes() for f in (
        'base_position', 'base_quaternion', 'q', 'base_linear_velocity', 'base_angular_velocity',
        'qdot')) + repr(sim.time).encode()


@pytest.mark.parametrize('call', [
    lambda s: s.set_wheel_speeds([1.0, math.nan, 0.0, 0.0]),
    lambda s: s.set_wheel_speeds([1.0, 2.0]),
    lambda s: s.set_steering([0.1]),
    lambda s: s.set_body_twist(math.inf, 0.0),
    lambda s: s.set_external_force([0.0, math.nan, 0.0]),
    lambda s: s.reset(0.0, math.nan, 0.0),
    lambda s: s.reset(0.0, 0.0, 0.0, drop_height=-1.0),
    lambda s: s.step(-1),
    lambda s: s.step(1.5),
])
def test_bad_commands_raise_and_leave_state(flat_sim, call):
    before = _state_bytes(flat_sim)
    cmd = flat_sim.snapshot().commanded_wheel_speeds.copy()
    with pytest.raises(CommandError) as info:
        call(flat_sim)
    assert isinstance(info.value, ValueError)
    assert _state_bytes(flat_sim) == before
    np.testing.assert_array_equal(flat_sim.snapshot().commanded_wheel_speeds, cmd)


def test_absurd_state_raises_simulation_error_and_keeps_last_state():
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    sim.step(3)
    sim.set_external_force([0.0, 0.0, 1e7])            # launches the rover
    before = _state_bytes(sim)
    with pytest.raises(SimulationError) as info:
        sim.step(10)
    err = info.value
    assert isinstance(err, RuntimeError)
    assert err.step == 4 and 'step 4' in str(err)
    assert 'speed' in err.cause
    assert _state_bytes(sim) == before
    snap = sim.snapshot()
    assert all(np.all(np.isfinite(getattr(snap, f))) for f in ('base_position', 'wheel_wrenches'))


def test_constructor_errors():
    with pytest.raises(ValueError):
        Simulator('el_dorado_ii', 'toyoura_flat', 'flat', dt=0.0)
    with pytest.raises(ValueError):
        Simulator('el_dorado_ii', 'toyoura_flat', 'flat', dt=math.nan)
    with pytest.raises(TypeError):
        Simulator(3, 'toyoura_flat', 'flat')
    with pytest.raises(ValueError):
        Simulator('el_dorado_ii', 'toyoura_flat', 'slope:abc')


# ---------------------------------------------------------------- terrain swap, rocker-bogie

def test_set_terrain_mid_run():
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    sim.set_wheel_speeds(np.full(4, 2.0))
    sim.step(100)
    s0 = sim.snapshot()
    dem = terrain_from_spec('slope:8')
    sim.set_terrain(dem)
    s1 = sim.snapshot()
    assert sim.terrain is dem
    assert s1.time == s0.time
    # (the viscous stick force lets a rover at rest on a slope creep at ~ g sin(theta) tau_stick
    # while it settles; docs/engine.md)
    np.testing.assert_allclose(s1.base_position[:2], s0.base_position[:2], atol=0.05)
    assert abs(_yaw(s1) - _yaw(s0)) < 1e-3
    # now resting on the slope: pitched nose-up by about 8 deg, wheels loaded
    R = quat_to_matrix(s1.base_quaternion)
    pitch = -math.asin(R[2, 0])
    assert pitch == pytest.approx(-math.radians(8.0), abs=math.radians(1.0)) or \
        pitch == pytest.approx(math.radians(8.0), abs=math.radians(1.0))
    assert np.all(s1.in_contact)
    np.testing.assert_array_equal(s1.commanded_wheel_speeds, np.full(4, 2.0))
    sim.step(50)
    assert sim.snapshot().time > s1.time


def test_rocker_bogie_runs_and_steers():
    sim = Simulator('rocker_bogie_6w', 'toyoura_flat', 'flat')
    assert sim.ns == 4
    sim.set_body_twist(0.1, 0.05)
    cmd = sim.snapshot().commanded_steering
    assert np.all(np.abs(cmd) > 0.0)
    sim.step(int(round(2.0 / sim.dt)))
    s = sim.snapshot()
    assert np.all(np.isfinite(s.base_position))
    assert s.base_position[0] > 0.05
    assert _yaw(s) > 0.0
    idx = [s.joint_names.index(st.joint) for st in sim.model.steering]
    np.testing.assert_allclose(s.joint_positions[idx], np.clip(
        cmd, [st.lower for st in sim.model.steering], [st.upper for st in sim.model.steering]),
        atol=0.02)


# ---------------------------------------------------------------- actuators alone

def test_wheel_motor_limits_and_anti_windup():
    m = WheelMotors(kp=[2.0], ki=[10.0], max_torque=[1.0], max_speed=[5.0], dt=0.01)
    tau, damp = m.torque(np.array([100.0]), np.array([0.0]))
    assert tau[0] == 1.0 and damp[0] == 0.0               # saturated
    assert m.integral[0] == 0.0                            # no wind-up while saturated
    m.reset()
    tau, damp = m.torque(np.array([0.1]), np.array([0.0]))
    assert tau[0] == pytest.approx(0.2) and damp[0] == 2.0
    assert m.integral[0] == pytest.approx(0.001)
    tau, _ = m.torque(np.array([0.0]), np.array([-100.0]))   # command clipped to +-5 first
    assert tau[0] == 1.0


def test_steering_servo_rate_and_angle_limits():
    s = SteeringServos(lower=[-0.5], upper=[0.5], max_rate=[1.0], kp=[10.0], kd=[1.0],
                       max_torque=[100.0], dt=0.1)
    s.reset(np.zeros(1))
    for _ in range(3):
        s.torque(np.array([2.0]), np.zeros(1), np.zeros(1))
    assert s.reference[0] == pytest.approx(0.3)            # 1 rad/s for 0.3 s
    for _ in range(10):
        s.torque(np.array([2.0]), np.zeros(1), np.zeros(1))
    assert s.reference[0] == pytest.approx(0.5)            # clipped to the upper limit


@pytest.mark.parametrize('rover', ['el_dorado_ii', 'rocker_bogie_6w'])
def test_fast_dynamics_path_matches_public_api(rover):
    from terrasim_ros.core import dynamics as dyn
    from terrasim_ros.core.engine import _TermsDynamics, _PublicDynamics, _pick_dynamics
    model = load_rover(rover)
    g = np.array(dyn.GRAVITY)
    assert isinstance(_pick_dynamics(model, g), _TermsDynamics)  # else: slow fallback in use
    rng = np.random.default_rng(7)
    st = dyn.state_at_rest(model, position=(1.0, 2.0, 0.5), yaw=-0.7,
                           q=0.2 * rng.standard_normal(model.nq))
    st.base_linear_velocity = rng.standard_normal(3)
    st.base_angular_velocity = rng.standard_normal(3)
    st.qdot = rng.standard_normal(model.nq)
    tau, bw, ww = rng.standard_normal(model.nq), rng.standard_normal(6), rng.standard_normal((model.nw, 6))
    a, b = _PublicDynamics(model, g), _TermsDynamics(model, g)
    ka, kb = a.kinematics(st), b.kinematics(st)
    np.testing.assert_allclose(kb.wheel_centres, ka.wheel_centres, atol=1e-13)
    np.testing.assert_allclose(kb.base_com, ka.base_com, atol=1e-13)
    np.testing.assert_allclose(b.wheel_jacobians(), a.wheel_jacobians(), atol=1e-12)
    Ha, fa = a.mass_and_forces(tau, bw, ww)
    Hb, fb = b.mass_and_forces(tau, bw, ww)
    np.testing.assert_allclose(Hb, Ha, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fb, fa, rtol=1e-9, atol=1e-9)
    # and f really is H phidd of the public forward dynamics
    phidd = dyn.forward_dynamics(model, st, tau=tau, base_wrench=bw, wheel_wrenches=ww, gravity=g)
    np.testing.assert_allclose(np.linalg.solve(Hb, fb), phidd, rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------- static friction on slopes

def test_parked_on_15deg_slope_stays_put():
    """Set down on a 15 deg Toyoura slope with zero command: static friction (the
    anchored contact spring) and the holding motors keep it in place (the old
    viscous stick force let it creep at ~ g sin(theta) tau_s, cm/s)."""
    sim = Simulator('el_dorado_ii', 'toyoura_slope', 'slope:15')
    sim.reset(0.5, 0.0, 0.0)
    p0 = sim.snapshot().base_position.copy()
    sim.step(int(round(5.0 / sim.dt)))
    s = sim.snapshot()
    assert np.linalg.norm(s.base_position - p0) < 1e-4          # < 0.1 mm over 5 s
    assert np.linalg.norm(s.base_linear_velocity) < 1e-5
    # statics of the held rover along and normal to the slope (independent of the model)
    th = math.radians(15.0)
    assert s.drawbar_pull.sum() == pytest.approx(sim._weight * math.sin(th), rel=0.02)
    assert s.normal_forces.sum() == pytest.approx(sim._weight * math.cos(th), rel=0.02)
    # the held force is within the soil's shear strength: Mohr-Coulomb c A + F_N tan(phi)
    assert np.all(np.abs(s.drawbar_pull) < s.normal_forces * math.tan(sim.soil.friction_angle)
                  + 1.0)


@pytest.mark.slow
def test_climb_sweep_from_rest_slip_grows_with_slope():
    """0-15 deg from rest at the scenario's 1 rad/s: no SimulationError, the rover
    climbs, the steady slip grows with the slope and the steady drawbar pull
    balances m g sin(slope)."""
    slips = []
    for deg in (0.0, 6.0, 12.0, 15.0):
        sim = Simulator('el_dorado_ii', 'toyoura_slope', f'slope:{deg}')
        sim.reset(0.5, 0.0, 0.0)
        x0 = sim.snapshot().base_position[0]
        sim.set_wheel_speeds(np.full(sim.nw, 1.0))
        sim.step(int(round(2.5 / sim.dt)))
        acc, dp = [], []
        for _ in range(10):
            sim.step(int(round(0.1 / sim.dt)))
            acc.append(sim.snapshot().slip.mean())
            dp.append(sim.snapshot().drawbar_pull.sum())
        assert sim.snapshot().base_position[0] > x0 + 0.1              # it climbs
        assert np.mean(dp) == pytest.approx(sim._weight * math.sin(math.radians(deg)), abs=3.0)
        slips.append(float(np.mean(acc)))
    assert all(b > a + 0.02 for a, b in zip(slips, slips[1:])), slips


# Forward-then-turn manoeuvres (n_settle, n_forward, n_turn steps; turn command
# (vx m/s, wz rad/s)).  The first twelve ended in SimulationError (a wheel at
# 70-430 rad/s, or the base at 27 m/s) before the rest blend's linearisation was
# made dissipative: an inner wheel slowing or reversing through the hand-over
# band got a negative soil damping ~ -(H_ii / dt + kp) from the blend weight's
# speed derivative and the implicit system became singular (docs/engine.md).
_TURN_MANOEUVRES = (
    (50, 570, 623, 0.1, -0.5), (84, 618, 561, 0.15, 0.5), (50, 591, 599, 0.15, -0.5),
    (45, 614, 625, 0.1, 0.8), (75, 608, 605, 0.15, 0.8), (44, 622, 610, 0.15, 0.8),
    (96, 627, 587, 0.15, 0.5), (76, 628, 568, 0.1, 0.5), (75, 624, 563, 0.0, 0.3),
    (118, 633, 571, 0.2, 0.8), (102, 573, 563, 0.1, 0.3), (64, 602, 563, 0.0, 0.3),
    (40, 560, 560, 0.0, 0.5), (60, 580, 600, 0.0, -0.5), (80, 600, 620, 0.0, 0.8),
    (100, 620, 580, 0.2, -0.5), (70, 590, 590, 0.2, 0.3), (90, 610, 570, 0.1, -0.5),
    (55, 575, 635, 0.05, 0.8), (110, 630, 600, 0.15, -0.8),
)


def test_forward_then_turn_then_stop_never_fails():
    """Skid-steer: 0.25 m/s forward, then a turn in which the inner wheels slow,
    stop or reverse through the static-friction hand-over band (u < 0.1 m/s),
    then stop.  Every run completes, the wheels stay within their speed limit,
    and the soil's damping of every wheel's spin (the diagonal of C at the
    wheel coordinates) is never negative: static friction is a damper there and
    the paper's forces do not depend on the spin within a step."""
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    limit = np.array([w.max_speed for w in sim.model.wheels])
    wd = sim._wheel_dof
    for n0, n_fwd, n_turn, vx, wz in _TURN_MANOEUVRES:
        sim.reset(0.0, 0.0, 0.0)
        sim.step(n0)
        sim.set_body_twist(0.25, 0.0)
        sim.step(n_fwd)
        sim.set_body_twist(vx, wz)
        c_min = 0.0
        w_max = 0.0
        for _ in range(n_turn):
            sim.step(1)
            c_min = min(c_min, float(np.diag(sim._C)[wd].min()))
            w_max = max(w_max, float(np.max(np.abs(sim.snapshot().wheel_speeds) / limit)))
        sim.set_body_twist(0.0, 0.0)
        sim.step(300)
        s = sim.snapshot()
        assert w_max <= 1.0, (n0, n_fwd, n_turn, vx, wz)
        assert c_min > -1e-6, (n0, n_fwd, n_turn, vx, wz)
        assert np.all(np.abs(s.wheel_speeds) < 0.05), (n0, n_fwd, n_turn, vx, wz)
        assert np.linalg.norm(s.base_linear_velocity) < 0.01


def test_drawbar_pull_steady_state_matches_terramechanics():
    """Under a 60 N pull the rover settles within seconds at the slip where the
    wheels' steady drawbar pulls (independent terramechanics solve at the loads
    the engine reports) add up to the pull.  The rut memory once held the wheels
    in the sinkage of the start-up transient, so the slip crept down over tens
    of seconds (0.42 at 6 s, 0.32 at 30 s against 0.19)."""
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    sim.step(100)
    sim.set_wheel_speeds(np.full(sim.nw, 1.0))
    pull = 60.0
    sim.set_external_force(np.array([-pull, 0.0, 0.0]))
    sim.step(int(round(8.0 / sim.dt)))
    s = sim.snapshot()
    w = sim.model.wheels[0]
    geom = dict(radius=w.radius, width=w.width, lug_height=w.lug_height,
                shearing_radius=w.shearing_radius, deformation_radius=w.deformation_radius)
    loads = [float(f) for f in s.normal_forces]
    wbar = float(np.mean(loads))

    def total_dp(slip):
        dp = 0.0
        for load in loads:
            z = tm.steady_state_sinkage(load=load, slip=slip, soil=sim.soil, **geom)
            f = tm.wheel_soil_forces(sinkage=np.array([z]), slip=np.array([slip]),
                                     skid=np.zeros(1), soil=sim.soil, mean_normal_force=wbar, **geom)
            dp += float(f.drawbar_pull[0])
        return dp

    s_ref = brentq(lambda x: total_dp(x) - pull, -0.3, 0.6)
    assert abs(s.drawbar_pull.sum() - pull) < 0.5
    assert np.all(np.abs(s.slip - s_ref) < 0.02), (s.slip, s_ref)


def test_raw_step_to_max_speed_does_not_carry_a_light_wheel_through_the_governor():
    """rocker_bogie_6w (light wheels, max_speed 1 rad/s) from rest, raw wheel
    speeds beyond max_speed: the torque-saturated motors accelerate the wheels
    into the governor band within a step; the governor's re-solve keeps them
    on its line (it peaked at 1.146 max_speed on the second step before)."""
    sim = Simulator('rocker_bogie_6w', 'toyoura_slope', 'flat')
    sim.reset(0.5, 0.5, 0.0)
    limit = np.array([w.max_speed for w in sim.model.wheels])
    sim.set_wheel_speeds(3.0 * limit * np.array([1, -1] * (sim.nw // 2)))
    peak = 0.0
    for _ in range(200):
        sim.step(1)
        peak = max(peak, float(np.max(np.abs(sim.snapshot().wheel_speeds) / limit)))
    # at most the governor line's 2 % under the rolling load, and the wheels did get there
    assert 0.95 < peak <= 1.02


@pytest.mark.parametrize('compiled', [True, False])
def test_raw_reversal_at_speed_stays_within_max_speed(compiled):
    """rocker_bogie_6w rolling at 0.8 max_speed, then a raw wheel-speed step to
    -max_speed on one side (a turn-in-place reversal, stress seed 145): the
    saturated law alone would throw a light wheel to -14 rad/s within a step,
    the governor's +max_torque piece there back up; the re-solve has to find the
    governor line between them (it cycled and kept -1.198 max_speed, via a
    substep retry, before)."""
    sim = Simulator('rocker_bogie_6w', 'hit_lss1', 'flat', compiled=compiled)
    sim.reset(0.5, 0.5, 0.0)
    limit = np.array([w.max_speed for w in sim.model.wheels])
    sim.set_wheel_speeds(0.8 * limit)
    sim.step(400)
    assert np.all(sim.snapshot().wheel_speeds > 0.7 * limit)
    right = np.array([1.0, -1.0] * (sim.nw // 2))        # wheels 1, 3, 5 reverse
    sim.set_wheel_speeds(right * limit)
    peak = 0.0
    for _ in range(200):
        sim.step(1)
        peak = max(peak, float(np.max(np.abs(sim.snapshot().wheel_speeds) / limit)))
        # the reported motor torques are the applied ones, within the motors' limits
        assert np.all(np.abs(sim.snapshot().motor_torques) <= 60.0 + 1e-9)
    # the reversal's reaction through the bogies back-drives a braking wheel past
    # max_speed (with the governor line alone, 2.7 % for two steps, braking at
    # 16 N m); the braking line beyond max_speed holds it within 0.1 %
    assert 0.95 < peak <= 1.001
    assert sim.substep_retries == 0
