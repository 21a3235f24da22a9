"""``terrasim replay BAG --terrain SPEC --soil NAME [--rover NAME] [--out DIR]``.

Re-simulates the bag's recorded command stream from its initial pose with
the engine and compares with the recorded trajectory (position and heading
error over time and distance, slip error per wheel): ``DIR/replay.png``,
``replay.json``, ``replay.csv`` and the simulated run as a bag ``DIR/sim_bag``.
"""
from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'replay', help='re-simulate a bag\'s commands and compare with what was recorded',
        description='Sim-to-real check: replay the command stream of a bag (this simulator\'s '
                    'or another rover\'s, with --map) through the engine.')
    p.add_argument('bag', metavar='BAG')
    p.add_argument('--terrain', required=True, metavar='SPEC',
                   help="DEM file, 'flat', 'slope:<deg>' or 'random:<seed>'")
    p.add_argument('--soil', required=True, metavar='NAME|PATH', help='soil file')
    p.add_argument('--rover', metavar='NAME|PATH', default=None,
                   help='rover file (default: as terrasim analyze finds it)')
    p.add_argument('--map', metavar='TOPICS.yaml', default=None, help='topic/joint map')
    p.add_argument('--out', metavar='DIR', default='replay', help='output directory')
    p.add_argument('--dt', type=float, default=None, metavar='S', help='physics step')
    p.add_argument('--no-bag', action='store_true', help='do not write the simulated bag')
    p.set_defaults(func=main)


def main(args) -> int:
    from terrasim_ros.analysis.replay import replay_bag
    res = replay_bag(args.bag, terrain=args.terrain, soil=args.soil, rover=args.rover,
                     topic_map=args.map, out_dir=args.out, dt=args.dt,
                     write_bag=not args.no_bag)
    m = res.metrics
    print(f'{m["samples"]}/{m["samples_recorded"]} samples replayed over '
          f'{m["duration"]:.2f} s, {m["distance_recorded"]:.3f} m recorded')
    if m['samples']:
        print(f'position error: final {m["final_position_error"]:.4f} m, max '
              f'{m["max_position_error"]:.4f} m, RMS {m["rms_position_error"]:.4f} m; heading '
              f'error final {m["final_heading_error"]:.4f} rad')
        print('slip RMS error: ' + ', '.join(f'{w} {v:.4f}'
                                              for w, v in m['slip_rms_error'].items()))
    for k, v in res.files.items():
        print(f'{k}: {v}')
    if res.error:
        print(f'terrasim replay: simulation stopped early: {res.error}')
        return 1
    return 0
