"""Identify the paper's wheel-soil parameters (Eq. 16-20) from steady wheel data.

Data (:class:`Points`, arrays (m,)): slip s, sinkage z (m), normal force F_N
(N), drawbar pull F_DP (N); optional resistance moment M_R (N m), skid angle
beta (rad), side force F_S (N), mean wheel load W_bar (N; default F_N, i.e.
a single wheel: the load corrections c_P3, c_M then have no effect).  From a
test-bed CSV (:func:`load_csv`: header naming ``slip,sinkage,F_N,F_DP``,
optional ``M_R,skid,F_S,W_bar``, SI, one steady point per row, other columns
ignored) or from bags (:func:`points_from_bag`: 1 s windows in which a driven
wheel's slip is steady, averaged).

Model: ``terramechanics.wheel_soil_forces(sinkage=z, slip=s, skid=beta, <wheel
geometry>, soil)`` predicts F_N, F_DP, M_R, F_S at the recorded sinkage and
slip.  Residuals are weighted by the sensor noise (``sigma``: 1 N for forces,
0.05 N m for moments by default).  Fit: ``scipy.optimize.least_squares``
(trust-region reflective, bounds), positive scale parameters (K_s, k, k_y) in
log space.  Standard errors ``sqrt(diag(s^2 (J^T J)^-1))`` with ``s^2 =
RSS / (m - p)``, correlation matrix from the same covariance.

Which parameters the data determine: after a fit, a parameter whose relative
standard error exceeds ``max_rel_se`` (default 0.25) or whose Jacobian
column is (numerically) dependent on the others is *not determined*; the
worst one is fixed at its starting value and the fit repeated until every
fitted parameter is determined.  :class:`Identification` lists both sets;
the soil written keeps the starting values of the undetermined ones.

Names: soil-file keys (``K_s n0 n1 cohesion friction_angle_deg k k_y c_P1 c_P2
c_P3 c_M``) and the short forms ``c`` (cohesion) and ``phi`` (friction angle,
degrees).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from terrasim_ros.core import terramechanics as _tm
from terrasim_ros.core.soil import Soil, soil_from_mapping

__all__ = ['Points', 'WheelGeometry', 'Identification', 'IdentifyError', 'load_csv',
           'points_from_bag', 'identify', 'soil_mapping', 'write_soil', 'residual_plots',
           'predict', 'FIT_NAMES', 'ALIASES']

FIT_NAMES = ('K_s', 'n0', 'n1', 'cohesion', 'friction_angle_deg', 'k', 'k_y', 'c_P1', 'c_P2',
             'c_P3', 'c_M')
ALIASES = {'c': 'cohesion', 'phi': 'friction_angle_deg'}
_LOG = {'K_s', 'k', 'k_y'}
#: parameters whose value may physically be 0
_ZERO_OK = {'cohesion', 'n1', 'c_P1', 'c_P2', 'c_P3', 'c_M'}
_BOUNDS = {'K_s': (1e2, 1e9), 'n0': (0.05, 3.0), 'n1': (-1.0, 3.0), 'cohesion': (0.0, 1e5),
           'friction_angle_deg': (5.0, 60.0), 'k': (1e-4, 0.5), 'k_y': (1e-4, 0.5),
           'c_P1': (-0.9, 2.0), 'c_P2': (-0.9, 0.9), 'c_P3': (-0.95, 0.95),
           'c_M': (-0.95, 0.95)}
REQUIRED_COLUMNS = ('slip', 'sinkage', 'F_N', 'F_DP')
OPTIONAL_COLUMNS = ('M_R', 'skid', 'F_S', 'W_bar')


class IdentifyError(ValueError):
    """Bad identification input (names the file, column or parameter)."""


@dataclass
class Points:
    """Steady wheel data, arrays (m,) (NaN = not measured); ``source`` text."""

    slip: np.ndarray
    sinkage: np.ndarray
    F_N: np.ndarray
    F_DP: np.ndarray
    M_R: np.ndarray
    skid: np.ndarray
    F_S: np.ndarray
    W_bar: np.ndarray
    source: str = ''

    def __len__(self):
        return len(self.slip)

    def subset(self, mask) -> 'Points':
        return Points(*(getattr(self, f)[mask] for f in
                        ('slip', 'sinkage', 'F_N', 'F_DP', 'M_R', 'skid', 'F_S', 'W_bar')),
                      source=self.source)

    @staticmethod
    def concat(items) -> 'Points':
        f = ('slip', 'sinkage', 'F_N', 'F_DP', 'M_R', 'skid', 'F_S', 'W_bar')
        return Points(*(np.concatenate([getattr(p, k) for p in items]) for k in f),
                      source='; '.join(p.source for p in items))


@dataclass(frozen=True)
class WheelGeometry:
    """radius r, width b, lug_height h, shearing_radius r_s, deformation_radius R_i (m)."""

    radius: float
    width: float
    lug_height: float
    shearing_radius: float
    deformation_radius: float

    @staticmethod
    def from_rover(rover, wheel=None) -> 'WheelGeometry':
        names = list(rover.wheel_names)
        k = 0 if wheel is None else (names.index(wheel) if wheel in names else None)
        if k is None:
            raise IdentifyError(f'rover {rover.name} has no wheel {wheel!r} (wheels: {names})')
        w = rover.wheels[k]
        return WheelGeometry(float(w.radius), float(w.width), float(w.lug_height),
                             float(w.shearing_radius), float(w.deformation_radius))

    @staticmethod
    def from_dimensions(radius, width, lug_height=0.0) -> 'WheelGeometry':
        """r_s = R_i = r + h/2 (the rover-file default)."""
        r = float(radius)
        h = float(lug_height)
        if not (r > 0 and width > 0 and h >= 0):
            raise IdentifyError('wheel radius and width must be > 0 and lug height >= 0 (m)')
        return WheelGeometry(r, float(width), h, r + 0.5 * h, r + 0.5 * h)

    def kwargs(self):
        return dict(radius=self.radius, width=self.width, lug_height=self.lug_height,
                    shearing_radius=self.shearing_radius,
                    deformation_radius=self.deformation_radius)


def load_csv(path) -> Points:
    """A test-bed CSV (see the module docstring); errors name the file, row, column."""
    p = Path(path)
    try:
        f = open(p, newline='', encoding='utf-8')
    except OSError as exc:
        raise IdentifyError(f'data file {p}: {exc.strerror}') from None
    with f:
        reader = csv.DictReader(row for row in f if not row.lstrip().startswith('#'))
        header = [h.strip() for h in (reader.fieldnames or [])]
        missing = [c for c in REQUIRED_COLUMNS if c not in header]
        if missing:
            raise IdentifyError(f'data file {p}: header lacks column(s) {missing} '
                                f'(needs {",".join(REQUIRED_COLUMNS)}; optional '
                                f'{",".join(OPTIONAL_COLUMNS)})')
        cols = {c: [] for c in REQUIRED_COLUMNS + OPTIONAL_COLUMNS}
        for i, row in enumerate(reader, start=2):
            row = {k.strip(): v for k, v in row.items() if k is not None}
            for c in cols:
                v = (row.get(c) or '').strip()
                if v == '':
                    if c in REQUIRED_COLUMNS:
                        raise IdentifyError(f'data file {p}: row {i}: column {c} is empty')
                    cols[c].append(math.nan)
                    continue
                try:
                    x = float(v)
                except ValueError:
                    raise IdentifyError(f'data file {p}: row {i}: column {c}: not a number: '
                                        f'{v!r}') from None
                if not math.isfinite(x):
                    raise IdentifyError(f'data file {p}: row {i}: column {c}: not finite')
                cols[c].append(x)
    if not cols['slip']:
        raise IdentifyError(f'data file {p}: no data rows')
    a = {c: np.array(v, dtype=float) for c, v in cols.items()}
    a['skid'] = np.nan_to_num(a['skid'], nan=0.0)
    a['W_bar'] = np.where(np.isfinite(a['W_bar']), a['W_bar'], a['F_N'])
    return Points(**a, source=str(p))


def points_from_bag(bag, *, rover=None, topic_map=None, terrain=None, window=1.0,
                    max_slip_std=0.02, t_min=0.0) -> Points:
    """Steady points from a bag: per wheel, the means over ``window``-s windows
    (from ``t_min`` s after the first sample) in which the wheel is in contact,
    driven, and its slip's std <= max_slip_std."""
    from terrasim_ros.analysis.analyze import analyze_bag
    res = analyze_bag(bag, topic_map=topic_map, rover=rover, terrain=terrain, progress=False)
    s = res.series
    t = s['t']
    edges = np.arange(t[0] + t_min, t[-1] + window, window)
    fn_all = np.stack([s[f'fn_{w}'] for w in res.wheel_names], axis=1)
    out = {c: [] for c in ('slip', 'sinkage', 'F_N', 'F_DP', 'M_R', 'skid', 'F_S', 'W_bar')}
    for a, b in zip(edges[:-1], edges[1:]):
        m = (t >= a) & (t < b)
        if m.sum() < 3:
            continue
        wbar = float(np.nanmean(fn_all[m]))
        for w in res.wheel_names:
            sl = s[f'slip_{w}'][m]
            fn = s[f'fn_{w}'][m]
            z = s[f'sinkage_{w}'][m]
            omega = s[f'omega_{w}'][m]
            if not (np.all(np.isfinite(fn)) and np.all(fn > 0) and np.all(np.isfinite(z))
                    and np.all(np.abs(omega) > 0.05) and np.std(sl) <= max_slip_std):
                continue
            out['slip'].append(np.mean(sl))
            out['sinkage'].append(np.mean(z))
            out['F_N'].append(np.mean(fn))
            out['F_DP'].append(np.mean(s[f'fdp_{w}'][m]))
            out['M_R'].append(np.mean(s[f'mr_{w}'][m]))
            out['skid'].append(np.mean(s[f'skid_{w}'][m]))
            out['F_S'].append(np.mean(s[f'fs_{w}'][m]))
            out['W_bar'].append(wbar)
    if not out['slip']:
        raise IdentifyError(f'bag {bag}: no steady window (driven wheel in contact with a '
                            f'steady slip for {window} s)')
    return Points(**{k: np.array(v) for k, v in out.items()}, source=f'bag {bag}')


