"""Compiled kernels (contact geometry, wheel-soil forces) against the numpy references.

The fast path of ``contact.wheel_contacts``, ``terramechanics.wheel_soil_forces``,
``wheel_motion`` and ``contact_wrench`` runs numba kernels; the vectorised
numpy implementations are kept as ``_reference`` functions.  Here both (and
the kernels' pure-Python ``py_func``, the no-numba fallback) are compared on
seeded random inputs including the edge cases, and the errors are checked
to be the same.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from terrasim_ros.core import _contact_kernels as ck
from terrasim_ros.core import _terramechanics_kernels as tk
from terrasim_ros.core import contact, terramechanics as tm
from terrasim_ros.core.soil import load_soil
from terrasim_ros.core.terrain import DEM, random_rough

RTOL = 1e-12


def close(a, b, scale=1.0):
    a = np.asarray(a)
    b = np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype
    if a.dtype == bool:
        assert np.array_equal(a, b)
    else:
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=RTOL * scale)


# ------------------------------------------------------------------ contact

def _dems():
    rng = np.random.default_rng(3)
    return [random_rough(1, size=(4.0, 3.0), resolution=0.05),
            DEM(rng.normal(scale=0.05, size=(30, 40)), origin=(-0.3, 0.2), resolution=0.07)]


def _wheels(rng, n, dem):
    xmin, xmax, ymin, ymax = dem.extent
    c = np.column_stack([rng.uniform(xmin - 0.3, xmax + 0.3, n), rng.uniform(ymin - 0.3, ymax + 0.3, n),
                         rng.uniform(-0.2, 0.3, n)])
    h = rng.normal(size=(n, 3))
    h[0] = (0.0, 0.0, 1.0)                  # vertical heading: +x fallback
    h[1] = (1e-12, 0.0, -1.0)
    c[2, :2] = (xmin, ymax)                 # on the extent's corner
    r = rng.uniform(0.05, 0.3, n)
    return c, h, r


CONTACT_FIELDS = ('sinkage', 'point', 'surface_point', 'normal', 'frame', 'theta_cl', 'theta_cr',
                  'centre', 'radius', 'inside')


def _py_contacts(dem, c, h, r, hl, hw, monkeypatch):
    """The kernel run as plain Python (helpers too), i.e. the no-numba fallback."""
    if ck.HAVE_NUMBA:
        monkeypatch.setattr(ck, '_bilinear', ck._bilinear.py_func)
        monkeypatch.setattr(ck, '_fit_plane', ck._fit_plane.py_func)
        kern = ck.contacts_kernel.py_func
    else:
        kern = ck.contacts_kernel
    n = c.shape[0]
    vec = np.empty((4, n))
    v3 = np.empty((4, n, 3))
    frame = np.empty((n, 3, 3))
    inside = np.empty(n, dtype=bool)
    assert kern(*contact._grid_consts(dem), c, h, r, hl, hw, vec, v3, frame, inside) == 0
    out = dict(sinkage=vec[0], theta_cl=vec[1], theta_cr=vec[2], radius=vec[3], point=v3[0],
               surface_point=v3[1], normal=v3[2], centre=v3[3], frame=frame, inside=inside)
    monkeypatch.undo()
    return out


@pytest.mark.parametrize('patch', [None, 'length', 'both'])
def test_contacts_fast_equals_reference_and_python(patch, monkeypatch):
    rng = np.random.default_rng(11)
    for dem in _dems():
        for n in (1, 4, 24):
            c, h, r = _wheels(rng, max(n, 3), dem)
            c, h, r = c[:n].copy(), h[:n].copy(), r[:n].copy()
            kw = {}
            hl, hw = 0.5 * r, 0.5 * r
            if patch in ('length', 'both'):
                kw['patch_half_length'] = hl = rng.uniform(0.01, 0.2, n)
            if patch == 'both':
                kw['patch_half_width'] = hw = rng.uniform(0.01, 0.2, n)
            fast = contact.wheel_contacts(dem, centres=c, headings=h, radius=r, **kw)
            ref = contact._wheel_contacts_reference(dem, centres=c, headings=h, radius=r, **kw)
            py = _py_contacts(dem, c, h, r, hl, hw, monkeypatch)
            for f in CONTACT_FIELDS:
                close(getattr(fast, f), getattr(ref, f), scale=1.0)
                close(py[f], getattr(ref, f), scale=1.0)
                assert not getattr(fast, f).flags.writeable
            assert np.array_equal(fast.in_contact, ref.in_contact)


def test_contacts_fast_scalar_radius_copies_and_empty():
    dem = _dems()[0]
    c = np.array([[1.0, 1.0, 0.05], [2.0, 1.5, 0.02]])
    h = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.1]])
    fast = contact.wheel_contacts(dem, centres=c, headings=h, radius=0.09)
    ref = contact._wheel_contacts_reference(dem, centres=c, headings=h, radius=0.09)
    for f in CONTACT_FIELDS:
        close(getattr(fast, f), getattr(ref, f))
    c[0, 0] = 5.0                      # the result holds copies
    assert fast.centre[0, 0] == 1.0
    e = contact.wheel_contacts(dem, centres=np.zeros((0, 3)), headings=np.zeros((0, 3)), radius=np.zeros(0))
    assert e.frame.shape == (0, 3, 3) and e.sinkage.shape == (0,)


def _message(fn, **kw):
    with pytest.raises(ValueError) as exc:
        fn(**kw)
    return type(exc.value), str(exc.value)


@pytest.mark.parametrize('case', ['nan_centre', 'inf_heading', 'radius0', 'radius_nan', 'patch0', 'shape'])
def test_contacts_errors_same_as_reference(case):
    dem = _dems()[0]
    c = np.array([[1.0, 1.0, 0.05], [2.0, 1.5, 0.02]])
    h = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.1]])
    kw = dict(dem=dem, centres=c, headings=h, radius=np.array([0.09, 0.09]))
    if case == 'nan_centre':
        c[1, 2] = np.nan
    elif case == 'inf_heading':
        h[0, 1] = np.inf
    elif case == 'radius0':
        kw['radius'] = np.array([0.09, 0.0])
    elif case == 'radius_nan':
        kw['radius'] = np.array([np.nan, 0.09])
    elif case == 'patch0':
        kw['patch_half_width'] = np.array([0.0, 0.1])
    else:
        kw['headings'] = h[:1]
    fast = _message(contact.wheel_contacts, **kw)
    ref = _message(contact._wheel_contacts_reference, **kw)
    assert fast == ref


# ------------------------------------------------------------------ terramechanics

SOIL = load_soil('toyoura_flat')


def _force_inputs(rng, n):
    r = rng.uniform(0.05, 0.3, n)
    h = rng.uniform(0.0, 0.02, n)
    z = rng.uniform(-0.02, 0.7, n) * r          # no contact, contact, beyond the clamp
    z[0] = 0.0
    z[1] = -0.0
    s = rng.uniform(-1.5, 1.5, n)
    s[2] = 0.0
    beta = rng.uniform(-2.0, 2.0, n)
    beta[3] = 0.0
    beta[4] = 0.5 * math.pi
    return dict(sinkage=z, slip=s, skid=beta, radius=r, width=rng.uniform(0.05, 0.2, n),
                lug_height=h, shearing_radius=r + rng.uniform(0, 1, n) * h,
                deformation_radius=r + rng.uniform(0, 1, n) * h)


FORCE_FIELDS = ('normal', 'drawbar_pull', 'resistance_moment', 'side', 'steering_moment',
                'overturning_moment', 'theta1', 'theta_m', 'theta1p', 'clamped')


def _py_forces(kw, soil, wbar, direction, activity, gravity=tm.STANDARD_GRAVITY,
               max_entry_angle=tm.DEFAULT_MAX_ENTRY_ANGLE, sinkage_slip=None):
    kern = tk.forces_kernel.py_func if tk.HAVE_NUMBA else tk.forces_kernel
    n = kw['sinkage'].shape[0]
    if wbar is None:
        mode, wb = 0, np.zeros(0)
    elif np.ndim(wbar) == 0:
        mode, wb = 1, np.full(1, float(wbar))
    else:
        mode, wb = 2, wbar
    out = np.empty((9, n))
    cl = np.empty(n, dtype=bool)
    rows = [np.broadcast_to(np.asarray(kw[k], dtype=float), (n,)) for k in (
        'sinkage', 'slip', 'skid', 'radius', 'width', 'lug_height', 'shearing_radius',
        'deformation_radius')]
    assert kern(*rows, tm._soil_params(soil), mode, wb,
                np.zeros(0) if direction is None else direction,
                np.zeros(0) if activity is None else activity,
                np.zeros(0) if sinkage_slip is None else sinkage_slip, gravity, math.cos(max_entry_angle),
                tm._BETA_MAX, tm._U, tm._W, tm._FW, tm._REM, out, cl) == 0
    return dict(zip(FORCE_FIELDS, list(out) + [cl]))


@pytest.mark.parametrize('soil_name', ['toyoura_flat', 'lunar_regolith', 'hit_lss1'])
@pytest.mark.parametrize('wmode', ['none', 'scalar', 'zero', 'array'])
def test_forces_fast_equals_reference_and_python(soil_name, wmode):
    soil = load_soil(soil_name)
    rng = np.random.default_rng([len(soil_name), len(wmode)])
    for n in (5, 24, 60):
        kw = _force_inputs(rng, n)
        wbar = {'none': None, 'scalar': float(rng.uniform(10, 100)), 'zero': 0.0,
                'array': np.where(rng.uniform(size=n) < 0.2, 0.0, rng.uniform(10, 100, n))}[wmode]
        for direction, activity in ((None, None), (np.where(rng.uniform(size=n) < 0.5, -1.0, 1.0), None),
                                    (rng.uniform(-1, 1, n), rng.uniform(-0.5, 1.5, n))):
            args = dict(kw, soil=soil, mean_normal_force=wbar, direction=direction, activity=activity)
            fast = tm.wheel_soil_forces(**args)
            ref = tm._wheel_soil_forces_reference(**args)
            py = _py_forces(kw, soil, wbar, direction, activity)
            for f in FORCE_FIELDS:
                scale = 1e3 if f in ('normal', 'drawbar_pull', 'side') else 1.0
                close(getattr(fast, f), getattr(ref, f), scale)
                close(py[f], getattr(ref, f), scale)
            off = kw['sinkage'] <= 0
            for f in FORCE_FIELDS[:-1]:
                assert np.all(getattr(fast, f)[off] == 0.0)
            w1 = tm.contact_wrench(fast, kw['radius'])
            w2 = tm._contact_wrench_reference(ref, kw['radius'])
            close(w1, w2, 1e3)


def test_forces_fast_scalars_and_options():
    rng = np.random.default_rng(5)
    kw = _force_inputs(rng, 8)
    kw.update(radius=0.09, width=0.1, lug_height=0.005, shearing_radius=0.0925,
              deformation_radius=0.0925)
    kw['sinkage'] = rng.uniform(-0.005, 0.06, 8)
    for opts in ({}, dict(gravity=1.62, max_entry_angle=0.4), dict(mean_normal_force=np.float64(30.0)),
                 dict(mean_normal_force=np.array(30.0))):
        fast = tm.wheel_soil_forces(soil=SOIL, **kw, **opts)
        ref = tm._wheel_soil_forces_reference(soil=SOIL, **kw, **opts)
        for f in FORCE_FIELDS:
            close(getattr(fast, f), getattr(ref, f), 1e3)
        close(tm.contact_wrench(fast, 0.09), tm._contact_wrench_reference(ref, 0.09), 1e3)


@pytest.mark.parametrize('bad', ['sinkage', 'slip', 'skid', 'radius', 'width', 'lug_height',
                                 'shearing_radius', 'deformation_radius', 'direction', 'activity',
                                 'mean_normal_force', 'mean_scalar', 'negative_radius',
                                 'negative_lug', 'shape', 'angle'])
def test_forces_errors_same_as_reference(bad):
    rng = np.random.default_rng(7)
    kw = dict(_force_inputs(rng, 6), soil=SOIL, direction=np.ones(6), activity=np.ones(6),
              mean_normal_force=np.full(6, 20.0))
    if bad in kw and bad != 'soil':
        kw[bad] = kw[bad].copy()
        kw[bad][3] = np.inf if bad == 'skid' else np.nan
    elif bad == 'mean_scalar':
        kw['mean_normal_force'] = math.inf
    elif bad == 'negative_radius':
        kw['radius'] = -kw['radius']
    elif bad == 'negative_lug':
        kw['lug_height'] = -kw['lug_height'] - 1e-3
    elif bad == 'shape':
        kw['width'] = kw['width'][:3]
    else:
        kw['max_entry_angle'] = 2.0
    fast = _message(tm.wheel_soil_forces, **kw)
    ref = _message(tm._wheel_soil_forces_reference, **kw)
    assert fast == ref and issubclass(fast[0], tm.TerramechanicsInputError)


def test_motion_fast_equals_reference_and_python():
    rng = np.random.default_rng(9)
    n = 200
    v = rng.normal(scale=0.5, size=(n, 3)) * (rng.uniform(size=(n, 1)) < 0.8)
    v[:10] *= 1e-4                          # near rest: regularised
    w = rng.normal(scale=5.0, size=n) * (rng.uniform(size=n) < 0.8)
    w[:5] = 0.0
    v[:5] = 0.0
    w[5] = -1.0
    v[5] = 0.0                              # u = -0.0: skid must be +-0, not pi
    r = rng.uniform(0.05, 0.3, n)
    for radius in (r, 0.1):
        fast = tm.wheel_motion(v_contact=v, omega=w, radius=radius)
        ref = tm._wheel_motion_reference(v_contact=v, omega=w, radius=radius)
        kern = tk.motion_kernel.py_func if tk.HAVE_NUMBA else tk.motion_kernel
        out = np.empty((4, n))
        assert kern(v, w, np.broadcast_to(np.asarray(radius, dtype=float), (n,)), 1e-3, out) == 0
        for k, f in enumerate(('slip', 'skid', 'direction', 'activity')):
            close(getattr(fast, f), getattr(ref, f))
            close(out[k], getattr(ref, f))
            assert np.array_equal(np.signbit(getattr(fast, f)), np.signbit(getattr(ref, f)))


@pytest.mark.parametrize('bad', ['nan_v', 'inf_omega', 'radius0', 'eps', 'shape'])
def test_motion_errors_same_as_reference(bad):
    kw = dict(v_contact=np.ones((3, 3)), omega=np.ones(3), radius=np.full(3, 0.1))
    if bad == 'nan_v':
        kw['v_contact'][1, 2] = np.nan
    elif bad == 'inf_omega':
        kw['omega'][0] = np.inf
    elif bad == 'radius0':
        kw['radius'][2] = 0.0
    elif bad == 'eps':
        kw['speed_epsilon'] = 0.0
    else:
        kw['omega'] = np.ones(2)
    assert _message(tm.wheel_motion, **kw) == _message(tm._wheel_motion_reference, **kw)


def test_kernels_are_compiled_when_numba_is_there():
    if not ck.HAVE_NUMBA:
        pytest.skip('numba not installed: the kernels run as Python')
    for k in (ck.contacts_kernel, tk.forces_kernel, tk.motion_kernel, tk.wrench_kernel):
        assert hasattr(k, 'py_func')


def test_jit_without_a_cache_location_still_compiles():
    """A function numba cannot cache (no source file here, like a read-only
    install without a writable home) is compiled uncached instead of failing."""
    from terrasim_ros.core import _numba
    ns = {}
    exec('def f(x):\n    return 2.0 * x\n', ns)
    g = _numba.jit(ns['f'])
    assert g(1.5) == 3.0
    if _numba.HAVE_NUMBA:
        import numba
        with pytest.raises(RuntimeError, match='cannot cache'):
            numba.njit(cache=True)(ns['f'])
        assert hasattr(g, 'py_func')


@pytest.mark.parametrize('soil_name', ['toyoura_flat', 'toyoura_slope'])
def test_sinkage_slip_sets_the_exponent_only(soil_name):
    """``sinkage_slip`` (the engine's mode) replaces |s| in N = n0 + n1 |s| and,
    braking (s < 0), the slip of the drawbar-pull correction 1 + c_P1 + c_P2 s by
    max(s, 0) = 0 (docs/engine.md, "Braking"), and nothing else: equal to ``slip``
    it changes nothing at s >= 0 (bit for bit); the result equals the
    reference's and the pure-Python kernel's, and the reference evaluated with a
    soil whose n0 is n0 + n1 |sinkage_slip|, n1 = 0 (and c_P2 = 0 where s < 0)."""
    import dataclasses
    soil = load_soil(soil_name)
    rng = np.random.default_rng(11)
    kw = _force_inputs(rng, 24)
    ss = rng.uniform(-1.0, 1.0, 24)
    slip = np.clip(np.array(kw['slip'], dtype=float), -1.0, 1.0)
    drive = slip >= 0.0
    assert drive.any() and (~drive).any()
    a = tm.wheel_soil_forces(soil=soil, **kw)
    b = tm.wheel_soil_forces(soil=soil, sinkage_slip=np.array(kw['slip'], dtype=float), **kw)
    for f in FORCE_FIELDS:
        np.testing.assert_array_equal(getattr(a, f)[drive], getattr(b, f)[drive])
    fast = tm.wheel_soil_forces(soil=soil, sinkage_slip=ss, **kw)
    ref = tm._wheel_soil_forces_reference(soil=soil, sinkage_slip=ss, **kw)
    py = _py_forces(kw, soil, None, None, None, sinkage_slip=ss)
    for f in FORCE_FIELDS:
        np.testing.assert_allclose(getattr(fast, f), getattr(ref, f), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(getattr(fast, f), py[f], rtol=1e-12, atol=1e-12)
    for i in range(24):
        s1 = dataclasses.replace(soil, n0=soil.n0 + soil.n1 * abs(float(np.clip(ss[i], -1, 1))), n1=0.0)
        if not drive[i]:
            s1 = dataclasses.replace(s1, c_P2=0.0)
        one = {k: (np.asarray(v)[i:i + 1] if np.ndim(v) else v) for k, v in kw.items()}
        r1 = tm._wheel_soil_forces_reference(soil=s1, mean_normal_force=float(np.mean(ref.normal)), **one)
        r0 = tm._wheel_soil_forces_reference(soil=soil, sinkage_slip=ss[i:i + 1],
                                             mean_normal_force=float(np.mean(ref.normal)), **one)
        for f in FORCE_FIELDS:
            np.testing.assert_allclose(getattr(r0, f), getattr(r1, f), rtol=1e-12, atol=1e-12)
