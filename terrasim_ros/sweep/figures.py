"""Figures of a sweep table: the mobility map and the distributions per factor.

- ``mobility_map.png``: one column per slope direction; top row the success
  rate, bottom row the mean slip ratio (mean over wheels and samples, then
  over the cell's runs), over slope (x) and soil (y).  Each cell pools every
  run with that slope, direction and soil (seeds, repetitions, any other
  factor); the cell text gives the value and the run count.
- ``distributions.png``: for each factor that takes more than one value, the
  distribution of the mean slip per value (box: quartiles, whiskers 1.5 IQR)
  with the success rate per value on a second axis; a sampled soil
  parameter (continuous) is a scatter of mean slip against the drawn value,
  successes and failures marked apart.

Runs with ``status == 'error'`` have no physics and are left out (the
figures' titles count them).  ``draw_figures(rows, out_dir)`` is called at
the end of a sweep; ``terrasim sweep --figures DIR`` redraws them from
``DIR/sweep.parquet``.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from terrasim_ros.sweep.spec import FACTOR_COLUMNS

__all__ = ['draw_figures', 'mobility_map', 'distributions', 'cell_stats']

_LABELS = {'rover_name': 'rover', 'soil_label': 'soil', 'slope_deg': 'slope (deg)',
           'direction': 'direction', 'rough_seed': 'rough seed',
           'rms_height_m': 'RMS height (m)', 'correlation_length_m': 'correlation length (m)',
           'speed_m_s': 'speed (m/s)', 'turn_rad_s': 'turn (rad/s)',
           'duration_s': 'duration (s)', 'repetition': 'repetition'}


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _ordered(values):
    uniq = list(dict.fromkeys(values))
    try:
        return sorted(uniq)
    except TypeError:
        return uniq


def cell_stats(rows, slope, direction, soil) -> tuple:
    """``(success rate, mean slip, n runs)`` of the runs in one mobility-map cell."""
    sel = [r for r in rows if r['slope_deg'] == slope and r['direction'] == direction
           and r['soil_label'] == soil]
    if not sel:
        return math.nan, math.nan, 0
    slips = [r['slip_mean'] for r in sel if _finite(r.get('slip_mean'))]
    return (float(np.mean([bool(r['success']) for r in sel])),
            float(np.mean(slips)) if slips else math.nan, len(sel))


def mobility_map(rows, path, *, title: str = '') -> Path:
    """Draw the mobility map of ``rows`` (non-error rows) into ``path``."""
    plt = _plt()
    good = [r for r in rows if r['status'] != 'error']
    n_err = len(rows) - len(good)
    slopes = _ordered(r['slope_deg'] for r in good)
    dirs = list(dict.fromkeys(r['direction'] for r in good))
    soils = list(dict.fromkeys(r['soil_label'] for r in good))
    nd = max(1, len(dirs))
    fig, axes = plt.subplots(2, nd, figsize=(1.2 + 0.55 * len(slopes) * nd + 1.5 * nd,
                                             1.6 + 1.1 * len(soils)),
                             squeeze=False, constrained_layout=True)
    succ = np.full((nd, len(soils), len(slopes)), np.nan)
    slip = np.full_like(succ, np.nan)
    count = np.zeros_like(succ, dtype=int)
    for d, dname in enumerate(dirs):
        for j, soil in enumerate(soils):
            for i, s in enumerate(slopes):
                succ[d, j, i], slip[d, j, i], count[d, j, i] = cell_stats(good, s, dname, soil)
    finite_slip = slip[np.isfinite(slip)]
    smax = max(0.05, float(np.max(np.abs(finite_slip)))) if finite_slip.size else 1.0
    for d, dname in enumerate(dirs):
        for row_i, (data, cmap, vmin, vmax, label) in enumerate((
                (succ[d], 'RdYlGn', 0.0, 1.0, 'success rate'),
                (slip[d], 'coolwarm', -smax, smax, 'mean slip ratio'))):
            ax = axes[row_i, d]
            im = ax.imshow(data, origin='lower', aspect='auto', cmap=cmap, vmin=vmin, vmax=vmax)
            ax.set_xticks(range(len(slopes)), [f'{s:g}' for s in slopes], fontsize=7)
            ax.set_yticks(range(len(soils)), soils, fontsize=7)
            ax.set_xlabel('slope (deg)')
            ax.set_title(f'{dname}: {label}', fontsize=9)
            for j in range(len(soils)):
                for i in range(len(slopes)):
                    v = data[j, i]
                    if np.isfinite(v):
                        ax.text(i, j, f'{v:.2f}', ha='center', va='center', fontsize=6)
            if d == nd - 1:
                fig.colorbar(im, ax=ax, shrink=0.9, label=label)
    n_cell = int(np.max(count)) if count.size else 0
    fig.suptitle(f'{title or "sweep"}: mobility map ({len(good)} runs, up to {n_cell} per '
                 f'cell{f", {n_err} error rows left out" if n_err else ""})', fontsize=10)
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _factors(rows) -> list:
    out = [c for c in FACTOR_COLUMNS if len({r.get(c) for r in rows}) > 1]
    extra = sorted({k for r in rows for k in r
                    if k.startswith('soil_') and k not in ('soil_label', 'soil_overrides')})
    out += [k for k in extra if len({r.get(k) for r in rows if _finite(r.get(k))}) > 1]
    return out


def distributions(rows, path, *, title: str = '') -> Path:
    """Draw the per-factor distributions of ``rows`` (non-error rows) into ``path``."""
    plt = _plt()
    good = [r for r in rows if r['status'] != 'error']
    factors = _factors(good) or ['soil_label']
    ncol = min(3, len(factors))
    nrow = math.ceil(len(factors) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.4 * nrow), squeeze=False,
                             constrained_layout=True)
    for ax in axes.flat[len(factors):]:
        ax.set_visible(False)
    for ax, fac in zip(axes.flat, factors):
        if fac.startswith('soil_') and fac != 'soil_label':
            for ok, mark, col in ((True, 'o', 'tab:green'), (False, 'x', 'tab:red')):
                pts = [(r[fac], r['slip_mean']) for r in good if bool(r['success']) == ok
                       and _finite(r.get(fac)) and _finite(r.get('slip_mean'))]
                if pts:
                    x, y = zip(*pts)
                    ax.scatter(x, y, marker=mark, s=14, c=col,
                               label='success' if ok else 'failed')
            ax.set(xlabel=f'{fac[len("soil_"):]} (drawn)', ylabel='mean slip ratio')
            ax.legend(fontsize=7)
        else:
            levels = _ordered(r.get(fac) for r in good)
            data = [[r['slip_mean'] for r in good if r.get(fac) == lv
                     and _finite(r.get('slip_mean'))] for lv in levels]
            pos = np.arange(len(levels))
            keep = [i for i, d in enumerate(data) if d]
            if keep:
                ax.boxplot([data[i] for i in keep], positions=pos[keep], widths=0.6,
                           flierprops={'markersize': 3})
            rate = [np.mean([bool(r['success']) for r in good if r.get(fac) == lv])
                    for lv in levels]
            ax2 = ax.twinx()
            ax2.plot(pos, rate, 'o-', color='tab:green', ms=4)
            ax2.set_ylim(-0.05, 1.05)
            ax2.set_ylabel('success rate', color='tab:green')
            ax.set_xticks(pos, [f'{lv:g}' if isinstance(lv, float) else str(lv)
                                for lv in levels], fontsize=7,
                          rotation=45 if len(levels) > 6 else 0)
            ax.set(xlabel=_LABELS.get(fac, fac), ylabel='mean slip ratio')
        ax.grid(alpha=0.3)
    fig.suptitle(f'{title or "sweep"}: mean slip and success per factor ({len(good)} runs)',
                 fontsize=10)
    path = Path(path)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def draw_figures(rows, out_dir, *, title: str | None = None) -> list:
    """Both figures into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    title = title or out.name
    return [mobility_map(rows, out / 'mobility_map.png', title=title),
            distributions(rows, out / 'distributions.png', title=title)]
