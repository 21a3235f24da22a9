"""Stops, starts, command limits and deep sinkage (issue 8).

References: the rover's static state (force ratios), the kinematic identity
v = r_s w (1 - s) for the command mapping, and the limiter's own bounds.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from terrasim_ros.core import step as step_module
from terrasim_ros.core import terramechanics as tm
from terrasim_ros.core.commands import AxisLimits, TwistLimiter
from terrasim_ros.core.engine import DEFAULT_DT, SimulationError, Simulator


SOILS = ('toyoura_flat', 'toyoura_slope', 'dry_sand_lll', 'hit_lss1', 'lunar_regolith')
ROVERS = ('el_dorado_ii', 'rocker_bogie_6w')


def _stop_run(raw: bool, rover: str = 'el_dorado_ii', soil: str = 'toyoura_flat'):
    sim = Simulator(rover, soil, 'flat')
    sim.reset(0.5, 0.5, 0.0)
    s0 = sim.snapshot()
    static_fn, static_z = s0.normal_forces.copy(), s0.sinkage.copy()

    def command(vx):
        if raw:
            w, _ = sim.wheel_commands_for_twist(vx, 0.0)
            sim.set_wheel_speeds(w)
        else:
            sim.set_body_twist(vx, 0.0)

    command(0.25)
    sim.step(int(round(4.0 / sim.dt)))
    z_before = sim.snapshot().sinkage.copy()
    command(0.0)
    fn_max = np.zeros(sim.nw)
    jump = 0.0
    w_max = 0.0
    for _ in range(int(round(2.0 / sim.dt))):
        sim.step(1)
        s = sim.snapshot()
        fn_max = np.maximum(fn_max, s.normal_forces)
        jump = max(jump, float(np.abs(s.sinkage - z_before).max()))
        w_max = max(w_max, float(np.abs(s.wheel_speeds).max()))
    return sim, static_fn, static_z, fn_max, jump, s


@pytest.mark.slow
@pytest.mark.parametrize('rover', ROVERS)
@pytest.mark.parametrize('soil', SOILS)
def test_stop_from_025_with_command_limits_keeps_forces_and_sinkage(rover, soil):
    """Both rovers, every shipped soil: a stop from 0.25 m/s through the rover's
    default command limits."""
    sim, static_fn, static_z, fn_max, jump, s = _stop_run(False, rover, soil)
    assert np.all(fn_max <= 1.5 * static_fn), fn_max / static_fn
    assert jump <= max(2e-3, 0.2 * float(static_z.max())), jump
    assert np.abs(s.base_linear_velocity).max() < 1e-3          # it did stop


@pytest.mark.slow
@pytest.mark.parametrize('rover', ROVERS)
@pytest.mark.parametrize('soil', SOILS)
def test_raw_wheel_step_to_zero_keeps_normal_forces_within_2_5x(rover, soil):
    sim, static_fn, static_z, fn_max, jump, s = _stop_run(True, rover, soil)
    assert np.all(fn_max <= 2.5 * static_fn), fn_max / static_fn
    assert np.abs(s.base_linear_velocity).max() < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize('rover', ROVERS)
@pytest.mark.parametrize('speed', (0.05, 0.08))
def test_slow_braking_stop_digs_no_deeper_than_the_rest_loading_curve(rover, speed):
    """A slow stop on deep sand, where the wheels brake at a rim speed of a few
    mm/s (slip -0.25 to -0.75, a ratio of vanishing speeds): each wheel's
    sinkage stays within 1.08 x the deeper of its sinkage before the stop and
    the model's sinkage at slip 0 for the largest load it carried in the stop
    (steady_state_sinkage, the paper's loading curve at rest).  Evaluated at
    the braking slip itself, the loading curve dug the wheels 10-17 % deeper
    (docs/engine.md, "Slow braking")."""
    sim = Simulator(rover, 'dry_sand_lll', 'flat')
    sim.reset(0.5, 0.5, 0.0)
    w = sim.model.wheels[0]
    geom = dict(radius=w.radius, width=w.width, lug_height=w.lug_height,
                shearing_radius=w.shearing_radius, deformation_radius=w.deformation_radius)
    sim.set_body_twist(speed, 0.0)
    sim.step(int(round(4.0 / sim.dt)))
    z_before = sim.snapshot().sinkage.copy()
    sim.set_body_twist(0.0, 0.0)
    fn_max = np.zeros(sim.nw)
    z_max = np.zeros(sim.nw)
    slip_min = 0.0
    for _ in range(int(round(2.0 / sim.dt))):
        sim.step(1)
        s = sim.snapshot()
        fn_max = np.maximum(fn_max, s.normal_forces)
        z_max = np.maximum(z_max, s.sinkage)
        slip_min = min(slip_min, float(s.slip.min()))
    assert slip_min < -0.2                 # the wheels did brake at a large slip
    z_rest = np.array([tm.steady_state_sinkage(load=float(f), slip=0.0, soil=sim.soil, **geom)
                       for f in fn_max])
    assert np.all(z_max <= 1.08 * np.maximum(z_before, z_rest)), z_max / np.maximum(z_before, z_rest)


@pytest.mark.slow
def test_body_twist_maps_through_rolling_radius():
    """At steady driving v = r_s w (1 - s) (definition of the driving slip); the
    command maps through r_s, so the commanded speed is reached at zero slip."""
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    sim.reset(0.0, 0.0, 0.0)
    sim.set_body_twist(0.2, 0.0)
    sim.step(int(round(6.0 / sim.dt)))
    s = sim.snapshot()
    rs = sim.model.wheel_shearing_radius
    np.testing.assert_allclose(s.commanded_wheel_speeds, 0.2 / rs, rtol=1e-12)
    v = float(s.base_linear_velocity[0])
    w = float(np.mean(s.wheel_speeds))
    slip = float(np.mean(s.slip))
    assert v == pytest.approx(float(rs[0]) * w * (1.0 - slip), rel=5e-3)
    assert v == pytest.approx(0.2, rel=0.03)          # the model's slip here is ~ -0.01


def test_twist_limiter_bounds_and_arrival():
    dt = 0.005
    lim = TwistLimiter(AxisLimits(0.5, 0.5, 1.0, 5.0), AxisLimits(1.0, 2.0, None, 20.0), dt)
    lim.set_target(2.0, -3.0)                      # clipped to the velocity limits
    assert tuple(lim.target) == (0.5, -1.0)
    vals, rates = [], []
    for _ in range(int(3.0 / dt)):
        vals.append(lim.step())
        rates.append(lim.rate.copy())
    vals, rates = np.array(vals), np.array(rates)
    assert np.abs(rates[:, 0]).max() <= 0.5 + 1e-12 and np.abs(rates[:, 1]).max() <= 2.0 + 1e-12
    assert np.all(vals[-1] == [0.5, -1.0]) and lim.settled
    assert np.all(vals[:, 0] <= 0.5) and np.all(vals[:, 1] >= -1.0)     # no overshoot
    # reverse: decelerate with max_deceleration toward zero, then accelerate
    lim.set_target(-0.5, 1.0)
    r = []
    for _ in range(int(4.0 / dt)):
        lim.step()
        r.append(lim.rate[0])
    assert min(r) >= -1.0 - 1e-12 and min(r) < -0.6     # deceleration limit (1.0) used
    assert lim.value[0] == -0.5


def test_twist_limiter_jerk_limited_until_arrival():
    dt = 0.005
    lim = TwistLimiter(AxisLimits(1.0, 1.0, None, 4.0), AxisLimits(), dt)
    lim.set_target(0.4, 0.0)
    rates = []
    while not lim.settled:
        lim.step()
        rates.append(lim.rate[0])
    d = np.abs(np.diff(rates)) / dt
    # jerk within its limit on every step but the last (arrival at the target)
    assert d[:-1].max() <= 4.0 * (1 + 1e-9)
    assert max(rates) <= 1.0 + 1e-12


def test_command_limits_from_rover_file_and_override():
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat')
    lim = sim.command_limits
    assert lim['linear'].max_acceleration == 0.5 and lim['angular'].max_jerk == 15.0
    sim.set_command_limits(linear=AxisLimits(max_acceleration=2.0))
    assert sim.command_limits['linear'].max_acceleration == 2.0
    assert sim.command_limits['angular'] is lim['angular']
    sim.set_body_twist(0.3, 0.0)
    sim.step(10)
    assert sim.commanded_twist[0] == pytest.approx(10 * DEFAULT_DT * 2.0, rel=1e-9)
    sim.set_wheel_speeds(np.zeros(sim.nw))          # raw commands bypass the limits
    assert np.all(sim.commanded_twist == 0.0)


def test_deep_sinkage_support_keeps_rising_past_the_model_clamp():
    """Past r (1 - cos 60 deg), where wheel_soil_forces clamps, the engine's
    support rises monotonically with sinkage and diverges before the rim."""
    sim = Simulator('el_dorado_ii', 'toyoura_slope', 'flat')
    r = float(sim.model.wheel_radius[0])
    zc = r * (1.0 - math.cos(tm.DEFAULT_MAX_ENTRY_ANGLE))
    z = np.linspace(0.5 * zc, 0.97 * r, 40)
    n = z.size
    geom = {k: np.full(n, float(v[0])) for k, v in sim._geom.items()}
    f = tm.wheel_soil_forces(sinkage=z, slip=np.full(n, 0.5), skid=np.zeros(n), soil=sim.soil,
                             **geom)
    sim._r2 = geom['radius']
    g = step_module.deep_sinkage(sim, f, z, np.full(n, 0.5))
    assert np.all(np.diff(g.normal) > 0.0)
    flat = ~f.clamped
    np.testing.assert_array_equal(g.normal[flat], f.normal[flat])     # unchanged below the clamp
    assert np.all(f.normal[f.clamped] == f.normal[f.clamped][0])        # the model alone is flat
    assert g.normal[-1] > 10.0 * f.normal[-1]


def test_substep_retry_recovers_a_step_whose_guard_fires_at_full_dt(monkeypatch):
    """A guard that fires at the full step only (injected into the real step) is
    recovered by substeps, counted, and the run goes on; one that fires at every
    step size raises SimulationError with the state left as it was.  (The guard is
    injected into the reference step, so the compiled path is switched off; the
    compiled path hands every step it does not commit to this same retry logic.)"""
    sim = Simulator('el_dorado_ii', 'toyoura_flat', 'flat', compiled=False)
    sim.set_body_twist(0.2, 0.0)
    sim.step(20)
    real = step_module.advance

    def guarded(s, **kw):
        if s.dt == DEFAULT_DT and s.steps == 25:
            step_module.fail(s, 'injected guard at full dt')
        return real(s, **kw)

    monkeypatch.setattr(step_module, 'advance', guarded)
    sim.step(10)
    assert sim.steps == 30 and sim.substep_retries == 1
    assert sim.last_retry == 'injected guard at full dt'
    before = sim.state

    def always(s, **kw):
        step_module.fail(s, 'injected guard at every dt')

    monkeypatch.setattr(step_module, 'advance', always)
    with pytest.raises(SimulationError, match='every dt'):
        sim.step(1)
    after = sim.state
    assert sim.steps == 30
    np.testing.assert_array_equal(after.base_position, before.base_position)
    np.testing.assert_array_equal(after.qdot, before.qdot)


@pytest.mark.slow
def test_recorded_wrenches_are_the_applied_ones_on_a_climb():
    """Linear momentum balance over the recorded wrenches: over a window of a
    15 deg climb, P(t2) - P(t1) = sum_steps dt (sum_w F_w + m g), with F_w the
    recorded wheel forces (inertial frame); momentum from dynamics.momentum."""
    from terrasim_ros.core.dynamics import momentum
    sim = Simulator('el_dorado_ii', 'toyoura_slope', 'slope:15')
    sim.reset(0.5, 0.5, 0.0)
    sim.set_wheel_speeds(np.full(sim.nw, 1.0))
    sim.step(int(round(6.0 / sim.dt)))
    m, g = sim.model.total_mass, sim.gravity
    p0 = momentum(sim.model, sim.state)[:3]
    impulse = np.zeros(3)
    for _ in range(int(round(2.0 / sim.dt))):
        sim.step(1)
        impulse += sim.dt * (sim._last['ww'][:, :3].sum(axis=0) + m * g)
    p1 = momentum(sim.model, sim.state)[:3]
    weight = m * float(np.linalg.norm(g))
    # mean force error over the window, against the weight
    err = np.abs((p1 - p0) - impulse).max() / 2.0
    assert err < 1e-3 * weight, err


@pytest.mark.slow
def test_random_drive_stop_where_the_slip_of_vanishing_speeds_dug_a_wheel_in():
    """Stress seed 680 (rocker_bogie_6w, toyoura_flat, stops through the command
    limits): stopping from 0.065 m/s, one wheel's instantaneous slip climbed to
    0.97 at a speed scale of 21 mm/s, and a sinkage slip relaxing toward it at
    rest (not over travel) dug that wheel in from 8.1 to 25.0 mm at its static
    load, 8.4 x the stop target.  The sinkage slip develops over travel only
    (docs/engine.md, "Slip-sinkage")."""
    from terrasim_ros.stress import random_drive, run_drive
    r = run_drive(random_drive(680))
    assert not r.failed
    assert r.limited_stop_fn_over_static['straight'] > 0.0       # it has a limited stop
    assert r.limited_stop_jump_over_target['straight'] <= 1.0, r.limited_stop_jump_over_target
