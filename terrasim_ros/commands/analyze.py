"""``terrasim analyze BAG... [--out DIR] [--map topics.yaml]``: offline bag analysis.

Per bag: slip (instantaneous, from wheel rates and the body velocity at each
wheel with r_s), skid, sinkage, drawbar pull and resistance moment (where
wrenches exist), energy and cost of transport, terrain-relative tilt,
immobilised intervals, command tracking.  Writes ``DIR/report.html``
(self-contained), ``DIR/<bag>/samples.{csv,parquet}``,
``DIR/summary.{csv,parquet}``, ``DIR/immobilised.csv``, ``DIR/metrics.json``.
See docs/analysis.md.  Exit codes: 0 done, 1 bad input (message names it).
"""
from __future__ import annotations

import warnings


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'analyze', help='analyse rosbag2 bags offline: slip, sinkage, forces, energy, '
                        'immobilised intervals; HTML report and CSV/Parquet tables',
        description='Analyse rosbag2 bags (MCAP or sqlite3) of this simulator or of another '
                    'rover (with a topic/joint map). Several bags are overlaid in one report.')
    p.add_argument('bags', nargs='+', metavar='BAG', help='bag directories (or .mcap files)')
    p.add_argument('--out', metavar='DIR', default='analysis',
                   help='output directory (default: ./analysis)')
    p.add_argument('--map', metavar='TOPICS.yaml', default=None,
                   help='topic/joint map for a bag not written by terrasim (docs/analysis.md)')
    p.add_argument('--rover', metavar='NAME|PATH', default=None,
                   help='rover file (default: the map, summary.json or robot_description)')
    p.add_argument('--terrain', metavar='SPEC', default=None,
                   help="terrain for the contact frames: a DEM file, 'flat', 'slope:<deg>', "
                        "'random:<seed>' (default: the map, summary.json or the bag's "
                        "terrain marker; none = chassis plane)")
    p.add_argument('--no-report', action='store_true', help='tables and metrics only')
    bar = p.add_mutually_exclusive_group()
    bar.add_argument('--progress', dest='progress', action='store_const', const=True,
                     default='auto', help='always show the progress bar')
    bar.add_argument('--no-progress', dest='progress', action='store_const', const=False,
                     help='never show the progress bar')
    p.set_defaults(func=main)


def main(args) -> int:
    from terrasim_ros.analysis.analyze import analyze
    from terrasim_ros.analysis.reader import BagDamageWarning

    def show(message, category, filename, lineno, file=None, line=None):
        import sys
        print(f'terrasim analyze: warning: {message}', file=sys.stderr)
    with warnings.catch_warnings():
        warnings.simplefilter('always', BagDamageWarning)
        old = warnings.showwarning
        warnings.showwarning = show
        try:
            results = analyze(args.bags, args.out, topic_map=args.map, rover=args.rover,
                              terrain=args.terrain, progress=args.progress,
                              report=not args.no_report)
        finally:
            warnings.showwarning = old
    for r in results:
        m = r.metrics
        slips = ', '.join(f'{w} {v["slip_mean"]:.3f}' for w, v in m['wheels'].items()
                          if v['slip_mean'] is not None)
        print(f'{r.name}: {m["samples"]} samples, {m["duration"]:.2f} s, '
              f'{m["distance"]:.3f} m, energy {m["energy"]:.1f} J, '
              f'immobilised {m["immobilised_time"]:.1f} s; mean slip {slips}')
    print(f'report: {args.out}/report.html' if not args.no_report else f'tables: {args.out}')
    return 0
