"""``terrasim wheel``: steady-state single-wheel curves over a slip sweep.

For each slip ratio the sinkage that carries the load is solved
(:func:`terrasim_ros.core.terramechanics.steady_state_sinkage`), then the
drawbar pull F_DP, resistance moment M_R and the side force F_S at a few skid
angles are evaluated there (the wheel carries the mean load, so the
mean-normal-force corrections of Eq. 16 vanish).  ``--plot FILE.png`` draws
the curves with matplotlib (Agg backend, no display needed).

Wheel geometry comes from the rover's first wheel (``--rover``) and/or from
``--radius``, ``--width``, ``--lug-height``, ``--shearing-radius``,
``--deformation-radius`` (explicit options win).  Without a rover, r_s and R_i
default to ``r + h/2``.  The load defaults to the rover's weight per wheel.
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from terrasim_ros.cli import plain_text
from terrasim_ros.core.soil import load_soil
from terrasim_ros.core.terramechanics import (
    DEFAULT_MAX_ENTRY_ANGLE, STANDARD_GRAVITY, steady_state_sinkage, wheel_soil_forces)

def _engine_gravity():
    from terrasim_ros.core.dynamics import GRAVITY
    return GRAVITY


#: |g| of the simulator engine (m/s^2), the default of --gravity: curves
#: comparable with simulated runs.
ENGINE_GRAVITY = float(np.linalg.norm(_engine_gravity()))

DEFAULT_SLIPS = tuple(round(0.05 * i, 2) for i in range(19))      # 0 .. 0.9
DEFAULT_SKIDS_DEG = (0.0, 5.0, 10.0, 20.0)


def _float_list(text):
    try:
        values = [float(item) for item in text.split(',') if item.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f'expected comma-separated numbers, got {text!r}') from exc
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f'expected finite comma-separated numbers, got {text!r}')
    return values


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'wheel', help='steady-state single-wheel terramechanics curves over a slip sweep',
        description=plain_text(__doc__), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--soil', default='toyoura_flat', help='soil name or YAML path (default toyoura_flat)')
    p.add_argument('--rover', help='rover name or YAML path: its first wheel gives the geometry')
    p.add_argument('--load', type=float,
                   help='vertical load on the wheel [N] (default: rover weight / wheels)')
    p.add_argument('--radius', type=float, help='rim radius r [m]')
    p.add_argument('--width', type=float, help='wheel width b [m]')
    p.add_argument('--lug-height', type=float, help='lug height h [m]')
    p.add_argument('--shearing-radius', type=float, help='shearing radius r_s [m] (default r + h/2)')
    p.add_argument('--deformation-radius', type=float, help='deformation radius R_i [m] (default r + h/2)')
    p.add_argument('--slips', type=_float_list, default=list(DEFAULT_SLIPS),
                   help='comma-separated slip ratios (default 0,0.05,...,0.9)')
    p.add_argument('--skids', type=_float_list, default=list(DEFAULT_SKIDS_DEG),
                   help='comma-separated skid angles [deg] for F_S (default 0,5,10,20)')
    p.add_argument('--gravity', type=float, default=ENGINE_GRAVITY,
                   help=f'gravity [m/s^2] for the default load and bulldozing (default '
                        f'{ENGINE_GRAVITY:g}, as in the simulator)')
    p.add_argument('--plot', metavar='FILE.png', help='also draw the curves into this image')
    p.set_defaults(func=run)


def wheel_geometry(args):
    """Return (geometry dict, label) from the rover and/or the explicit options."""
    geom = {}
    label = 'explicit options'
    mass_per_wheel = None
    if args.rover:
        try:
            from terrasim_ros.core.rover import load_rover
        except ImportError as exc:
            raise ValueError(f'--rover needs terrasim_ros.core.rover ({exc}); '
                             'give --radius/--width/--lug-height instead') from exc
        model = load_rover(args.rover)
        if not model.wheels:
            raise ValueError(f'rover {args.rover!r} has no wheels')
        w = model.wheels[0]
        geom = dict(radius=w.radius, width=w.width, lug_height=w.lug_height,
                    shearing_radius=w.shearing_radius, deformation_radius=w.deformation_radius)
        label = f'rover {model.name}, wheel {w.name}'
        mass_per_wheel = model.total_mass / len(model.wheels)
    for key in ('radius', 'width', 'lug_height', 'shearing_radius', 'deformation_radius'):
        value = getattr(args, key)
        if value is not None:
            geom[key] = value
    for key in ('radius', 'width'):
        if key not in geom:
            raise ValueError(f'--{key.replace("_", "-")} is required without --rover')
    geom.setdefault('lug_height', 0.0)
    geom.setdefault('shearing_radius', geom['radius'] + 0.5 * geom['lug_height'])
    geom.setdefault('deformation_radius', geom['radius'] + 0.5 * geom['lug_height'])
    for key, value in geom.items():
        if not math.isfinite(value) or value < 0 or (value == 0 and key != 'lug_height'):
            raise ValueError(f'wheel {key.replace("_", " ")} must be a finite positive length, got {value}')
    return geom, label, mass_per_wheel


def steady_curves(*, soil, geom, load, slips, skids_deg, gravity=STANDARD_GRAVITY):
    """Steady-state curves.  Returns a dict of arrays over ``slips`` (NaN where the load
    exceeds the wheel's capacity at the sinkage clamp): sinkage, theta1, drawbar_pull,
    resistance_moment, side (len(skids), len(slips))."""
    slips = np.asarray(slips, dtype=float)
    n = slips.size
    z = np.full(n, np.nan)
    for i, s in enumerate(slips):
        try:
            z[i] = steady_state_sinkage(load=load, slip=float(s), soil=soil, **geom)
        except ValueError:
            pass
    ok = np.isfinite(z)
    out = dict(slip=slips, sinkage=z, theta1=np.full(n, np.nan), drawbar_pull=np.full(n, np.nan),
               resistance_moment=np.full(n, np.nan), normal=np.full(n, np.nan),
               side=np.full((len(skids_deg), n), np.nan), skids_deg=np.asarray(skids_deg, float))
    if ok.any():
        for j, beta in enumerate(skids_deg):
            f = wheel_soil_forces(sinkage=z[ok], slip=slips[ok], skid=np.full(ok.sum(), math.radians(beta)),
                                  soil=soil, mean_normal_force=load, gravity=gravity, **geom)
            out['side'][j, ok] = f.side
            if j == 0:
                out['theta1'][ok] = f.theta1
                out['drawbar_pull'][ok] = f.drawbar_pull
                out['resistance_moment'][ok] = f.resistance_moment
                out['normal'][ok] = f.normal
    return out


def format_table(curves, *, soil, geom, label, load) -> str:
    lines = [f'soil {soil.name} ({soil.source}); {label}',
             f'wheel r = {geom["radius"]:g} m, b = {geom["width"]:g} m, h = {geom["lug_height"]:g} m, '
             f'r_s = {geom["shearing_radius"]:g} m, R_i = {geom["deformation_radius"]:g} m; '
             f'load W = {load:.6g} N',
             'steady state: sinkage solved so that F_N = W at each slip; F_S < 0 opposes a skid '
             'toward +y (beta > 0)']
    head = f'{"slip":>6} {"z [mm]":>9} {"theta1[deg]":>11} {"F_DP [N]":>10} {"F_DP/W":>8} {"M_R [Nm]":>9}'
    head += ''.join(f' {"F_S@" + format(b, "g") + "deg":>12}' for b in curves['skids_deg'])
    lines.append(head)
    for i, s in enumerate(curves['slip']):
        z = curves['sinkage'][i]
        if not np.isfinite(z):
            lines.append(f'{s:6.3f}   load exceeds the capacity at the sinkage clamp '
                         f'(theta1 = {math.degrees(DEFAULT_MAX_ENTRY_ANGLE):g} deg)')
            continue
        row = (f'{s:6.3f} {1e3 * z:9.3f} {math.degrees(curves["theta1"][i]):11.3f} '
               f'{curves["drawbar_pull"][i]:10.4f} {curves["drawbar_pull"][i] / load:8.4f} '
               f'{curves["resistance_moment"][i]:9.4f}')
        row += ''.join(f' {curves["side"][j, i]:12.4f}' for j in range(len(curves['skids_deg'])))
        lines.append(row)
    return '\n'.join(lines)


def plot_curves(curves, path, *, title):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    s = curves['slip']
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    axes[0, 0].plot(s, 1e3 * curves['sinkage'], 'o-')
    axes[0, 0].set_ylabel('sinkage z [mm]')
    axes[0, 1].plot(s, curves['drawbar_pull'], 'o-')
    axes[0, 1].set_ylabel('drawbar pull F_DP [N]')
    axes[1, 0].plot(s, curves['resistance_moment'], 'o-')
    axes[1, 0].set_ylabel('resistance moment M_R [N m]')
    for j, beta in enumerate(curves['skids_deg']):
        axes[1, 1].plot(s, curves['side'][j], 'o-', label=f'beta = {beta:g} deg')
    axes[1, 1].set_ylabel('side force F_S [N]')
    axes[1, 1].legend(fontsize='small')
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel('slip ratio s')
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(args) -> int:
    soil = load_soil(args.soil)
    geom, label, mass_per_wheel = wheel_geometry(args)
    if not (math.isfinite(args.gravity) and args.gravity > 0):
        raise ValueError(f'--gravity must be a finite positive acceleration, got {args.gravity}')
    load = args.load
    if load is None:
        if mass_per_wheel is None:
            raise ValueError('--load is required without --rover')
        load = mass_per_wheel * args.gravity
    if not (math.isfinite(load) and load > 0):
        raise ValueError(f'--load must be a finite positive force, got {load}')
    if any(not -1.0 <= s <= 1.0 for s in args.slips):
        raise ValueError('--slips must lie in [-1, 1]')
    if any(not -90.0 <= b <= 90.0 for b in args.skids):
        raise ValueError('--skids must lie in [-90, 90] degrees')
    curves = steady_curves(soil=soil, geom=geom, load=load, slips=args.slips, skids_deg=args.skids,
                           gravity=args.gravity)
    print(format_table(curves, soil=soil, geom=geom, label=label, load=load))
    if args.plot:
        plot_curves(curves, args.plot, title=f'{soil.name}, {label}, W = {load:.4g} N')
        print(f'plot written to {args.plot}')
    if not np.isfinite(curves['sinkage']).any():
        print('terrasim wheel: the load exceeds the wheel capacity at every slip', file=sys.stderr)
        return 1
    return 0
