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
geometry>, soil, sinkage_slip=max(s, 0))`` predicts F_N, F_DP, M_R, F_S at the
recorded sinkage and slip (the engine's steady state: braking does not
excavate).  Residuals are weighted by the noise of each point: the sensor
noise of one sample (``sigma_force`` 1 N, ``sigma_moment`` 0.05 N m) over
sqrt(samples averaged).  With ``sigma_sinkage`` > 0 the measured sinkage is
noisy too (errors in variables): each point's true sinkage is a parameter
with the residual ``(z_measured - z) / sigma_z``, so sinkage noise does not
bias the exponent (regression dilution, which put K_s 20-30 % low at 1 mm).
Fit: ``scipy.optimize.least_squares`` (trust-region reflective, bounds),
positive scale parameters (K_s, k, k_y) in log space, six starts.  Standard
errors ``sqrt(diag(s^2 (J^T J)^-1))`` (SVD of the Jacobian, no truncation;
the block of the named parameters, i.e. marginal over the latent sinkages)
with ``s^2 = RSS / dof``; correlation from the same covariance.

Which parameters the data determine: from the fit with *every* named
parameter free, a parameter is determined if its standard error is at most
``max_rel_se`` (default 0.05, so that the +-2 SE interval lies within +-10 %)
of its value (of its start value if it may be 0 and was fitted to ~0) and it
is not on a bound.  A null direction of the Jacobian (K_s traded against n0)
gives every parameter along it a large standard error, so none of them is
reported; holding one at a wrong value and quoting the others' conditional
errors (which made K_s compensate n0 by a factor of 10 on dry sand) is not
done.  The soil written: each undetermined parameter, least determined
first, back at its start value with the others refitted, if the data are
consistent with that (cost rise within the chi-square 95 % bound); one whose
start value the data exclude keeps its full-fit value, flagged "for
prediction only".
Judge a fit also by its predictions on held-out points.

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


_FIELDS = ('slip', 'sinkage', 'F_N', 'F_DP', 'M_R', 'skid', 'F_S', 'W_bar', 'count')