def soil_mapping(soil: Soil) -> dict:
    """The soil-file mapping of ``soil`` (K_s form if it was given so)."""
    d = {'name': soil.name, 'description': soil.description, 'sources': list(soil.sources),
         'n0': soil.n0, 'n1': soil.n1, 'cohesion': soil.cohesion,
         'friction_angle_deg': math.degrees(soil.friction_angle), 'k': soil.k, 'k_y': soil.k_y,
         'density': soil.density, 'c_P1': soil.c_P1, 'c_P2': soil.c_P2, 'c_P3': soil.c_P3,
         'c_M': soil.c_M}
    if soil.modulus_given == 'K_s':
        d['K_s'] = soil.k_phi
    else:
        d['k_c'] = soil.k_c
        d['k_phi'] = soil.k_phi
    return d


def _with(base: dict, names, values) -> Soil:
    d = dict(base)
    for n, v in zip(names, values):
        if n == 'K_s':
            d.pop('k_c', None)
            d.pop('k_phi', None)
        d[n] = float(v)
    return soil_from_mapping(d, source='identification')


def predict(points: Points, geometry: WheelGeometry, soil: Soil) -> dict:
    """Model F_N, F_DP, M_R, F_S (arrays (m,)) at the points' sinkage, slip, skid."""
    m = len(points)
    f = _tm.wheel_soil_forces(sinkage=np.ascontiguousarray(points.sinkage, dtype=float),
                              slip=np.ascontiguousarray(points.slip, dtype=float),
                              skid=np.ascontiguousarray(points.skid, dtype=float),
                              soil=soil, mean_normal_force=np.ascontiguousarray(points.W_bar),
                              direction=np.ones(m), **geometry.kwargs())
    return {'F_N': np.asarray(f.normal), 'F_DP': np.asarray(f.drawbar_pull),
            'M_R': np.asarray(f.resistance_moment), 'F_S': np.asarray(f.side)}


