"""Tests of the ROS-free predictive-display core (terrasim_ros.predictive) and of
``Simulator.set_state``.

References: a second, independent Simulator driven by the commands as the
rover receives them (the "true" rover); the simulator node's own
``CommandMux`` for the command-timeout semantics; exact unicycle arcs for the
dead-reckoning baseline; exact identities (a state installed from a
snapshot continues as the original run).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from terrasim_ros.core.engine import CommandError, Simulator
from terrasim_ros.node_commands import TWIST as MUX_TWIST, Command, CommandMux
from terrasim_ros.predictive import Predictor, PredictorConfig, Telemetry
from terrasim_ros.predictive.baselines import dead_reckoning, unicycle
from terrasim_ros.predictive.commands import (CommandHistory, CommandHistoryError, Schedule,
                                              ScheduleCursor, make_event)
from terrasim_ros.predictive.ensemble import noisy_dem, perturbed_soil
from terrasim_ros.predictive.predictor import static_stability_limit
from terrasim_ros.predictive.telemetry import TelemetryError, state_from_telemetry

ROVER, SOIL, TERRAIN = 'el_dorado_ii', 'toyoura_flat', 'random:3'


def _course(t_end=9.0):
    """Operator commands at 10 Hz: straight 0.1 m/s, then a left turn."""
    return [make_event(0.1 * k, 'twist', (0.1 if 0.1 * k < 5 else 0.08, 0.0 if 0.1 * k < 2.5 else 0.15))
            for k in range(int(round(t_end / 0.1)))]


@pytest.fixture(scope='module')
def true_run():
    """The remote rover: a Simulator driven by the course as received (uplink 1.28 s),
    a snapshot at every step."""
    L_u = 1.28
    events = _course()
    sim = Simulator(ROVER, SOIL, TERRAIN)
    cursor = ScheduleCursor(Schedule.from_events(events, L_u, timeout=0.5), sim, 0.0)
    snaps = [sim.snapshot()]
    for n in range(int(round(9.0 / sim.dt))):
        cursor.advance(n * sim.dt)
        sim.step(1)
        snaps.append(sim.snapshot())
    return dict(events=events, snaps=snaps, dt=sim.dt, L_u=L_u, L_d=1.28)


@pytest.fixture(scope='module')
def predictor():
    return Predictor(ROVER, SOIL, TERRAIN, PredictorConfig(horizon=1.0, ensemble=1))


# ---------------------------------------------------------------- engine set_state

def test_set_state_continues_the_original_run(true_run):
    """A Simulator set to a mid-drive snapshot (pose, twist, joints, torques,
    sinkage, slip) and driven like the original stays on it to < 1 mm for 2 s."""
    snaps, dt = true_run['snaps'], true_run['dt']
    i0 = int(round(3.0 / dt))
    tel = Telemetry.from_snapshot(snaps[i0])
    sim = Simulator(ROVER, SOIL, TERRAIN)
    sim.step(3)
    t_before = sim.time
    cursor = ScheduleCursor(Schedule.from_events(true_run['events'], true_run['L_u'], timeout=0.5),
                            sim, 3.0)
    state, extras = state_from_telemetry(sim.model, tel.validated())
    sim.set_state(state, **extras)
    assert sim.time == t_before                                    # time carries on
    assert np.allclose(sim.state.base_position, snaps[i0].base_position)
    n = int(round(2.0 / dt))
    for k in range(n):
        cursor.advance(3.0 + k * dt)
        sim.step(1)
    err = np.linalg.norm(sim.state.base_position - snaps[i0 + n].base_position)
    assert err < 1e-3, err


def test_set_state_rejects_bad_state_and_changes_nothing():
    sim = Simulator(ROVER, SOIL, 'flat')
    before = sim.state
    bad = sim.state
    bad.base_linear_velocity[0] = float('nan')
    with pytest.raises(CommandError, match='base_linear_velocity'):
        sim.set_state(bad)
    with pytest.raises(CommandError):
        sim.set_state(sim.state, plastic_sinkage=[0.01])           # wrong length
    with pytest.raises(CommandError):
        sim.set_state('not a state')
    assert np.array_equal(sim.state.base_position, before.base_position)
    assert np.array_equal(sim.state.base_linear_velocity, before.base_linear_velocity)


# ---------------------------------------------------------------- exact model

@pytest.mark.parametrize('now', [3.5, 6.5])
def test_exact_model_prediction_matches_the_true_pose_to_1cm(true_run, predictor, now):
    """Same terrain and soil, no noise: the pose at t_eff (a command sent now takes
    effect) matches the true rover's to <= 1 cm; the delayed telemetry is far off."""
    snaps, dt, L_u, L_d = true_run['snaps'], true_run['dt'], true_run['L_u'], true_run['L_d']
    hist = predictor.new_history()
    for e in true_run['events']:
        if e.stamp <= now + 1e-9:
            hist.add(e.stamp, e.kind, e.values)
    tel = Telemetry.from_snapshot(snaps[int(round((now - L_d) / dt))])
    p = predictor.predict(tel, hist, now, L_u)
    assert p.t_eff == pytest.approx(now + L_u)
    truth = snaps[int(round(p.t_eff / dt))].base_position
    err = float(np.hypot(*(p.effect_pose[:2] - truth[:2])))
    delayed = float(np.hypot(*(tel.position[:2] - truth[:2])))
    assert err <= 0.01, err
    assert delayed > 0.2                     # the test would notice a prediction that did nothing
    # the committed path runs from the telemetry pose to the effect pose, the path onward
    assert np.allclose(p.committed[0, :3], tel.position, atol=1e-3)
    assert np.array_equal(p.committed[-1], p.path[0])
    assert p.times[-1] == pytest.approx(p.t_eff + 1.0)
    assert not p.stale and p.telemetry_age == pytest.approx(L_d, abs=dt)
    assert p.risk.failed == 0 and p.risk.immobilised == 0


