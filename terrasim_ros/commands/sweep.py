"""``terrasim sweep SPEC.yaml --out DIR [--scheduler ADDRESS | --workers N] [--resume]``.

Runs a mobility sweep (:mod:`terrasim_ros.sweep`) on dask.distributed: a
local cluster by default, or the cluster at ``--scheduler``.  Exit codes: 0
done, 1 bad spec / DIR, 130 interrupted (``--resume`` completes it).
``terrasim sweep --figures DIR`` redraws the figures of a finished sweep.
"""
from __future__ import annotations

import sys

NAME = 'sweep'


def register(subparsers) -> None:
    p = subparsers.add_parser(
        NAME, help='run a mobility sweep (many headless runs) on Dask',
        description='Run every combination of the factors of a sweep file as a headless '
                    'run on dask.distributed (a local cluster unless --scheduler), one '
                    'metrics row per run, into DIR/sweep.parquet with the figures '
                    'DIR/mobility_map.png and DIR/distributions.png.')
    p.add_argument('spec', metavar='SPEC.yaml', nargs='?',
                   help='sweep file (or a shipped name in config/sweeps)')
    p.add_argument('--out', metavar='DIR', help='output directory')
    where = p.add_mutually_exclusive_group()
    where.add_argument('--scheduler', metavar='ADDRESS',
                       help='address of a running Dask scheduler, e.g. tcp://host:8786')
    where.add_argument('--workers', type=int, metavar='N',
                       help='worker processes of the local cluster (default: the CPUs)')
    p.add_argument('--resume', action='store_true',
                   help='skip the runs already in DIR and complete the table')
    p.add_argument('--chunk-size', type=int, metavar='K',
                   help='runs per Dask task (default: about 4 tasks per worker, at most 8)')
    p.add_argument('--dashboard', default='127.0.0.1:8787', metavar='HOST:PORT',
                   help='local cluster dashboard address (default 127.0.0.1:8787; another '
                        'port is taken if that one is busy)')
    p.add_argument('--no-dashboard', dest='dashboard', action='store_const', const=None,
                   help='no dashboard for the local cluster')
    p.add_argument('--no-progress', dest='progress', action='store_const', const=False,
                   default='auto', help='never show the progress bar')
    p.add_argument('--figures', metavar='DIR', dest='figures_dir',
                   help='only redraw the figures of the finished sweep in DIR')
    p.set_defaults(func=main)


def main(args) -> int:
    if args.figures_dir:
        from terrasim_ros.sweep.figures import draw_figures
        from terrasim_ros.sweep.table import read_table
        from pathlib import Path
        rows, meta = read_table(args.figures_dir)
        title = Path(meta.get('spec_source', args.figures_dir)).stem
        for path in draw_figures(rows, args.figures_dir, title=title):
            print(f'figure: {path}')
        return 0
    if not args.spec or not args.out:
        raise ValueError('give SPEC.yaml and --out DIR (or --figures DIR)')
    if args.workers is not None and args.workers < 1:
        raise ValueError(f'--workers must be >= 1, got {args.workers}')
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ValueError(f'--chunk-size must be >= 1, got {args.chunk_size}')
    from terrasim_ros.sweep.execute import SweepInterrupted, run_sweep
    from terrasim_ros.sweep.spec import load_sweep
    spec = load_sweep(args.spec)
    try:
        run_sweep(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                  resume=args.resume, chunk_size=args.chunk_size, progress=args.progress,
                  dashboard=args.dashboard, echo=lambda s: print(s, flush=True))
    except SweepInterrupted as exc:
        print(f'terrasim sweep: {exc}; run again with --resume to complete it',
              file=sys.stderr, flush=True)
        return 130
    return 0