@dataclass
class Identification:
    """Result.  ``values``/``initial``/``se`` dict name -> value (SI, phi in deg;
    se None for parameters not fitted); ``fitted`` (determined, fitted) and
    ``undetermined`` (kept at the start value) name lists; ``corr`` (p, p)
    correlation of ``fitted``; ``soil`` the identified Soil; ``rms`` per
    quantity (N, N m); ``residuals`` dict quantity -> (m,) (measured - model);
    ``notes`` text lines."""

    values: dict
    initial: dict
    se: dict
    fitted: list
    undetermined: list
    corr: np.ndarray
    soil: Soil
    rms: dict
    residuals: dict
    points: Points
    geometry: WheelGeometry
    cost: float
    notes: list = field(default_factory=list)


def _resolve_names(fit):
    names = []
    for n in fit:
        n = ALIASES.get(n.strip(), n.strip())
        if n not in FIT_NAMES:
            raise IdentifyError(f'--fit: unknown parameter {n!r} (allowed: '
                                f'{", ".join(FIT_NAMES)}, or c, phi)')
        if n not in names:
            names.append(n)
    if not names:
        raise IdentifyError('--fit: name at least one parameter')
    return names


def _fit(points, geometry, base, names, sigma, quantities, starts=6):
    x0, lo, hi = [], [], []
    for n in names:
        v = float(base[n]) if n in base else float('nan')
        if n == 'K_s' and n not in base:
            v = float(base['k_phi'] + base['k_c'] / geometry.width)
        b0, b1 = _BOUNDS[n]
        v = min(max(v, b0 * (1 + 1e-9) if b0 > 0 else b0), b1)
        if n in _LOG:
            x0.append(math.log(v))
            lo.append(math.log(b0))
            hi.append(math.log(b1))
        else:
            x0.append(v)
            lo.append(b0)
            hi.append(b1)
    x0 = np.clip(np.array(x0), np.array(lo) + 1e-12, np.array(hi) - 1e-12)

    def natural(x):
        return [math.exp(v) if n in _LOG else v for n, v in zip(names, x)]
    meas = {q: getattr(points, q) for q in quantities}

    def resid(x):
        try:
            soil = _with(base, names, natural(x))
        except ValueError:
            return np.full(sum(int(np.isfinite(meas[q]).sum()) for q in quantities), 1e6)
        pr = predict(points, geometry, soil)
        parts = [((meas[q] - pr[q]) / sigma[q])[np.isfinite(meas[q])] for q in quantities]
        return np.concatenate(parts)
    from scipy.optimize import least_squares
    lo_a, hi_a = np.array(lo), np.array(hi)
    # multi-start: the start soil, then seeded points around it (the K_s-n0
    # valley has poor local minima); the lowest cost wins
    rng = np.random.default_rng(12345)
    sol = None
    for j in range(starts):
        if j == 0:
            xs = x0
        else:
            span = np.where([n in _LOG for n in names], math.log(10.0), 0.25 * (hi_a - lo_a))
            xs = np.clip(x0 + rng.uniform(-1, 1, len(x0)) * span, lo_a + 1e-9, hi_a - 1e-9)
        cand = least_squares(resid, xs, bounds=(lo, hi), method='trf', x_scale='jac',
                             diff_step=1e-6, max_nfev=300)
        if sol is None or cand.cost < sol.cost:
            sol = cand
    nat = np.array(natural(sol.x))
    # Jacobian in natural units by central differences at the solution (the one
    # least_squares returns is scaled to zero on active bounds)
    r0 = resid(sol.x)
    m, p = len(r0), len(names)
    Jn = np.empty((m, p))
    nat_lo = np.array(natural(lo))
    nat_hi = np.array(natural(hi))

    def resid_nat(v):
        return resid([math.log(x) if n in _LOG else x for n, x in zip(names, v)])
    for i in range(p):
        h = 1e-5 * max(abs(nat[i]), 1e-3 * (abs(nat_hi[i] - nat_lo[i]) or 1.0))
        up = nat.copy()
        dn = nat.copy()
        up[i] = min(nat[i] + h, nat_hi[i])
        dn[i] = max(nat[i] - h, nat_lo[i])
        Jn[:, i] = (resid_nat(up) - resid_nat(dn)) / (up[i] - dn[i])
    dof = max(m - p, 1)
    s2 = float(np.sum(r0 ** 2) / dof)
    # relative scale: the larger of the value and the start value (a parameter
    # fitted to ~0, e.g. a negligible cohesion, is judged against its start)
    scale = np.maximum(np.abs(nat), np.abs(np.array(natural(x0))))
    scale = np.where(scale > 0, scale, 1.0)
    Js = Jn * scale
    # covariance of the relative parameters p_i / |p_i| through the SVD of the
    # scaled Jacobian: no truncation, a null direction gives a huge variance
    _, sv, Vt = np.linalg.svd(Js, full_matrices=False)
    with np.errstate(over='ignore', divide='ignore'):
        inv2 = np.minimum(1.0 / np.maximum(sv, 1e-150) ** 2, 1e300)
    cov_rel = s2 * (Vt.T * inv2) @ Vt
    d = np.sqrt(np.maximum(np.diag(cov_rel), 0.0))
    se = d * scale
    with np.errstate(invalid='ignore', divide='ignore'):
        corr = np.clip(cov_rel / np.outer(d, d), -1.0, 1.0)
    cond = float(sv[0] / sv[-1]) if sv.size and sv[-1] > 0 else math.inf
    return sol, nat, se, corr, cond


