"""The least-squares core of :mod:`terrasim_ros.analysis.identify` (one fit).

:func:`fit_parameters` fits the named soil parameters (the others at the
start soil's values) to steady wheel points by ``scipy.optimize.least_squares``
(trust-region reflective, bounds, log space for the scale parameters, six
starts), optionally with errors in variables: each point's true sinkage is a
parameter too, with the residual ``(z_measured - z) / sigma_z``.  The
Jacobian is built by forward differences, one evaluation per soil parameter
and one for all the latent sinkages (each residual depends on its own
point's sinkage only).  Covariance: ``s^2 (J^T J)^-1`` through the SVD of
the scaled Jacobian (no truncation), the block of the soil parameters, i.e.
marginal over the latent sinkages; ``s^2 = RSS / dof``.  Units: SI, friction
angle in degrees.
"""
from __future__ import annotations

import math

import numpy as np

from terrasim_ros.core import terramechanics as _tm

__all__ = ['fit_parameters']


def fit_parameters(points, geometry, base, names, sigma, quantities, starts=6,
                   sigma_sinkage=0.0):
    """One multi-start fit of ``names`` (the others at ``base``).  Returns
    ``(sol, nat, se, corr, sinkage)``: natural values (p,), standard errors (p,)
    and correlation (p, p) marginal over the latent sinkages (errors in
    variables, when ``sigma_sinkage`` > 0), fitted sinkages (m,)."""
    from scipy.optimize import least_squares

    from terrasim_ros.analysis.identify import _BOUNDS, _LOG, Points, _with, predict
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
    p = len(names)
    m = len(points)
    eiv = sigma_sinkage > 0
    z_meas = np.asarray(points.sinkage, dtype=float)
    w = np.sqrt(points.count)
    z_hi = geometry.radius * (1.0 - math.cos(_tm.DEFAULT_MAX_ENTRY_ANGLE))
    if eiv:
        x0 += list(np.clip(z_meas, 1e-6, z_hi))
        lo += [1e-7] * m
        hi += [z_hi] * m
    lo_a, hi_a = np.array(lo), np.array(hi)
    x0 = np.clip(np.array(x0), lo_a + 1e-12, hi_a - 1e-12)
    sz = sigma_sinkage / w if eiv else None

    def natural(x):
        return [math.exp(v) if n in _LOG else v for n, v in zip(names, x[:p])]
    meas = {q: getattr(points, q) for q in quantities}
    fin = {q: np.isfinite(meas[q]) for q in quantities}
    sig = {q: sigma[q] / w for q in quantities}
    n_res = sum(int(f.sum()) for f in fin.values()) + (m if eiv else 0)
    rows_of = np.concatenate([np.nonzero(fin[q])[0] for q in quantities])

    def resid(x):
        try:
            soil = _with(base, names, natural(x))
        except ValueError:
            return np.full(n_res, 1e6)
        z = x[p:] if eiv else z_meas
        pr = predict(Points(**{**points.__dict__, 'sinkage': z}), geometry, soil)
        parts = [((meas[q] - pr[q]) / sig[q])[fin[q]] for q in quantities]
        if eiv:
            parts.append((z_meas - z) / sz)
        return np.concatenate(parts)

    def jac(x, r0=None):
        """Forward differences: one evaluation per parameter, one for all the
        latent sinkages (each residual depends on its own point's only)."""
        r0 = resid(x) if r0 is None else r0
        J = np.zeros((n_res, len(x)))
        for i in range(p):
            h = 1e-6 * max(1.0, abs(x[i]))
            h = -h if x[i] + h > hi_a[i] else h
            xp = x.copy()
            xp[i] += h
            J[:, i] = (resid(xp) - r0) / h
        if eiv:
            z = x[p:]
            h = 1e-6 * np.maximum(z, 1e-4)
            h = np.where(z + h > z_hi, -h, h)
            d = (resid(np.concatenate([x[:p], z + h])) - r0)
            k = len(rows_of)
            J[np.arange(k), p + rows_of] = d[:k] / h[rows_of]
            J[k + np.arange(m), p + np.arange(m)] = d[k:] / h
        return J
    # multi-start: the start soil, then seeded points around it (the K_s-n0
    # valley has poor local minima); the lowest cost wins
    rng = np.random.default_rng(12345)
    sol = None
    for j in range(starts):
        xs = x0.copy()
        if j > 0:
            span = np.where([n in _LOG for n in names], math.log(10.0),
                            0.25 * (hi_a[:p] - lo_a[:p]))
            xs[:p] = np.clip(x0[:p] + rng.uniform(-1, 1, p) * span, lo_a[:p] + 1e-9,
                             hi_a[:p] - 1e-9)
        cand = least_squares(resid, xs, jac=jac, bounds=(lo_a, hi_a), method='trf',
                             x_scale='jac', max_nfev=200)
        if sol is None or cand.cost < sol.cost:
            sol = cand
    nat = np.array(natural(sol.x))
    r0 = resid(sol.x)
    J = jac(sol.x, r0)
    # theta columns to natural units (d/d log v = v d/dv), then relative:
    # scaled by the larger of the value and the start value (a parameter
    # fitted to ~0, e.g. a negligible cohesion, is judged against its start)
    x_nat0 = np.array(natural(x0))
    scale = np.maximum(np.abs(nat), np.abs(x_nat0))
    scale = np.where(scale > 0, scale, 1.0)
    for i, n in enumerate(names):
        J[:, i] *= (scale[i] / nat[i]) if n in _LOG else scale[i]
    if eiv:
        J[:, p:] *= sz          # latent sinkages in units of their own noise
    dof = max(n_res - len(sol.x), 1)
    s2 = float(np.sum(r0 ** 2) / dof)
    # covariance through the SVD of the scaled Jacobian: no truncation, a null
    # direction gives a huge variance to the parameters along it; the theta
    # block of the full inverse is the covariance marginal over the sinkages
    _, sv, Vt = np.linalg.svd(J, full_matrices=False)
    with np.errstate(over='ignore', divide='ignore'):
        inv2 = np.minimum(1.0 / np.maximum(sv, 1e-150) ** 2, 1e300)
    Vp = Vt[:, :p]
    cov_rel = s2 * (Vp.T * inv2) @ Vp
    d = np.sqrt(np.maximum(np.diag(cov_rel), 0.0))
    se = d * scale
    with np.errstate(invalid='ignore', divide='ignore'):
        corr = np.clip(cov_rel / np.outer(d, d), -1.0, 1.0)
    sinkage = np.array(sol.x[p:]) if eiv else z_meas.copy()
    return sol, nat, se, corr, sinkage
