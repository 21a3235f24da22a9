"""Self-contained HTML report of analysed bags (figures embedded as PNG data URIs).

:func:`write_report(results, path)` draws, overlaying every bag (one colour
per bag, one line style per wheel): path (x, y), speed and commanded speed,
per-wheel slip, skid angle, sinkage, drawbar pull, normal force, resistance
moment, terrain-relative tilt, energy; shades immobilised intervals; and
tabulates the metrics.  Figures whose data no bag recorded are left out.
"""
from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

__all__ = ['write_report', 'figures']

_STYLES = ('-', '--', ':', '-.', (0, (5, 1)), (0, (3, 1, 1, 1)))


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=90, bbox_inches='tight')
    import matplotlib.pyplot as plt
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode('ascii')


def _has(results, prefix):
    return any(np.isfinite(r.series.get(f'{prefix}_{w}', np.empty(0))).any()
               for r in results for w in r.wheel_names)


def figures(results) -> list:
    """[(title, base64 PNG)] of the report's figures."""
    import matplotlib
    matplotlib.use('Agg', force=False)
    import matplotlib.pyplot as plt
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    out = []

    fig, ax = plt.subplots(figsize=(6, 5))
    for i, r in enumerate(results):
        s = r.series
        ax.plot(s['x'], s['y'], color=colors[i % len(colors)], label=r.name)
        st = s['stuck'] > 0
        if st.any():
            ax.plot(s['x'][st], s['y'][st], 'x', color='k', ms=4)
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.legend(fontsize=8)
    ax.set_title('Path (x: immobilised)')
    out.append(('Path', _png(fig)))

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for i, r in enumerate(results):
        s = r.series
        c = colors[i % len(colors)]
        ax.plot(s['t'], s['vx'], color=c, label=f'{r.name} v_x')
        if np.isfinite(s['cmd_vx']).any():
            ax.plot(s['t'], s['cmd_vx'], color=c, ls='--', label=f'{r.name} command')
        _shade(ax, r)
    ax.set_xlabel('t (s)')
    ax.set_ylabel('m/s')
    ax.legend(fontsize=7)
    ax.set_title('Forward speed (base frame) and command')
    out.append(('Speed and command tracking', _png(fig)))

    panels = [('slip', 'Slip ratio (instantaneous, r_s)', 'slip (-)'),
              ('skid', 'Skid angle', 'rad'), ('sinkage', 'Sinkage (recorded)', 'm'),
              ('fdp', 'Drawbar pull F_DP', 'N'), ('fn', 'Normal force F_N', 'N'),
              ('mr', 'Resistance moment M_R', 'N m')]
    for prefix, title, unit in panels:
        if not _has(results, prefix):
            continue
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for i, r in enumerate(results):
            s = r.series
            for k, w in enumerate(r.wheel_names):
                ax.plot(s['t'], s[f'{prefix}_{w}'], color=colors[i % len(colors)],
                        ls=_STYLES[k % len(_STYLES)], lw=1,
                        label=f'{r.name} {w}' if len(results) > 1 else w)
            _shade(ax, r)
        ax.set_xlabel('t (s)')
        ax.set_ylabel(unit)
        ax.legend(fontsize=7, ncol=2)
        ax.set_title(title)
        out.append((title, _png(fig)))

    fig, axs = plt.subplots(1, 2, figsize=(10, 3.5))
    for i, r in enumerate(results):
        s = r.series
        c = colors[i % len(colors)]
        axs[0].plot(s['t'], np.degrees(s['tilt']), color=c, label=r.name)
        axs[1].plot(s['distance'], s['energy'], color=c, label=r.name)
    axs[0].set_xlabel('t (s)')
    axs[0].set_ylabel('deg')
    axs[0].set_title('Tilt relative to the terrain')
    axs[1].set_xlabel('distance (m)')
    axs[1].set_ylabel('J')
    axs[1].set_title('Wheel energy')
    axs[0].legend(fontsize=8)
    out.append(('Tilt and energy', _png(fig)))
    return out


