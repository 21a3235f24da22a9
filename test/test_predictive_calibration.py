"""Tests of the online soil calibration of the predictive display
(terrasim_ros.predictive.calibration) and of the ensemble re-centred on it.

References: a "true" rover, a Simulator on a soil that is known, driven by the
commands as received; the calibration only sees its delayed telemetry.  The
true soil's corrections of the operator's soil are then known exactly
(``ln(true / operator)``), and the estimate must move toward them.  With the
exact model (the operator's soil is the true one) the estimate must stay at
zero and the prediction on the true pose to <= 1 cm.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from terrasim_ros.core.engine import Simulator
from terrasim_ros.core.soil import load_soil
from terrasim_ros.core.terrain import terrain_from_spec
from terrasim_ros.predictive import Predictor, PredictorConfig, Telemetry
from terrasim_ros.predictive.calibration import CalibrationConfig, Calibrator, scaled_soil
from terrasim_ros.predictive.commands import Schedule, ScheduleCursor, make_event
from terrasim_ros.predictive.ensemble import SOIL_KEYS, Members

ROVER = 'el_dorado_ii'
L_U = L_D = 1.28


def _drive(soil, terrain, events, t_end, dt=0.005, every=0.1):
    """The true rover: snapshots every ``every`` s (index = round(t / every))."""
    sim = Simulator(ROVER, soil, terrain, dt=dt)
    cursor = ScheduleCursor(Schedule.from_events(events, L_U, timeout=0.5), sim, 0.0)
    snaps = [sim.snapshot()]
    per = int(round(every / dt))
    for n in range(int(round(t_end / dt))):
        cursor.advance(n * dt)
        sim.step(1)
        if (n + 1) % per == 0:
            snaps.append(sim.snapshot())
    return snaps


def _slope_course(t):
    """Up a 10-degree slope, then a left turn on it (send time t, s)."""
    return (0.12, 0.0) if t < 8.0 else (0.10, 0.25)


@pytest.fixture(scope='module')
def slope_run():
    events = [make_event(0.1 * k, 'twist', _slope_course(0.1 * k)) for k in range(160)]
    return dict(events=events, snaps=_drive('toyoura_slope', 'slope:10', events, 16.0))


def test_scaled_soil_scales_the_groups_exactly():
    soil = load_soil('toyoura_slope')
    s = scaled_soil(soil, ('phi', 'k', 'K_s'), (0.1, -0.2, 0.3))
    assert s.friction_angle == pytest.approx(soil.friction_angle * math.exp(0.1), rel=1e-12)
    for f in SOIL_KEYS['k']:
        assert getattr(s, f) == pytest.approx(getattr(soil, f) * math.exp(-0.2), rel=1e-12)
    for f in SOIL_KEYS['K_s']:
        assert getattr(s, f) == pytest.approx(getattr(soil, f) * math.exp(0.3), rel=1e-12)
    assert s.n0 == soil.n0 and s.cohesion == soil.cohesion
    assert scaled_soil(soil, ('phi',), (5.0,)).friction_angle == pytest.approx(math.radians(60.0))


def test_calibration_converges_toward_the_known_true_soil(slope_run):
    """The operator's soil has phi 8 % low and k 30 % high (the rest exact); from the
    delayed telemetry of the true rover the estimate of ln(true / operator) moves
    from 0 toward the truth for both, ends with the truth within two posterior
    standard deviations, and becomes more certain than the prior; the replayed
    window then fits the telemetry better."""
    true = load_soil('toyoura_slope')
    op = dataclasses.replace(true, friction_angle=true.friction_angle * 0.92, k=true.k * 1.3,
                             k_y=true.k_y * 1.3)
    truth = np.array([math.log(1 / 0.92), math.log(1 / 1.3)])
    model = Simulator(ROVER, true, 'flat', settle_time=0.0).model
    cal = Calibrator(model, op, terrain_from_spec('slope:10'),
                     CalibrationConfig(keys=('phi', 'k'), window_max=3.0),
                     spread={'phi': 0.08, 'k': 0.3}, dt=0.005)
    snaps, events = slope_run['snaps'], slope_run['events']
    for k in range(20, 161, 5):                  # operator time now = 2.0 ... 16.0 s, 2 Hz
        now = 0.1 * k
        if now - L_D < 0:
            continue
        cal.observe(Telemetry.from_snapshot(snaps[int(round((now - L_D) / 0.1))]).validated())
        if k % 20 == 0:                           # an update every 2 s
            cal.update([e for e in events if e.stamp <= now + 1e-9], L_U)
    assert len(cal.updates) >= 4
    err0, err = np.abs(truth), np.abs(cal.mean - truth)
    # closer to the truth than the prior for both, and the truth within two
    # posterior sd of the estimate: the uncertainty that spreads the ensemble is
    # honest (measured: phi 0.128 vs 0.083, sd 0.034; k -0.204 vs -0.262, sd 0.131)
    assert np.all(err < err0), (cal.mean, truth)
    assert np.all(err < 2.0 * cal.sd), (cal.mean, truth, cal.sd)
    assert np.all(cal.sd < np.array([0.08, 0.3])), cal.sd
    # the fits: a later window of the same manoeuvre (the straight climb; the
    # turn's windows start after 9.3 s) has a smaller misfit before its update
    # than the first.  (The turn's windows fit worse, 0.18-0.58 against 0.09:
    # a replay starts with the sinkage slip set to the received transient
    # slip, and the true rover's lags it over travel, docs/engine.md
    # "Slip-sinkage"; set_state cannot know it.)
    costs = [u.cost0 for u in cal.updates]
    assert min(costs[1:5]) < costs[0], costs


@pytest.fixture(scope='module')
def flat_run():
    events = [make_event(0.1 * k, 'twist', (0.1 if k < 50 else 0.08, 0.0 if k < 25 else 0.15))
              for k in range(90)]
    return dict(events=events, snaps=_drive('toyoura_flat', 'random:3', events, 8.0, every=0.005))


def test_exact_model_with_calibration_stays_on_the_true_pose(flat_run):
    """The operator's soil and map are the true ones: the replayed windows fit the
    telemetry at theta = 0, so the calibration corrects (next to) nothing: each
    ln-factor stays within 5 % of its prior sd (0.05 and 0.3; measured 8e-5 and
    1.9e-3: a telemetry sample does not carry every engine state, e.g. the
    pre-slip state, so a replay from it is not bit-exact), and every tick's
    pose at t_eff stays within 1 cm of the true pose
    (ticks at 1 Hz while driving straight and into the turn; deeper into a slow
    turn the exact model itself, uncalibrated, departs by up to ~1.5 cm: the
    engine's static friction of the inner wheels is that sensitive)."""
    snaps, events = flat_run['snaps'], flat_run['events']
    dt = 0.005
    pred = Predictor(ROVER, 'toyoura_flat', 'random:3',
                     PredictorConfig(horizon=0.5, ensemble=1, calibrate=True,
                                     soil_spread={'phi': 0.05, 'k': 0.3}))
    hist = pred.new_history()
    sent, errs, updated = 0, [], 0
    for k in range(25, 66, 10):                  # now = 2.5 ... 6.5 s, 1 Hz
        now = 0.1 * k
        while sent < len(events) and events[sent].stamp <= now + 1e-9:
            hist.add(events[sent].stamp, events[sent].kind, events[sent].values)
            sent += 1
        tel = Telemetry.from_snapshot(snaps[int(round((now - L_D) / dt))])
        p = pred.predict(tel, hist, now, L_U)
        updated += p.calibration is not None and p.calibration.n > 0
        true_xy = np.asarray(snaps[int(round(p.t_eff / dt))].base_position[:2])
        errs.append(float(np.hypot(*(p.effect_pose[:2] - true_xy))))
    assert updated >= 3
    assert max(errs) <= 0.01, errs
    f = p.soil_factors
    assert set(f) == {'phi', 'k'}
    assert abs(math.log(f['phi'])) < 0.05 * 0.05 and abs(math.log(f['k'])) < 0.05 * 0.3, f


def test_still_rover_gives_no_update_and_out_of_order_samples_are_ignored(flat_run):
    snaps = flat_run['snaps']
    model = Simulator(ROVER, 'toyoura_flat', 'flat', settle_time=0.0).model
    cal = Calibrator(model, load_soil('toyoura_flat'), terrain_from_spec('random:3'),
                     spread={'phi': 0.05})
    assert cal.keys == ('phi', 'k') and cal.sd == pytest.approx([0.05, 0.1])   # k: default_sd
    for i in (0, 100, 200):                       # 0 ... 1 s: before any command arrives
        assert cal.observe(Telemetry.from_snapshot(snaps[i]).validated())
    assert not cal.observe(Telemetry.from_snapshot(snaps[60]).validated())   # older: ignored
    u = cal.update(flat_run['events'][:5], L_U)
    assert u.skipped.startswith('rover nearly still') and u.n == 0 and not cal.updates
    assert np.all(cal.mean == 0.0)
    with pytest.raises(ValueError, match='unknown soil key'):
        Calibrator(model, load_soil('toyoura_flat'), 'flat', CalibrationConfig(keys=('phi', 'x')))


def test_members_recentre_on_the_calibration():
    """Member 0 gets exp(mean) x the operator's value of each calibrated group; member
    i gets exp(mean + L z_i) with L L^T = cov: recovering z_i from the members' soils
    and multiplying by L gives back their log corrections exactly; the other groups
    keep their spread draws."""
    spread = {'K_s': 0.2, 'phi': 0.08, 'k': 0.3}
    mem = Members(ROVER, 'toyoura_slope', 'flat', ensemble=5, soil_spread=spread, seed=3)
    before = [s.soil for s in mem.sims]
    base = mem.soil
    mean = np.array([0.05, -0.2])
    cov = np.array([[0.02 ** 2, 0.5 * 0.02 * 0.1], [0.5 * 0.02 * 0.1, 0.1 ** 2]])
    mem.set_calibration(('phi', 'k'), mean, cov)
    L = np.linalg.cholesky(cov)
    th0 = [math.log(mem.sims[0].soil.friction_angle / base.friction_angle),
           math.log(mem.sims[0].soil.k / base.k)]
    assert th0 == pytest.approx(mean.tolist(), abs=1e-12)
    assert mem.sims[0].soil.k_phi == base.k_phi                  # K_s: member 0 nominal
    for i in range(1, 5):
        s = mem.sims[i].soil
        th = np.array([math.log(s.friction_angle / base.friction_angle), math.log(s.k / base.k)])
        assert th == pytest.approx(mean + L @ np.array([mem.draws[i]['phi'], mem.draws[i]['k']]),
                                   abs=1e-12)
        assert s.k_phi == before[i].k_phi                           # K_s draw unchanged
        assert s.k_y / base.k_y == pytest.approx(s.k / base.k, rel=1e-12)
    assert mem.reference is None                                    # one dt for all members


def test_abort_stops_a_tick(flat_run):
    """Predictor.abort (the node calls it at shutdown) makes the rollouts raise
    RolloutAborted instead of running the tick to its end."""
    from terrasim_ros.predictive.ensemble import RolloutAborted
    snaps, events = flat_run['snaps'], flat_run['events']
    pred = Predictor(ROVER, 'toyoura_flat', 'random:3', PredictorConfig(horizon=0.5, ensemble=1))
    tel = Telemetry.from_snapshot(snaps[int(round(2.0 / 0.005))])
    p = pred.predict(tel, events[:30], 3.0, L_U)
    assert p.member_steps > 0
    pred.abort()
    with pytest.raises(RolloutAborted):
        pred.predict(tel, events[:30], 3.0, L_U)