@dataclass
class Points:
    """Steady wheel data, arrays (m,) (NaN = not measured); ``source`` text.

    ``count`` (m,): samples averaged into each point (a bag window's length;
    CSV rows: 1); a point's noise is the sensor noise / sqrt(count).  None = 1.
    """

    slip: np.ndarray
    sinkage: np.ndarray
    F_N: np.ndarray
    F_DP: np.ndarray
    M_R: np.ndarray
    skid: np.ndarray
    F_S: np.ndarray
    W_bar: np.ndarray
    count: np.ndarray = None
    source: str = ''

    def __post_init__(self):
        if self.count is None:
            self.count = np.ones(len(self.slip))
        self.count = np.asarray(self.count, dtype=float)

    def __len__(self):
        return len(self.slip)

    def subset(self, mask) -> 'Points':
        return Points(*(getattr(self, f)[mask] for f in _FIELDS), source=self.source)

    @staticmethod
    def concat(items) -> 'Points':
        return Points(*(np.concatenate([getattr(p, k) for p in items]) for k in _FIELDS),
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
                    max_slip_std=0.02, max_sinkage_drift=1e-3, min_speed=None,
                    t_min=0.0) -> Points:
    """Steady points from a bag: per wheel, the means over ``window``-s windows
    (from ``t_min`` s after the first sample) in which the wheel is in contact,
    driven, travels one way, its slip is not saturated (|s| < 0.999: a wheel
    spinning against its travel has a slip ratio beyond -1, which
    ``wheel_motion`` clips), its slip's std <= ``max_slip_std`` and its
    sinkage changed by at most ``max_sinkage_drift`` m from the window's first
    half to its second (the means of the halves; a wheel still digging in or
    climbing out of its rut is not steady).  A wheel travelling backward
    (``terramechanics.wheel_motion`` direction -1) has its F_DP, M_R and F_S
    mirrored into its travel frame (the model's mirror symmetry), so every
    point is a forward-travel point.  The wheel centre must also travel at
    ``min_speed`` m/s at least (default twice the engine's slip-regularising
    speed, 0.04 m/s: below it the engine blends the paper's tangential forces
    toward static friction, and a slip ratio of two small speeds is noisy;
    on dry sand at slip 0.73, 0.027 m/s, its drawbar pull was 0.5-1 N above
    the model's).  ``count`` = samples in the window."""
    from terrasim_ros.analysis.wheels import speed_epsilon
    v_min = 2.0 * speed_epsilon() if min_speed is None else float(min_speed)
    from terrasim_ros.analysis.analyze import analyze_bag
    res = analyze_bag(bag, topic_map=topic_map, rover=rover, terrain=terrain, progress=False)
    s = res.series
    t = s['t']
    edges = np.arange(t[0] + t_min, t[-1] + window, window)
    fn_all = np.stack([s[f'fn_{w}'] for w in res.wheel_names], axis=1)
    out = {c: [] for c in _FIELDS}
    for a, b in zip(edges[:-1], edges[1:]):
        m = (t >= a) & (t < b)
        if m.sum() < 4:
            continue
        wbar = float(np.nanmean(fn_all[m]))
        for w in res.wheel_names:
            sl = s[f'slip_{w}'][m]
            fn = s[f'fn_{w}'][m]
            z = s[f'sinkage_{w}'][m]
            omega = s[f'omega_{w}'][m]
            d = s[f'dir_{w}'][m] if f'dir_{w}' in s else np.ones(len(sl))
            vx = s[f'vxc_{w}'][m] if f'vxc_{w}' in s else np.full(len(sl), np.inf)
            half = len(z) // 2
            if not (np.all(np.isfinite(fn)) and np.all(fn > 0) and np.all(np.isfinite(z))
                    and np.all(np.abs(omega) > 0.05) and np.std(sl) <= max_slip_std
                    and np.all(d == d[0]) and np.all(np.abs(sl) < 0.999)
                    and np.all(np.abs(vx) >= v_min)
                    and abs(np.mean(z[half:]) - np.mean(z[:half])) <= max_sinkage_drift):
                continue
            out['slip'].append(np.mean(sl))
            out['sinkage'].append(np.mean(z))
            out['F_N'].append(np.mean(fn))
            out['F_DP'].append(d[0] * np.mean(s[f'fdp_{w}'][m]))
            out['M_R'].append(d[0] * np.mean(s[f'mr_{w}'][m]))
            out['skid'].append(np.mean(s[f'skid_{w}'][m]))
            out['F_S'].append(d[0] * np.mean(s[f'fs_{w}'][m]))
            out['W_bar'].append(wbar)
            out['count'].append(float(m.sum()))
    if not out['slip']:
        raise IdentifyError(f'bag {bag}: no steady window (driven wheel in contact with a '
                            f'steady slip and sinkage for {window} s)')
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
    """Model F_N, F_DP, M_R, F_S (arrays (m,)) at the points' sinkage, slip, skid,
    forward travel, with the engine's steady slip-sinkage: the sinkage exponent
    ``N = n0 + n1 max(s, 0)`` (braking does not excavate, docs/engine.md; the
    paper's ``n1 |s|`` differs only for s < 0)."""
    m = len(points)
    slip = np.ascontiguousarray(points.slip, dtype=float)
    f = _tm.wheel_soil_forces(sinkage=np.ascontiguousarray(points.sinkage, dtype=float),
                              slip=slip, sinkage_slip=np.maximum(slip, 0.0),
                              skid=np.ascontiguousarray(points.skid, dtype=float),
                              soil=soil, mean_normal_force=np.ascontiguousarray(points.W_bar),
                              direction=np.ones(m), **geometry.kwargs())
    return {'F_N': np.asarray(f.normal), 'F_DP': np.asarray(f.drawbar_pull),
            'M_R': np.asarray(f.resistance_moment), 'F_S': np.asarray(f.side)}


