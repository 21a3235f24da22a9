"""``terrasim run SCENARIO.yaml --out DIR``: a headless run into a rosbag2 bag.

``DIR`` becomes the bag (``DIR/metadata.yaml``, ``DIR/<name of DIR>_0.mcap``);
``DIR/summary.json`` and ``DIR/plots/*.png`` are written beside it.  Exit
codes: 0 done, 1 bad scenario or failed simulation (the bag up to the failure
is complete), 130 interrupted by Ctrl-C (SIGINT), 143 by SIGTERM (the bag and
summary.json are complete).  Samples stream to the bag: memory does not grow
with the duration.
"""
from __future__ import annotations

import sys

NAME = 'run'


def register(subparsers) -> None:
    p = subparsers.add_parser(
        NAME, help='run a scenario headless and record a rosbag2 bag',
        description='Run a scenario file headless: DIR becomes a rosbag2 MCAP bag of every '
                    'topic the simulator node publishes plus the inputs applied; '
                    'summary.json and PNG plots are written beside it.')
    p.add_argument('scenario', help='scenario YAML file, or the name of a shipped scenario '
                                    '(config/scenarios/<name>.yaml)')
    p.add_argument('--out', required=True, metavar='DIR',
                   help='bag directory to create (must not already hold a bag)')
    p.add_argument('--duration', type=float, metavar='S',
                   help='override the scenario duration (simulated s)')
    p.add_argument('--publish-rate', type=float, metavar='HZ',
                   help='override the recording rate (Hz, default from the scenario: 50)')
    p.add_argument('--no-plots', action='store_true', help='do not draw the PNG plots')
    bar = p.add_mutually_exclusive_group()
    bar.add_argument('--progress', dest='progress', action='store_const', const=True,
                     default='auto', help='always show the progress bar (default: only '
                                          'when stderr is a terminal)')
    bar.add_argument('--no-progress', dest='progress', action='store_const', const=False,
                     help='never show the progress bar')
    p.set_defaults(func=main)


def _positive(value, name):
    if value is not None and not value > 0:
        raise ValueError(f'--{name} must be > 0, got {value}')


def main(args) -> int:
    from terrasim_ros.core.engine import SimulationError
    from terrasim_ros.core.scenario import load_scenario
    from terrasim_ros.headless import run_scenario
    _positive(args.duration, 'duration')
    _positive(args.publish_rate, 'publish-rate')
    from terrasim_ros.run_control import Interrupts
    try:
        with Interrupts() as stop:      # from here on a signal ends the run cleanly
            scenario = load_scenario(args.scenario)
            if stop.flag.is_set():
                print(f'terrasim run: interrupted ({stop.signal_name}) before the run started; '
                      'nothing was written', file=sys.stderr)
                return stop.exit_code
            result = run_scenario(scenario, args.out, progress=args.progress,
                                  plots=not args.no_plots, publish_rate=args.publish_rate,
                                  duration=args.duration, keep_series=False, interrupts=stop)
    except SimulationError as exc:
        print(f'terrasim run: simulation failed: {exc}\n'
              f'terrasim run: the bag up to the failure is in {args.out}', file=sys.stderr)
        return 1
    s = result.summary
    pose = s['final_pose']['position']
    print(f'{scenario.name}: {s["duration"]:.3f} s simulated in {s["wall_time"]:.1f} s '
          f'(real-time factor {s["real_time_factor"] or 0:.1f}), distance {s["distance"]:.3f} m, '
          f'final position ({pose[0]:.3f}, {pose[1]:.3f}, {pose[2]:.3f}) m, '
          f'energy {s["energy_used"]:.1f} J')
    print(f'bag: {result.out_dir}')
    print(f'summary: {result.summary_path}')
    if result.plots:
        print(f'plots: {result.out_dir / "plots"} ({len(result.plots)} PNG)')
    if result.interrupted:
        print(f'terrasim run: interrupted ({s.get("signal") or "SIGINT"}); the bag and '
              f'summary are complete up to t = {s["duration"]:.3f} s', file=sys.stderr)
        return result.exit_code or 130
    return 0
