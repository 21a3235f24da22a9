"""``terrasim demo --out DIR``: the simulator node driven by a scripted teleop user, recorded.

Runs, as separate processes with this process's environment (``make demo``
sets local-only DDS):

1. the simulator node (``python -m terrasim_ros.node``) on El-Dorado II over
   the default random rough terrain, recording to ``DIR/bags/``;
2. the scripted driver (``python -m terrasim_ros.teleop_script``, on
   simulation time: it starts with the node's ``/clock``): forward, forward
   while turning, stop, about 30 simulated seconds;

then stops the node with SIGINT (which completes the bag), draws the plots
from the bag into ``DIR/plots/`` and prints where the bag and plots are.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

#: Simulated seconds of the script (forward 12 + turn 10 + stop 8).
SCRIPT_SECONDS = 30.0


def register(subparsers):
    """Add the ``demo`` subcommand."""
    p = subparsers.add_parser(
        'demo', help='run the simulator node with a scripted driver, record a bag, plot it',
        description='Run the simulator node (El-Dorado II on the default random rough '
                    'terrain, recording a bag) and a scripted teleop driver (forward, turn, '
                    'stop: about 30 simulated seconds) as separate processes, stop the node '
                    'with SIGINT (which completes the bag), then draw the plots from the bag '
                    'into OUT/plots/.'
                    ' `terrasim demo predictive`: the predictive display through a delayed link.')
    p.add_argument('which', nargs='?', choices=('simulator', 'predictive'), default='simulator',
                   help="'predictive': the predictive display through a delayed link "
                        '(terrasim_ros/commands/demo_predictive.py)')
    p.add_argument('--out', default='out/demo', help='output directory (default: out/demo)')
    p.add_argument('--terrain', default='random:0',
                   help="terrain spec (default: random:0, the default random rough terrain)")
    p.add_argument('--real-time-factor', type=float, default=1.0,
                   help='real-time factor of the simulator (default 1; 0 = as fast as possible)')
    from terrasim_ros.commands import demo_predictive
    demo_predictive.add_arguments(p)
    p.set_defaults(func=run)


def _env():
    env = dict(os.environ)
    # Never let DDS traffic leave the machine, even when not started from make.
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


def _stop(proc, name, timeout=20.0):
    """SIGINT, then SIGTERM, then SIGKILL; return the exit code."""
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if proc.poll() is not None:
            break
        proc.send_signal(sig)
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            print(f'terrasim demo: {name} did not stop on {sig.name}', file=sys.stderr)
    return proc.returncode


def run(args) -> int:
    """Run the demo; return 0 when the bag and plots were written."""
    if getattr(args, 'which', 'simulator') == 'predictive':
        from terrasim_ros.commands import demo_predictive
        return demo_predictive.run(args)
    out = Path(args.out).expanduser().resolve()
    bags = out / 'bags'
    plots_dir = out / 'plots'
    bags.mkdir(parents=True, exist_ok=True)
    before = {p for p in bags.iterdir() if p.is_dir()}
    env = _env()
    node_cmd = [sys.executable, '-m', 'terrasim_ros.node', '--ros-args',
                '-p', 'rover:=el_dorado_ii', '-p', f'terrain:={args.terrain}',
                '-p', 'record:=true', '-p', f'record_dir:={bags}',
                '-p', f'real_time_factor:={float(args.real_time_factor)}']
    print('terrasim demo: starting the simulator: ' + ' '.join(node_cmd[1:]), flush=True)
    node = subprocess.Popen(node_cmd, env=env)
    driver = None
    try:
        driver_cmd = [sys.executable, '-m', 'terrasim_ros.teleop_script']
        print('terrasim demo: starting the scripted driver: ' + ' '.join(driver_cmd[1:]),
              flush=True)
        driver = subprocess.Popen(driver_cmd, env=env)
        rtf = float(args.real_time_factor)
        budget = 90.0 + (SCRIPT_SECONDS / rtf if rtf > 0 else 60.0)
        deadline = time.monotonic() + budget
        while driver.poll() is None:
            if node.poll() is not None:
                print(f'terrasim demo: the simulator exited early (code {node.returncode})',
                      file=sys.stderr)
                return 1
            if time.monotonic() > deadline:
                print(f'terrasim demo: the driver did not finish within {budget:.0f} s',
                      file=sys.stderr)
                return 1
            time.sleep(0.2)
        if driver.returncode != 0:
            print(f'terrasim demo: the driver failed (code {driver.returncode})', file=sys.stderr)
            return 1
    finally:
        if driver is not None:
            _stop(driver, 'the driver')
        code = _stop(node, 'the simulator')
    if code not in (0, -signal.SIGINT, 130):
        print(f'terrasim demo: the simulator exited with code {code}', file=sys.stderr)
    new = sorted((p for p in bags.iterdir() if p.is_dir() and p not in before),
                 key=lambda p: p.stat().st_mtime)
    if not new:
        print(f'terrasim demo: no bag was written under {bags}', file=sys.stderr)
        return 1
    bag = new[-1]
    print(f'terrasim demo: bag: {bag}', flush=True)
    files = _plot(bag, plots_dir, title=f'terrasim demo: El-Dorado II on {args.terrain}')
    for f in files:
        print(f'terrasim demo: plot: {f}')
    # The bag holds the simulator's own /clock: no --clock for ros2 bag play.
    print(f'terrasim demo: done. Replay with: ros2 bag play {bag}  (it holds /clock: run '
          f'other nodes with use_sim_time:=true; or open it in Foxglove / PlotJuggler)')
    return 0


def _plot(bag: Path, plots_dir: Path, *, title: str) -> list:
    """Draw the bag's plots with terrasim_ros.plots; return the written files."""
    from terrasim_ros import plots
    result = plots.plot_bag(bag, plots_dir, title=title)
    return [Path(p) for p in result.values()]