def identify(points: Points, geometry: WheelGeometry, soil_init: Soil, fit, *,
             sigma_force: float = 1.0, sigma_moment: float = 0.05,
             max_rel_se: float = 0.25, starts: int = 6) -> Identification:
    """Bounded least squares of ``fit`` parameters (see the module docstring)."""
    names = _resolve_names(fit)
    notes = []
    # the model clamps the entry angle at 60 deg: deeper points carry no
    # information on the parameters (zero gradients) and are left out
    z_valid = geometry.radius * (1.0 - math.cos(_tm.DEFAULT_MAX_ENTRY_ANGLE))
    deep = ~(points.sinkage <= z_valid) | ~(points.sinkage > 0)
    if deep.any():
        notes.append(f'{int(deep.sum())} of {len(points)} points left out: sinkage outside '
                     f'(0, {z_valid:.4g}] m, where the model clamps the entry angle at 60 deg')
        points = points.subset(~deep)
    if len(points) < len(names) + 1:
        raise IdentifyError(f'{len(points)} data points cannot determine {len(names)} '
                            f'parameters (need more points than parameters)')
    quantities = [q for q in ('F_N', 'F_DP', 'M_R', 'F_S')
                  if np.isfinite(getattr(points, q)).any()]
    sigma = {'F_N': sigma_force, 'F_DP': sigma_force, 'F_S': sigma_force, 'M_R': sigma_moment}
    base = soil_mapping(soil_init)
    initial = {n: (base[n] if n in base else base['k_phi'] + base['k_c'] / geometry.width)
               for n in FIT_NAMES}
    active = list(names)
    undetermined = []
    while True:
        sol, nat, se, corr, cond = _fit(points, geometry, base, active, sigma, quantities,
                                        starts)
        # relative to the value; for a parameter that may physically be 0 and was
        # fitted to ~0 (a negligible cohesion), relative to its start value
        start = np.abs(np.array([initial[n] for n in active]))
        zero_ok = np.array([n in _ZERO_OK for n in active])
        ref = np.where(zero_ok & (np.abs(nat) < 0.1 * start), start, np.abs(nat))
        rel = np.where(ref > 0, se / np.where(ref > 0, ref, 1.0), np.inf)
        # a parameter driven onto a bound is not determined by the data (except
        # a cohesion of 0, a physical value judged by its standard error)
        for i, n in enumerate(active):
            b0, b1 = _BOUNDS[n]
            at = (abs(nat[i] - b0) <= 1e-6 * max(abs(b0), 1e-12) or
                  abs(nat[i] - b1) <= 1e-6 * max(abs(b1), 1e-12))
            if at and not (n in _ZERO_OK and b0 == 0.0 and nat[i] <= 1e-9):
                rel[i] = np.inf
        bad = [i for i in range(len(active)) if not np.isfinite(rel[i]) or rel[i] > max_rel_se]
        if not bad:
            break
        worst = max(bad, key=lambda i: rel[i] if np.isfinite(rel[i]) else math.inf)
        name = active[worst]
        why = (f'relative standard error {rel[worst]:.3g} > {max_rel_se:g}'
               if np.isfinite(rel[worst]) else 'driven onto a bound or no influence')
        notes.append(f'{name}: not determined by this data ({why} with {", ".join(active)} '
                     f'fitted); kept at its start value {initial[name]:.6g}')
        undetermined.append(name)
        active.pop(worst)
        if not active:
            break
    values = dict(initial)
    se_d = {n: None for n in FIT_NAMES}
    if active:
        for n, v, e in zip(active, nat, se):
            values[n] = float(v)
            se_d[n] = float(e)
        soil = _with(base, active, nat)
        cost = float(sol.cost)
    else:
        soil = soil_init
        corr = np.zeros((0, 0))
        cost = math.nan
    pr = predict(points, geometry, soil)
    residuals = {q: getattr(points, q) - pr[q] for q in ('F_N', 'F_DP', 'M_R', 'F_S')}
    rms = {q: (float(np.sqrt(np.nanmean(r ** 2))) if np.isfinite(r).any() else None)
           for q, r in residuals.items()}
    return Identification(values=values, initial=initial, se=se_d, fitted=active,
                          undetermined=undetermined, corr=np.asarray(corr), soil=soil, rms=rms,
                          residuals=residuals, points=points, geometry=geometry, cost=cost,
                          notes=notes)


