"""The engine's compiled glue kernels (``core._engine_kernels``) against their
pure-Python ``py_func`` (the no-numba fallback), on the arguments the engine
passes during a few steps of driving on rough terrain, on a slope from rest
and of a drop (loading, unloading, static friction, released anchors)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from terrasim_ros.core import _engine_kernels as ek
from terrasim_ros.core import engine
from terrasim_ros.core import step as step_module
from terrasim_ros.core.engine import Simulator

pytestmark = pytest.mark.skipif(not ek.HAVE_NUMBA, reason='numba not installed (kernels are plain Python)')


def _record(monkeypatch, names):
    calls = {n: [] for n in names}

    class Rec:
        def __getattr__(self, name):
            fn = getattr(ek, name)
            if name not in calls:
                return fn

            def wrapper(*args):
                calls[name].append([a.copy() if isinstance(a, np.ndarray) else a for a in args])
                return fn(*args)
            return wrapper
    monkeypatch.setattr(step_module, '_ek', Rec())
    return calls


def _runs():
    """Runs through the reference step (the Python stages call the kernels one
    by one, where they can be recorded; the compiled step calls them inside one
    compiled call)."""
    sims = []
    s = Simulator('el_dorado_ii', 'toyoura_flat', 'random:3', compiled=False)
    s.reset(1.0, 1.0, 0.4)
    s.set_body_twist(0.15, 0.2)
    sims.append((s, 40))
    s = Simulator('el_dorado_ii', 'toyoura_flat', 'slope:12', compiled=False)
    s.set_wheel_speeds(np.full(s.nw, 1.0))
    sims.append((s, 30))
    s = Simulator('el_dorado_ii', 'toyoura_flat', 'flat', compiled=False)
    s.reset(0.0, 0.0, 0.0, drop_height=0.02)
    sims.append((s, 40))
    return sims


def _compare(kernel, args):
    a = [x.copy() if isinstance(x, np.ndarray) else x for x in args]
    b = [x.copy() if isinstance(x, np.ndarray) else x for x in args]
    ra = kernel(*a)
    rb = kernel.py_func(*b)
    assert ra == rb
    for x, y in zip(a, b):
        if isinstance(x, np.ndarray):
            if x.dtype == bool:
                np.testing.assert_array_equal(x, y)
            else:
                scale = max(1.0, float(np.abs(y).max(initial=0.0)))
                np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12 * scale)


def test_soil_terms_kernel_matches_py_func(monkeypatch):
    names = ['soil_terms_kernel']
    calls = _record(monkeypatch, names)
    for sim, n in _runs():
        sim.step(n)
    for name in names:
        got = calls[name]
        assert len(got) >= 100
        for args in got[::7]:
            _compare(getattr(ek, name), args)


def test_commit_kernel_matches_py_func(monkeypatch):
    calls = _record(monkeypatch, ['commit_kernel'])
    for sim, n in _runs():
        sim.step(n)
    got = calls['commit_kernel']
    assert len(got) >= 100
    for args in got[::7]:
        _compare(ek.commit_kernel, args)


def test_commit_kernel_soil_memory_and_anchor_match_soilcontact(monkeypatch):
    """The kernel's plastic memory and anchor update against the numpy methods
    of ``soilcontact.PlasticSoilContact`` (commit, commit_anchor)."""
    calls = _record(monkeypatch, ['commit_kernel'])
    sim, n = _runs()[0]
    sim.step(n)
    sc0 = sim._soilc
    for args in calls['commit_kernel'][::5]:
        (z, z_eff, fn_load, vc, U, v_new, released, speed, slip, skid, direction, r, prm,
         zmax, fmax, anchor, *rest) = args
        sc = type(sc0)(radius=r, wheel_mass=sc0.wheel_mass, friction=sc0.friction,
                       cohesion=sc0.cohesion, width=sc0.width, shear_modulus=sc0.shear_modulus)
        sc.z_max, sc.f_max, sc.anchor = zmax.copy(), fmax.copy(), anchor.copy()
        dt = prm[0]
        sc.commit(z, z_eff, fn_load, speed * dt)
        u = U @ v_new
        sc.commit_anchor(u[:, 0] - r * u[:, 3], u[:, 1], dt, released)
        a = [x.copy() if isinstance(x, np.ndarray) else x for x in args]
        ek.commit_kernel(*a)
        np.testing.assert_allclose(a[13], sc.z_max, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(a[14], sc.f_max, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(a[15], sc.anchor, rtol=1e-10, atol=1e-15)


def test_step_kernels_match_py_func_and_numpy(monkeypatch):
    """implicit_kernel (assembly + pivoted LU) against numpy's solve and the
    one-pass dynamics' generalized forces; integrate_kernel against
    step_module._quat_step; both against their py_func."""
    calls = _record(monkeypatch, ['implicit_kernel', 'integrate_kernel'])
    for sim, n in _runs():
        sim.step(n)
    imp = calls['implicit_kernel']
    assert len(imp) >= 100
    for args in imp[::9]:
        _compare(ek.implicit_kernel, args)
        H, C, Kg, E, tau, bw, ww, J, K, D, v, dt, has_f, fgen, A, Kt, v_new = \
            [x.copy() if isinstance(x, np.ndarray) else x for x in args]
        assert ek.implicit_kernel(H, C, Kg, E, tau, bw, ww, J, K, D, v, dt, has_f, fgen, A, Kt,
                                  v_new) == 0
        nv = v.shape[0]
        f_ref = -E.copy()
        f_ref[6:] += tau
        f_ref[:6] += bw
        f_ref += ww.reshape(-1) @ J.reshape(-1, nv)
        np.testing.assert_allclose(fgen, f_ref, rtol=1e-12, atol=1e-9)
        Kt_ref = Kg + np.diag(K)
        A_ref = H + dt * C + dt * dt * Kt_ref + np.diag(dt * D)
        dv = np.linalg.solve(A_ref, dt * (f_ref - dt * (Kt_ref @ v)))
        np.testing.assert_allclose(v_new, v + dv, rtol=1e-10, atol=1e-12)
    integ = calls['integrate_kernel']
    for args in integ[::9]:
        _compare(ek.integrate_kernel, args)
        pos, quat, q, v, dt, dof, lim, po, qo, qq, stats = \
            [x.copy() if isinstance(x, np.ndarray) else x for x in args]
        assert ek.integrate_kernel(pos, quat, q, v, dt, dof, lim, po, qo, qq, stats) == 0
        np.testing.assert_allclose(qo, step_module._quat_step(quat, v[3:6], dt), rtol=0, atol=1e-15)
        np.testing.assert_allclose(po, pos + dt * v[:3], rtol=0, atol=1e-15)
        assert stats[0] == pytest.approx(np.linalg.norm(v[:3]), rel=1e-14)


def test_motor_kernel_matches_numpy_reference_and_py_func():
    from terrasim_ros.core.actuators import SPEED_BAND, WheelMotors
    rng = np.random.default_rng(5)
    n = 6
    kw = dict(kp=rng.uniform(0.5, 3, n), ki=rng.uniform(0, 20, n), max_torque=rng.uniform(0.5, 2, n),
              max_speed=rng.uniform(1, 5, n), dt=0.005)
    kw['ki'][0] = 0.0
    a, b = WheelMotors(**kw), WheelMotors(**kw)
    for step in range(200):
        cmd = rng.uniform(-8, 8, n)
        w = rng.uniform(-6, 6, n)
        ta, da = a.torque(cmd, w, update=step % 3 != 0)
        tb, db = b._torque_reference(cmd, w, update=step % 3 != 0)
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(da, db)
        np.testing.assert_allclose(a.integral, b.integral, rtol=1e-15, atol=1e-300)
        args = [cmd, w, a.kp, a.ki, a.max_torque, a.max_speed, a._i_max, a.integral.copy(),
                a.dt, True, SPEED_BAND, np.empty(n), np.empty(n)]
        _compare(ek.motor_kernel, args)


def test_public_dynamics_fallback_path_gives_the_same_steps(monkeypatch):
    """The engine on the separate public dynamics functions (its fallback when
    the one-pass path disagrees) takes the same steps as on the one-pass path."""
    fast = Simulator('el_dorado_ii', 'toyoura_flat', 'random:4')
    monkeypatch.setattr(engine, '_pick_dynamics',
                        lambda model, gravity: engine._PublicDynamics(model, gravity))
    slow = Simulator('el_dorado_ii', 'toyoura_flat', 'random:4')
    assert not slow._fast_terms and fast._fast_terms
    for sim in (fast, slow):
        sim.set_body_twist(0.2, 0.1)
        sim.step(60)
    a, b = fast.snapshot(), slow.snapshot()
    for name in ('base_position', 'base_quaternion', 'joint_velocities', 'normal_forces',
                 'wheel_wrenches'):
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(x, y, rtol=1e-7, atol=1e-7 * max(1.0, float(np.abs(x).max())))


def _governed_torque(tau_w, damp_w, w0, w, g, max_speed, max_torque):
    """The governed motor law ``clip(tau_w - damp_w (w - w0), lo(w), hi(w))`` (N m),
    written out from actuators.py's definition (braking BRAKE_RATIO times steeper
    beyond max_speed)."""
    from terrasim_ros.core.actuators import BRAKE_RATIO
    s_hi = np.where(w <= max_speed, g, BRAKE_RATIO * g)
    s_lo = np.where(w >= -max_speed, g, BRAKE_RATIO * g)
    hi = np.clip(s_hi * (max_speed - w), -max_torque, max_torque)
    lo = np.clip(-s_lo * (max_speed + w), -max_torque, max_torque)
    return np.minimum(np.maximum(tau_w - damp_w * (w - w0), lo), hi)


def _check_active_set(args, out):
    """What the active-set re-solve's answer must satisfy, whatever order it took
    its choices in: ``v_new`` solves the step's linear system with the rising
    wheels on their unloading line and each governed motor on a linear form;
    that form's torque at the end-of-step speed is the governed law's there; every
    loading wheel whose contact point rises is in the rising set (and only
    loading wheels are).  Returns (any rising, any governed)."""
    (A, Kt, fgen, v, dt, loading, nJ, Kw, fn, z_eff, mw, kappa, zeta, wheel_dof, tau_w,
     damp_w, max_speed, max_torque, band, governor) = args[:20]
    v_new, rising, ku, cu, gov, tau_gov, d_gov = out
    assert not np.any(rising & ~loading)
    assert not np.any(loading & ~rising & (nJ @ v_new > 1e-12))
    k = kappa * fn[rising] / z_eff[rising]
    np.testing.assert_allclose(ku[rising], k, rtol=1e-12)
    np.testing.assert_allclose(cu[rising], 2.0 * zeta * np.sqrt(k * mw[rising]), rtol=1e-12)
    A2, K2 = A.copy(), Kt.copy()
    for w in np.flatnonzero(rising):
        outer = np.outer(nJ[w], nJ[w])
        dK = ku[w] * outer - np.outer(Kw[w], nJ[w])
        K2 += dK
        A2 += dt * dt * dK + dt * cu[w] * outer
    rhs = dt * (fgen - dt * (K2 @ v))
    t_used, d_used = np.where(gov, tau_gov, tau_w), np.where(gov, d_gov, damp_w)
    A2[wheel_dof, wheel_dof] += dt * (d_used - damp_w)
    rhs[wheel_dof] += dt * (t_used - tau_w)
    res = A2 @ (v_new - v) - rhs
    assert np.abs(res).max() <= 1e-9 * max(1.0, np.abs(rhs).max()), res
    if governor:
        w0, w1 = v[wheel_dof], v_new[wheel_dof]
        g = max_torque / (band * max_speed)
        law = _governed_torque(tau_w, damp_w, w0, w1, g, max_speed, max_torque)
        applied = t_used - d_used * (w1 - w0)
        np.testing.assert_allclose(applied, law, rtol=0, atol=1e-7 * max_torque.max())
    else:
        assert not gov.any()
    return bool(rising.any()), bool(gov.any())


def test_active_set_kernel_matches_py_func_and_obeys_its_laws(monkeypatch):
    """The loading -> unloading and motor-governor re-solve against its py_func,
    and its answers checked in numpy against the laws they must obey
    (_check_active_set), on the steps of the runs (the drop has rising wheels;
    the raw wheel-speed steps put motors on their governor pieces, the reversal
    across several of them)."""
    calls = _record(monkeypatch, ['active_set_kernel'])
    for sim, n in _runs():
        sim.step(n)
    s = Simulator('rocker_bogie_6w', 'toyoura_slope', 'flat', compiled=False)
    s.reset(0.5, 0.5, 0.0)
    s.set_wheel_speeds(np.full(s.nw, 3.0))
    s.step(20)
    s.set_wheel_speeds(np.array([1.0, -1.0] * (s.nw // 2)))     # a raw reversal
    s.step(20)
    got = calls['active_set_kernel']
    assert len(got) >= 100
    n_rising = n_gov = 0
    for args in got:
        _compare(ek.active_set_kernel, args)
        a = [x.copy() if isinstance(x, np.ndarray) else x for x in args]
        assert ek.active_set_kernel(*a) == 0
        r, g = _check_active_set(args, a[20:27])
        n_rising += r
        n_gov += g
    assert n_rising >= 3 and n_gov >= 1
