"""The ``terrasim`` command line: one subcommand per module under commands/.

Each module in ``terrasim_ros.commands`` listed in ``COMMANDS`` defines
``register(subparsers)`` which adds its subparser and sets ``func`` (called
with the parsed arguments, returning an exit code).
"""
from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = ('rovers', 'wheel', 'run', 'experiment', 'plot', 'demo')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='terrasim',
        description='Terramechanics-based rover simulator: command-line tools.')
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND')
    for name in COMMANDS:
        try:
            module = importlib.import_module(f'terrasim_ros.commands.{name}')
        except ModuleNotFoundError as exc:
            if exc.name == f'terrasim_ros.commands.{name}':
                continue  # not written yet
            raise
        module.register(subparsers)
    return parser


def main(argv=None) -> int:
    try:
        parser = build_parser()         # imports every subcommand (numpy, ROS messages...)
    except KeyboardInterrupt:           # Ctrl-C before anything started: nothing to finish
        return 130
    args = parser.parse_args(argv)
    if not getattr(args, 'func', None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (ValueError, FileNotFoundError) as exc:
        print(f'terrasim {args.command}: error: {exc}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