def write_soil(result: Identification, path, *, name=None, data_desc='') -> Path:
    """A soil file (load_soil accepts it) with the identification in ``sources``."""
    import yaml
    d = soil_mapping(result.soil)
    d['name'] = name or Path(path).stem
    fitted = ', '.join(f'{n} = {result.values[n]:.6g} +- {result.se[n]:.2g}'
                       for n in result.fitted)
    src = [f'terrasim identify: bounded least squares (scipy) of {fitted} on '
           f'{len(result.points)} steady points ({data_desc or result.points.source}); '
           f'wheel r = {result.geometry.radius} m, b = {result.geometry.width} m, '
           f'h = {result.geometry.lug_height} m, r_s = {result.geometry.shearing_radius} m; '
           f'RMS residuals ' + ', '.join(f'{q} {v:.3g}' for q, v in result.rms.items()
                                         if v is not None)]
    if result.undetermined:
        src.append('not determined by the data, kept at the start soil\'s values: ' +
                   ', '.join(result.undetermined))
    src += [f'other parameters and start values: {s}' for s in result.soil.sources]
    d['sources'] = src
    d['description'] = (f'Identified by terrasim identify from {data_desc or result.points.source}'
                        f' (start: {result.soil.description})')[:2000]
    soil_from_mapping(d, source=str(path))         # what load_soil will check
    Path(path).write_text(yaml.safe_dump(d, sort_keys=False, width=100), encoding='utf-8')
    return Path(path)


