"""``terrasim identify DATA... --soil-init NAME --fit K_s,n0,... [--out soil.yaml]``.

Identifies the paper's wheel-soil parameters from steady wheel data (test-bed
CSV files and/or bags) by bounded least squares; prints the values, standard
errors, correlation matrix and which parameters the data cannot determine;
writes a soil file (``load_soil`` accepts it; provenance in ``sources``) and
``<out stem>_residuals.png``.  See docs/analysis.md.
"""
from __future__ import annotations

from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'identify', help='identify soil parameters (K_s, n0, n1, c, phi, k, ...) from '
                         'single-wheel test-bed CSV files or bags',
        description='Bounded least squares of the wheel-soil model (Ding et al. 2010, '
                    'Eq. 16-20) on steady wheel data.')
    p.add_argument('data', nargs='+', metavar='DATA',
                   help='test-bed CSV (header slip,sinkage,F_N,F_DP[,M_R,skid,F_S,W_bar]; SI) '
                        'or a bag directory')
    p.add_argument('--soil-init', required=True, metavar='NAME|PATH',
                   help='start soil; parameters not in --fit keep its values')
    p.add_argument('--fit', required=True, metavar='P1,P2,...',
                   help='parameters to fit: soil-file keys (K_s, n0, n1, cohesion, '
                        'friction_angle_deg, k, k_y, c_P1, c_P2, c_P3, c_M) or c, phi')
    p.add_argument('--out', metavar='SOIL.yaml', default=None,
                   help='soil file to write (default: identified_soil.yaml)')
    p.add_argument('--rover', metavar='NAME|PATH', default=None,
                   help='rover file giving the wheel (for CSV data; bags: the recording rover)')
    p.add_argument('--wheel', metavar='W', default=None, help='wheel of --rover (default: first)')
    p.add_argument('--radius', type=float, metavar='M', help='wheel radius (without --rover)')
    p.add_argument('--width', type=float, metavar='M', help='wheel width (without --rover)')
    p.add_argument('--lug-height', type=float, default=0.0, metavar='M',
                   help='lug height (without --rover; r_s = R_i = r + h/2)')
    p.add_argument('--map', metavar='TOPICS.yaml', default=None, help='topic map for bags')
    p.add_argument('--terrain', metavar='SPEC', default=None, help='terrain for bags')
    p.add_argument('--sigma-force', type=float, default=1.0, metavar='N',
                   help='force measurement noise (N, default 1)')
    p.add_argument('--sigma-moment', type=float, default=0.05, metavar='NM',
                   help='moment measurement noise (N m, default 0.05)')
    p.add_argument('--sigma-sinkage', type=float, default=0.0, metavar='M',
                   help='sinkage measurement noise (m; default 0: sinkage taken as exact); '
                        '> 0 fits the true sinkages too (errors in variables)')
    p.add_argument('--max-rel-se', type=float, default=0.05, metavar='X',
                   help='a parameter whose standard error (all named parameters free) '
                        'exceeds X of its value is not determined (default 0.05: the '
                        '+-2 SE interval within +-10 %%)')
    p.set_defaults(func=main)


def main(args) -> int:
    import numpy as np

    from terrasim_ros.analysis.identify import (IdentifyError, Points, WheelGeometry,
                                                identify, load_csv, points_from_bag,
                                                residual_plots, write_soil)
    from terrasim_ros.core.rover import load_rover
    from terrasim_ros.core.soil import load_soil
    soil0 = load_soil(args.soil_init)
    geometry = None
    if args.rover:
        geometry = WheelGeometry.from_rover(load_rover(args.rover), args.wheel)
    elif args.radius is not None or args.width is not None:
        if args.radius is None or args.width is None:
            raise IdentifyError('give both --radius and --width (or --rover)')
        geometry = WheelGeometry.from_dimensions(args.radius, args.width, args.lug_height)
    parts = []
    for d in args.data:
        path = Path(d)
        if path.is_dir() or path.suffix in ('.mcap', '.db3'):
            pts = points_from_bag(path, rover=args.rover, topic_map=args.map,
                                  terrain=args.terrain)
            if geometry is None:
                from terrasim_ros.analysis.analyze import resolve_rover
                from terrasim_ros.analysis.reader import open_bag
                from terrasim_ros.analysis.topicmap import default_map, load_map
                with open_bag(path) as bag:
                    tmap = load_map(args.map) if args.map else default_map(bag.topics)
                    geometry = WheelGeometry.from_rover(resolve_rover(bag, tmap, args.rover),
                                                        args.wheel)
        else:
            pts = load_csv(path)
        parts.append(pts)
    if geometry is None:
        raise IdentifyError('the wheel is not known: give --rover NAME [--wheel W] or '
                            '--radius/--width/--lug-height')
    points = Points.concat(parts)
    res = identify(points, geometry, soil0, args.fit.split(','), sigma_force=args.sigma_force,
                   sigma_moment=args.sigma_moment, sigma_sinkage=args.sigma_sinkage,
                   max_rel_se=args.max_rel_se)
    print(f'{len(points)} points from {len(args.data)} file(s); start soil {soil0.name}')
    print(f'{"parameter":>20} {"start":>12} {"identified":>12} {"std error":>10} '
          f'{"rel se":>8} {"written":>12}')
    for n in res.fitted + res.undetermined:
        se = res.se[n]
        ident = format(res.values[n], '12.5g') if n in res.fitted else f'{"undetermined":>12}'
        written = res.written.get(n, res.initial[n])
        print(f'{n:>20} {res.initial[n]:12.5g} {ident} '
              f'{"-" if se is None else format(se, ".3g"):>10} {res.rel_se[n]:8.3g} '
              f'{written:12.5g}')
    if len(res.names) > 1:
        print('correlation, every named parameter free (' + ', '.join(res.names) + '):')
        print(np.array2string(res.corr_all, precision=2, suppress_small=True))
    for note in res.notes:
        print('note: ' + note)
    if not res.undetermined:
        print('every fitted parameter is determined by the data')
    print('RMS residuals: ' + ', '.join(f'{q} {v:.3g}' for q, v in res.rms.items()
                                        if v is not None))
    out = Path(args.out or 'identified_soil.yaml')
    write_soil(res, out, data_desc=', '.join(args.data))
    png = residual_plots(res, out.with_name(out.stem + '_residuals.png'))
    print(f'soil: {out}')
    print(f'residual plots: {png}')
    return 0