@dataclass
class Identification:
    """Result.  ``values``/``initial``/``se`` dict name -> value (SI, phi in deg;
    se None for parameters not fitted; ``values`` of the determined parameters
    are the full fit's, every named parameter free, the estimate ``se``
    belongs to; of the others the start values); ``written`` name -> the
    value in ``soil`` of every parameter refitted for it (the determined ones
    may differ slightly from ``values``: refitted with undetermined ones held
    at their start values); ``fitted`` (determined, fitted) and
    ``undetermined`` (kept at the start value) name lists; ``corr`` (p, p)
    correlation of ``fitted`` and ``corr_all`` that of every name in ``names``
    (the fit with all of them free); ``rel_se`` name -> relative standard
    error in that fit; ``soil`` the identified Soil; ``rms`` per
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
    names: list = field(default_factory=list)
    corr_all: np.ndarray = None
    written: dict = field(default_factory=dict)
    rel_se: dict = field(default_factory=dict)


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


def _dof(points, quantities):
    return sum(int(np.isfinite(getattr(points, q)).sum()) for q in quantities)


def _resid_at(points, geometry, soil, sigma, quantities):
    pr = predict(points, geometry, soil)
    w = np.sqrt(points.count)
    return np.concatenate([((getattr(points, q) - pr[q]) * w / sigma[q])
                           [np.isfinite(getattr(points, q))] for q in quantities])


def identify(points: Points, geometry: WheelGeometry, soil_init: Soil, fit, *,
             sigma_force: float = 1.0, sigma_moment: float = 0.05,
             sigma_sinkage: float = 0.0, max_rel_se: float = 0.05,
             starts: int = 6) -> Identification:
    """Bounded least squares of ``fit`` parameters and the verdict on which the
    data determine (see the module docstring).  ``sigma_*`` are the noise of
    one sample (N, N m, m); a point averages ``points.count`` samples.
    ``sigma_sinkage`` > 0 treats the measured sinkage as noisy (errors in
    variables); 0 takes it as exact."""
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
    if not (sigma_force > 0 and sigma_moment > 0 and sigma_sinkage >= 0 and max_rel_se > 0):
        raise IdentifyError('sigma_force, sigma_moment and max_rel_se must be > 0, '
                            'sigma_sinkage >= 0')
    quantities = [q for q in ('F_N', 'F_DP', 'M_R', 'F_S')
                  if np.isfinite(getattr(points, q)).any()]
    sigma = {'F_N': sigma_force, 'F_DP': sigma_force, 'F_S': sigma_force, 'M_R': sigma_moment}
    base = soil_mapping(soil_init)
    initial = {n: (base[n] if n in base else base['k_phi'] + base['k_c'] / geometry.width)
               for n in FIT_NAMES}

    from terrasim_ros.analysis.identify_fit import fit_parameters

    def run(active):
        return fit_parameters(points, geometry, base, active, sigma, quantities, starts,
                              sigma_sinkage)
    # 1. every named parameter free: the marginal standard errors say what the
    # data determine, whatever the start values of the others
    sol, full, se_full, corr_all, _ = run(names)
    chi2_red = 2.0 * sol.cost / max(_dof(points, quantities) - len(names), 1)
    if chi2_red > 2.0:
        notes.append(f'the residuals are {math.sqrt(chi2_red):.3g} times the stated noise '
                     f'(reduced chi-square {chi2_red:.3g}): the standard errors are scaled by '
                     f'that, but a systematic model error can bias values beyond them; '
                     f'check the residual plots and held-out predictions')
    start = np.abs(np.array([initial[n] for n in names]))
    zero_ok = np.array([n in _ZERO_OK for n in names])
    ref = np.where(zero_ok & (np.abs(full) < 0.1 * start), start, np.abs(full))
    rel = np.where(ref > 0, se_full / np.where(ref > 0, ref, 1.0), np.inf)
    undetermined = []
    for i, n in enumerate(names):
        b0, b1 = _BOUNDS[n]
        at = (abs(full[i] - b0) <= 1e-6 * max(abs(b0), 1e-12) or
              abs(full[i] - b1) <= 1e-6 * max(abs(b1), 1e-12))
        if at and not (n in _ZERO_OK and b0 == 0.0 and full[i] <= 1e-9):
            notes.append(f'{n}: not determined by this data (driven onto a bound, '
                         f'{full[i]:.6g})')
            undetermined.append(n)
        elif not (rel[i] <= max_rel_se):
            notes.append(f'{n}: not determined by this data (relative standard error '
                         f'{rel[i]:.3g} > {max_rel_se:g} with {", ".join(names)} free)')
            undetermined.append(n)
    # 2. the soil to write: each undetermined parameter (least determined
    # first) goes back to its start value, the rest refitted, if the data are
    # consistent with that (the cost rise over the full fit, in units of the
    # residual variance, within the chi-square 95 % bound for the number held);
    # one the data exclude at its start value keeps its full-fit value, for
    # prediction only
    nat, active, corr = full, list(names), corr_all
    held = []
    if undetermined:
        from scipy.stats import chi2
        s2 = 2.0 * sol.cost / max(_dof(points, quantities) - len(names), 1)
        cost_full = sol.cost
        for n in sorted(undetermined, key=lambda n: -rel[names.index(n)]):
            trial = held + [n]
            act = [m for m in names if m not in trial]
            if act:
                sol_c, nat_c, _, corr_c, _ = run(act)
                cost_c = sol_c.cost
            else:
                sol_c, nat_c, corr_c = None, np.zeros(0), np.zeros((0, 0))
                cost_c = 0.5 * float(np.sum(_resid_at(points, geometry, soil_init, sigma,
                                                      quantities) ** 2))
            rise = 2.0 * (cost_c - cost_full) / s2
            bound = float(chi2.ppf(0.95, len(trial)))
            if rise <= bound:
                held, active = trial, act
                sol, nat, corr = sol_c, nat_c, corr_c
                notes.append(f'{n}: the soil keeps its start value {initial[n]:.6g} (the data '
                             f'are consistent with it: cost rise {rise:.3g} <= {bound:.3g}, '
                             f'chi-square 95 %, with {", ".join(trial)} held)')
            else:
                notes.append(f'{n}: the data exclude its start value (cost rise {rise:.3g} > '
                             f'{bound:.3g}, chi-square 95 %) without pinning it to '
                             f'{max_rel_se:g}: the soil keeps the fit\'s value, for '
                             f'prediction only; do not read it as measured')
    values = dict(initial)
    se_d = {n: None for n in FIT_NAMES}
    fitted = [n for n in active if n not in undetermined]
    if active:
        for n in fitted:
            # the estimate the standard error belongs to: the full fit's (the
            # soil's refitted value is conditional on the start values held)
            values[n] = float(full[names.index(n)])
            se_d[n] = float(se_full[names.index(n)])
        keep = [names.index(n) for n in fitted]
        corr = np.asarray(corr_all)[np.ix_(keep, keep)]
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
    written = {n: float(v) for n, v in zip(active, nat)}
    return Identification(values=values, initial=initial, se=se_d, fitted=fitted,
                          undetermined=undetermined, written=written, corr=np.asarray(corr),
                          soil=soil, rms=rms,
                          residuals=residuals, points=points, geometry=geometry, cost=cost,
                          notes=notes, names=list(names), corr_all=np.asarray(corr_all),
                          rel_se={n: float(r) for n, r in zip(names, rel)})


def write_soil(result: Identification, path, *, name=None, data_desc='') -> Path:
    """A soil file (load_soil accepts it) with the identification in ``sources``."""
    import yaml
    d = soil_mapping(result.soil)
    d['name'] = name or Path(path).stem
    fitted = ', '.join(f'{n} = {result.values[n]:.6g} +- {result.se[n]:.2g}'
                       + (f' (written {result.written[n]:.6g}, refitted with the '
                          f'undetermined at their start values)'
                          if abs(result.written.get(n, result.values[n]) - result.values[n])
                          > 1e-9 * abs(result.values[n]) else '')
                       for n in result.fitted)
    src = [f'terrasim identify: bounded least squares (scipy) of {fitted} on '
           f'{len(result.points)} steady points ({data_desc or result.points.source}); '
           f'wheel r = {result.geometry.radius} m, b = {result.geometry.width} m, '
           f'h = {result.geometry.lug_height} m, r_s = {result.geometry.shearing_radius} m; '
           f'RMS residuals ' + ', '.join(f'{q} {v:.3g}' for q, v in result.rms.items()
                                         if v is not None)]
    if result.undetermined:
        kept = [n for n in result.undetermined if n not in result.written]
        fit_only = [n for n in result.undetermined if n in result.written]
        if kept:
            src.append('not determined by the data, kept at the start soil\'s values: ' +
                       ', '.join(kept))
        if fit_only:
            src.append('not determined by the data (the start values are excluded), written '
                       'at the fit\'s values for prediction only: ' +
                       ', '.join(f'{n} = {result.written[n]:.6g}' for n in fit_only))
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