# ---------------------------------------------------------------- commands

def test_schedule_timeout_matches_the_node_command_mux():
    """The rover-side command state of ScheduleCursor equals the simulator node's
    CommandMux (the reference) at every boundary, through a gap longer than the timeout."""
    class Recorder:
        nw, ns = 4, 0

        def __init__(self):
            self.wheels = None

        def set_body_twist(self, vx, wz):
            self.wheels = ('twist', vx, wz)

        def set_wheel_speeds(self, w):
            self.wheels = ('stop',) if not np.any(w) else ('wheels', tuple(w))

        def set_steering(self, a):
            pass
    stamps = [0.0, 0.1, 0.2, 1.5, 1.6]                 # a 1.3 s gap
    events = [make_event(s, 'twist', (0.1 * (i + 1), 0.0)) for i, s in enumerate(stamps)]
    uplink, dt = 0.3, 0.01
    rec = Recorder()
    cursor = ScheduleCursor(Schedule.from_events(events, uplink, timeout=0.5), rec, 0.0)
    mux, ref = CommandMux(timeout=0.5), Recorder()
    arrivals = [(e.stamp + uplink, e) for e in events]
    for n in range(300):
        t = n * dt
        while arrivals and arrivals[0][0] <= t + 1e-9:
            a, e = arrivals.pop(0)
            mux.submit(Command(MUX_TWIST, e.values, a, 'cmd_vel'))
        command, timed_out = mux.poll(t)
        if command is not None:
            ref.set_body_twist(*command.values)
        if timed_out:
            ref.set_wheel_speeds(np.zeros(4))
        cursor.advance(t)
        assert rec.wheels == ref.wheels, (t, rec.wheels, ref.wheels)
    assert ref.wheels == ('stop',)


def test_history_rejects_bad_and_out_of_order_commands():
    h = CommandHistory(nw=4, ns=0, keep=5.0)
    h.add(1.0, 'twist', (0.1, 0.0))
    with pytest.raises(CommandHistoryError, match='out of order'):
        h.add(0.5, 'twist', (0.1, 0.0))
    with pytest.raises(CommandHistoryError, match='non-finite'):
        h.add(2.0, 'twist', (float('nan'), 0.0))
    with pytest.raises(CommandHistoryError, match='needs 4'):
        h.add(2.0, 'wheels', (1.0, 1.0))
    with pytest.raises(CommandHistoryError, match='kind'):
        h.add(2.0, 'jump', (1.0,))
    assert len(h) == 1
    for k in range(100):
        h.add(2.0 + 0.1 * k, 'twist', (0.1, 0.0))
    # pruned to the last 5 s plus the command in force at their start
    cut = h.newest.stamp - 5.0
    assert h.events[0].stamp < cut and h.events[1].stamp >= cut - 1e-9
    assert len(h) <= 52


# ---------------------------------------------------------------- telemetry

