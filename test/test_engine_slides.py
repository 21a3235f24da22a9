"""Slides down steep slopes (issue 8): braking and side forces of skidding wheels.

Two identities of the wheel-soil model as the engine uses it, and the two
stress drives they fixed (bench/stress.py seeds 53 and 50, first seconds):

- with the engine's slip states (``sinkage_slip`` given) the drawbar-pull
  slip correction ``1 + c_P1 + c_P2 s`` of Eq. 16 sees the driving slip
  ``max(s, 0)`` only (the paper fitted it in driving tests; extrapolated to
  s = -1 it leaves 9 % of a skidding wheel's braking on toyoura_flat);
- a fractional travel sense blends the two mirror images of the travel
  frame, so the side force (the same in both) takes only its sign.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from terrasim_ros.core.soil import load_soil
from terrasim_ros.core.terramechanics import wheel_soil_forces
from terrasim_ros.stress import random_drive, run_drive

GEOM = dict(radius=0.13, width=0.16, lug_height=0.007, shearing_radius=0.1335,
            deformation_radius=0.1335)


def _forces(soil, z, s, beta=0.0, direction=1.0, sinkage_slip=None):
    n = np.size(s)
    g = {k: np.full(n, v) for k, v in GEOM.items()}
    kw = {} if sinkage_slip is None else {'sinkage_slip': np.broadcast_to(sinkage_slip, (n,)).astype(float)}
    return wheel_soil_forces(sinkage=np.full(n, z), slip=np.broadcast_to(s, (n,)).astype(float),
                             skid=np.full(n, beta), soil=soil, mean_normal_force=300.0,
                             direction=np.full(n, direction), **g, **kw)


@pytest.mark.parametrize('name', ['toyoura_flat', 'toyoura_slope'])
def test_braking_correction_holds_its_zero_slip_value(name):
    soil = load_soil(name)
    s = np.array([-1.0, -0.6, -0.2, 0.0, 0.2, 0.5])
    printed = _forces(soil, 0.02, s)                                  # Eq. 16 as printed
    engine = _forces(soil, 0.02, s, sinkage_slip=np.zeros(s.size))
    # with n1 = 0 the sinkage slip changes nothing else: compare with Eq. 16 as printed
    flat_n = dataclasses.replace(soil, n1=0.0)
    printed_n0 = _forces(flat_n, 0.02, s)
    engine_n0 = _forces(flat_n, 0.02, s, sinkage_slip=s)
    corr = 1.0 + soil.c_P1 + soil.c_P2 * s
    corr0 = 1.0 + soil.c_P1 + soil.c_P2 * np.maximum(s, 0.0)
    # identity: the engine's F_DP is the printed one with the correction at max(s, 0)
    expected = printed_n0.drawbar_pull / corr * corr0
    assert np.allclose(engine_n0.drawbar_pull, expected, rtol=1e-12, atol=1e-9)
    assert np.all(engine_n0.drawbar_pull[s >= 0] == printed_n0.drawbar_pull[s >= 0])
    assert np.all(engine_n0.normal == printed_n0.normal)
    # printed: a wheel skidding at s = -1 keeps < 10 % of its braking at s = -0.6;
    # the engine's braking grows with the skid
    assert abs(printed.drawbar_pull[0]) < 0.5 * abs(printed.drawbar_pull[1])
    ratio = -engine.drawbar_pull / engine.normal
    assert ratio[0] > ratio[1] > ratio[2] > 0.3


def test_side_force_takes_the_sign_of_a_fractional_travel_sense():
    soil = load_soil('hit_lss1')
    beta = 1.2
    ref = _forces(soil, 0.03, 0.3, beta, 1.0, sinkage_slip=0.3)
    for d in (0.9, 0.3, 1e-3):
        f = _forces(soil, 0.03, 0.3, beta, d, sinkage_slip=0.3)
        assert f.side[0] == pytest.approx(ref.side[0], rel=1e-12)
        assert f.overturning_moment[0] == pytest.approx(ref.overturning_moment[0], rel=1e-12)
        assert f.drawbar_pull[0] == pytest.approx(d * ref.drawbar_pull[0], rel=1e-12)
        # mirror image: sense -d with the skid of the mirrored travel frame
        g = _forces(soil, 0.03, 0.3, -beta, -d, sinkage_slip=0.3)
        assert g.side[0] == pytest.approx(ref.side[0], rel=1e-12)
    assert abs(ref.side[0]) > 50.0


@pytest.mark.slow
def test_reverse_climb_on_23_deg_toyoura_slides_without_running_away():
    """Stress seed 53 (rocker_bogie_6w, toyoura_flat, slope 23.5 deg): the
    reverse turn uphill digs the wheels in; the rover slid down, accelerated
    to 1.8 m/s with almost no braking and failed at 4.47 s."""
    res = []
    r = run_drive(random_drive(53, duration=6.0), record=res.append)
    assert not r.failed, r.failed
    assert r.nonfinite == 0 and r.dropouts == 0
    assert max(float(np.linalg.norm(s.base_linear_velocity)) for s in res) < 0.5


@pytest.mark.slow
def test_stopped_rover_on_24_deg_does_not_slide_away_sideways():
    """Stress seed 50 (rocker_bogie_6w, hit_lss1, across a 24.4 deg slope):
    after a raw stop the rover slid sideways at up to 2.4 m/s with single-step
    normal-force dropouts (the side force had vanished)."""
    res = []
    r = run_drive(random_drive(50, duration=5.0), record=res.append)
    assert not r.failed, r.failed
    assert r.dropouts == 0
    assert max(float(np.linalg.norm(s.base_linear_velocity)) for s in res) < 0.3


def test_compiled_forces_match_the_reference_with_engine_states():
    """forces_kernel and the numpy reference agree on the two engine-mode
    branches (braking correction with sinkage_slip, fractional direction)."""
    from terrasim_ros.core import terramechanics as tm
    soil = load_soil('toyoura_flat')
    n = 64
    rng = np.random.default_rng(1)
    kw = dict(sinkage=rng.uniform(0.001, 0.05, n), slip=rng.uniform(-1, 1, n),
              skid=rng.uniform(-1.5, 1.5, n), soil=soil, mean_normal_force=300.0,
              direction=rng.uniform(-1, 1, n), sinkage_slip=rng.uniform(0, 1, n),
              **{k: np.full(n, v) for k, v in GEOM.items()})
    fast = tm.wheel_soil_forces(**kw)
    ref = tm._wheel_soil_forces_reference(**kw)
    for name in ('normal', 'drawbar_pull', 'side', 'resistance_moment', 'overturning_moment'):
        assert np.allclose(getattr(fast, name), getattr(ref, name), rtol=1e-12, atol=1e-9), name