def residual_plots(result: Identification, path) -> Path:
    """PNG: measured vs model and residual vs slip for each measured quantity."""
    import matplotlib
    matplotlib.use('Agg', force=False)
    import matplotlib.pyplot as plt
    qs = [q for q in ('F_N', 'F_DP', 'M_R', 'F_S') if np.isfinite(getattr(result.points, q)).any()]
    fig, axs = plt.subplots(2, len(qs), figsize=(3.6 * len(qs), 6), squeeze=False)
    pr = predict(result.points, result.geometry, result.soil)
    for j, q in enumerate(qs):
        meas = getattr(result.points, q)
        unit = 'N m' if q == 'M_R' else 'N'
        axs[0, j].plot(result.points.slip, meas, 'o', ms=3, label='measured')
        axs[0, j].plot(result.points.slip, pr[q], 'x', ms=4, label='model')
        axs[0, j].set_title(f'{q} ({unit})')
        axs[0, j].set_xlabel('slip')
        axs[1, j].plot(result.points.slip, result.residuals[q], 'o', ms=3)
        axs[1, j].axhline(0, color='k', lw=0.5)
        axs[1, j].set_title(f'{q} residual, RMS {result.rms[q]:.3g} {unit}')
        axs[1, j].set_xlabel('slip')
    axs[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)