def test_telemetry_errors_name_the_field(predictor, true_run):
    snap = true_run['snaps'][100]
    tel = Telemetry.from_snapshot(snap)
    bad = Telemetry(tel.stamp, tel.position, tel.quaternion, np.array([np.nan, 0, 0]),
                    tel.angular_velocity, tel.joint_names, tel.joint_positions, tel.joint_velocities)
    with pytest.raises(TelemetryError, match='linear_velocity'):
        bad.validated()
    odd = Telemetry(tel.stamp, tel.position, tel.quaternion, tel.linear_velocity,
                    tel.angular_velocity, ('nope',) + tel.joint_names[1:], tel.joint_positions,
                    tel.joint_velocities)
    with pytest.raises(TelemetryError, match="unknown joint.*nope"):
        predictor.predict(odd, [], tel.stamp, 0.5)


# ---------------------------------------------------------------- baseline, ensemble, what-if

def test_dead_reckoning_is_the_exact_arc():
    ev = [make_event(0.0, 'twist', (0.2, 0.0)), make_event(1.0, 'twist', (0.2, 0.5))]
    x, y, psi = dead_reckoning(0.0, 0.0, 0.0, 0.5, 3.5, ev, 0.5, timeout=0.0)
    # from t=0.5 (command 1 in force) straight until 1.5, then the arc for 2 s
    r = 0.2 / 0.5
    assert (x, y, psi) == pytest.approx((0.2 + r * math.sin(1.0), r * (1 - math.cos(1.0)), 1.0))
    assert unicycle(0, 0, 0, 1.0, 1e-15, 2.0) == pytest.approx((2.0, 0.0, 0.0))
    # a timeout stops the rover 0.5 s after the last arrival
    x2, _, _ = dead_reckoning(0.0, 0.0, 0.0, 0.5, 3.0, ev[:1], 0.5, timeout=0.5)
    assert x2 == pytest.approx(0.2 * 0.5)


def test_perturbations_are_seeded_and_bounded():
    from terrasim_ros.core.soil import load_soil
    from terrasim_ros.core.terrain import terrain_from_spec
    soil = load_soil(SOIL)
    a = perturbed_soil(soil, {'K_s': 0.3, 'phi': 0.1}, np.random.default_rng(1))
    b = perturbed_soil(soil, {'K_s': 0.3, 'phi': 0.1}, np.random.default_rng(1))
    assert a == b and a.k_phi != soil.k_phi and a.n0 == soil.n0
    assert a.k_c / soil.k_c == pytest.approx(a.k_phi / soil.k_phi) if soil.k_c else True
    assert 0.4 <= a.k_phi / soil.k_phi <= 1.6
    dem = terrain_from_spec('flat')
    d = noisy_dem(dem, 0.02, 1.0, np.random.default_rng(0))
    dh = np.asarray(d.heights) - np.asarray(dem.heights)
    assert 0.005 < dh.std() < 0.04 and d.heights.shape == dem.heights.shape


def test_ensemble_envelope_and_what_if(true_run):
    """Members on perturbed soil spread; the envelope contains every member; a what-if
    that stops goes less far than one that drives on."""
    snaps, dt = true_run['snaps'], true_run['dt']
    pred = Predictor(ROVER, SOIL, TERRAIN, PredictorConfig(
        horizon=1.0, ensemble=3, ensemble_dt=0.01, soil_spread={'K_s': 0.3, 'phi': 0.15},
        dem_noise=0.01, envelope_margin=0.02))
    hist = [e for e in true_run['events'] if e.stamp <= 3.0]
    tel = Telemetry.from_snapshot(snaps[int(round(2.0 / dt))])
    go = pred.what_if(tel, hist, 3.0, 0.5, [(2.0, 'twist', (0.15, 0.0))])
    stop = pred.what_if(tel, hist, 3.0, 0.5, [(2.0, 'twist', (0.0, 0.0))])
    assert go.times[-1] == pytest.approx(3.5 + 2.0)
    assert go.poses.shape[0] == 3
    for p in (go, stop):
        for m in range(3):
            if not p.failed[m]:
                # members step at ensemble_dt: their spread is about the reference
                # (member 0's soil and map at ensemble_dt), which then exists
                centre = p.reference if m else p.poses[0]
                d = np.hypot(*(p.poses[m, :, :2] - centre[:, :2]).T)
                assert np.all(d <= p.envelope_radius + 1e-12)
        assert p.reference is not None and p.reference.shape == p.poses[0].shape
        assert np.all(p.envelope_radius >= 0.02)
    travel = lambda p: float(np.hypot(*(p.path[-1, :2] - p.path[0, :2])))  # noqa: E731
    assert travel(go) > 0.2 > 0.05 > travel(stop)
    with pytest.raises(ValueError):
        pred.what_if(tel, hist, 3.0, 0.5, [])