def _shade(ax, r):
    for iv in r.metrics.get('immobilised', []):
        ax.axvspan(iv['start'], iv['end'], color='0.85', zorder=0)


def _fmt(v):
    if v is None:
        return '–'
    if isinstance(v, float):
        return f'{v:.4g}'
    return html.escape(str(v))


def write_report(results, path) -> Path:
    """Write the report HTML to ``path``; returns the path."""
    path = Path(path)
    e = html.escape
    parts = ['<!DOCTYPE html><html><head><meta charset="utf-8">',
             '<title>terrasim analyze</title><style>body{font-family:sans-serif;margin:2em;'
             'max-width:70em}table{border-collapse:collapse;font-size:90%}td,th{border:1px '
             'solid #ccc;padding:2px 6px;text-align:right}th{background:#eee}'
             'img{max-width:100%}</style></head><body>',
             '<h1>Offline bag analysis</h1>',
             '<p>Slip is the instantaneous slip ratio from wheel rates and the body velocity '
             'at each wheel with the shearing radius r_s (docs/analysis.md); sinkage and forces '
             'are as recorded.</p>']
    parts.append('<h2>Bags</h2><table><tr><th>bag</th><th>rover</th><th>terrain</th>'
                 '<th>samples</th><th>duration (s)</th><th>distance (m)</th><th>energy (J)</th>'
                 '<th>cost of transport</th><th>tilt peak (deg)</th><th>immobilised (s)</th>'
                 '<th>v_x cmd RMS err (m/s)</th><th>w_z cmd RMS err (rad/s)</th><th>damage</th>'
                 '</tr>')
    for r in results:
        m = r.metrics
        tilt = None if m['tilt_peak'] is None else float(np.degrees(m['tilt_peak']))
        parts.append('<tr>' + ''.join(f'<td>{_fmt(v)}</td>' for v in (
            r.name, m['rover'], m['terrain'], m['samples'], m['duration'], m['distance'],
            m['energy'], m['cost_of_transport'], tilt, m['immobilised_time'],
            m['cmd_vx_rms_error'], m['cmd_wz_rms_error'], m['damaged'])) + '</tr>')
    parts.append('</table>')
    keys = ['slip_mean', 'slip_peak', 'skid_mean_abs', 'sinkage_mean', 'sinkage_peak',
            'normal_mean', 'drawbar_pull_mean', 'resistance_moment_mean',
            'slip_minus_published_max', 'wheel_speed_rms_error']
    parts.append('<h2>Wheels</h2><table><tr><th>bag</th><th>wheel</th>' +
                 ''.join(f'<th>{e(k)}</th>' for k in keys) + '</tr>')
    for r in results:
        for w, wm in r.metrics['wheels'].items():
            parts.append(f'<tr><td>{e(r.name)}</td><td>{e(w)}</td>' +
                         ''.join(f'<td>{_fmt(wm.get(k))}</td>' for k in keys) + '</tr>')
    parts.append('</table>')
    ivs = [(r.name, iv) for r in results for iv in r.metrics['immobilised']]
    parts.append('<h2>Immobilised intervals</h2>')
    if ivs:
        parts.append('<table><tr><th>bag</th><th>start (s)</th><th>end (s)</th>'
                     '<th>duration (s)</th><th>mean slip</th></tr>')
        for name, iv in ivs:
            parts.append('<tr>' + ''.join(f'<td>{_fmt(v)}</td>' for v in (
                name, iv['start'], iv['end'], iv['duration'], iv['mean_slip'])) + '</tr>')
        parts.append('</table>')
    else:
        parts.append('<p>None (driven wheels with the body below 10 % of their surface '
                     'speed for 1 s or more).</p>')
    parts.append('<h2>Figures</h2>')
    for title, png in figures(results):
        parts.append(f'<h3>{e(title)}</h3><img alt="{e(title)}" '
                     f'src="data:image/png;base64,{png}">')
    parts.append('</body></html>')
    path.write_text('\n'.join(parts), encoding='utf-8')
    return path