def test_static_stability_limit_against_a_box():
    """For the rover's support rectangle the limit is atan(half the narrower extent / COM height),
    computed here from the model's wheel layout and masses (independent of the hull code)."""
    from terrasim_ros.core.dynamics import forward_kinematics, state_at_rest
    from terrasim_ros.core.rover import load_rover
    m = load_rover(ROVER)
    kin = forward_kinematics(m, state_at_rest(m))
    mass = np.asarray(m.mass)
    com = (mass[:, None] * kin.com_positions).sum(0) / mass.sum()
    feet = kin.wheel_centres - np.array([0, 0, 1.0]) * np.asarray(m.wheel_radius)[:, None]
    h = com[2] - feet[:, 2].mean()
    d = min(com[0] - feet[:, 0].min(), feet[:, 0].max() - com[0],
            com[1] - feet[:, 1].min(), feet[:, 1].max() - com[1])
    assert static_stability_limit(m) == pytest.approx(math.atan2(d, h), rel=1e-9)


def test_predictive_core_imports_no_ros():
    import subprocess
    import sys
    code = ('import sys, pkgutil, importlib\n'
            'import terrasim_ros.predictive as p\n'
            'for m in pkgutil.iter_modules(p.__path__):\n'
            '    importlib.import_module("terrasim_ros.predictive." + m.name)\n'
            'bad = [m for m in sys.modules if m.split(".")[0] in ("rclpy", "nav_msgs", "geometry_msgs")]\n'
            'assert not bad, bad\n')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_demo_world_files_round_trip(tmp_path):
    """The files the demo hands to the nodes load back to the course's objects."""
    from terrasim_ros.commands.demo_predictive import COURSE_SECONDS, write_world
    from terrasim_ros.core.soil import load_soil
    from terrasim_ros.core.terrain import load_dem
    from terrasim_ros.predictive import course
    assert COURSE_SECONDS == course.COURSE_SECONDS
    files = write_world(tmp_path)
    soil, ref = load_soil(str(files['operator_soil'])), course.operator_soil()
    for f in ('k_phi', 'k_c', 'n0', 'n1', 'cohesion', 'friction_angle', 'k', 'k_y', 'c_P1', 'c_M'):
        assert getattr(soil, f) == pytest.approx(getattr(ref, f), rel=1e-12), f
    coarse = load_dem(files['operator_dem'])
    fine = load_dem(files['true_dem'])
    assert coarse.resolution == pytest.approx(0.25) and fine.resolution == pytest.approx(0.05)
    # block averages: the coarse map's mean height equals the fine map's over the same cells
    assert float(np.mean(coarse.heights)) == pytest.approx(
        float(np.mean(np.asarray(fine.heights)[:coarse.heights.shape[0] * 5, :coarse.heights.shape[1] * 5])))


def test_threaded_backend_equals_serial_backend(true_run):
    """The default backend runs the members in parallel threads; its predictions
    equal the serial backend's (each member is its own Simulator)."""
    from terrasim_ros.predictive.ensemble import SerialBackend, ThreadedBackend
    snaps, dt = true_run['snaps'], true_run['dt']
    cfg = PredictorConfig(horizon=1.0, ensemble=3, ensemble_dt=0.01,
                          soil_spread={'K_s': 0.3, 'phi': 0.15}, dem_noise=0.01)
    hist = [e for e in true_run['events'] if e.stamp <= 3.0]
    tel = Telemetry.from_snapshot(snaps[int(round(2.0 / dt))])
    out = []
    for backend in (SerialBackend(), ThreadedBackend(threads=2)):
        pred = Predictor(ROVER, SOIL, TERRAIN, cfg, backend=backend)
        out.append(pred.what_if(tel, hist, 3.0, 0.5, [(1.0, 'twist', (0.15, 0.1))]))
    np.testing.assert_array_equal(out[0].poses, out[1].poses)
    np.testing.assert_array_equal(out[0].failed, out[1].failed)
