"""The ``terrasim`` command line: one subcommand per module under commands/.

Each module in ``terrasim_ros.commands`` listed in ``COMMANDS`` defines
``register(subparsers)`` which adds its subparser and sets ``func`` (called
with the parsed arguments, returning an exit code).
"""
from __future__ import annotations

import argparse
import importlib
import re
import sys

COMMANDS = ('rovers', 'wheel', 'run', 'experiment', 'plot', 'demo', 'analyze', 'identify',
            'replay', 'sweep')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='terrasim',
        description='Terramechanics-based rover simulator: command-line tools.')
    from terrasim_ros import __version__
    parser.add_argument('--version', action='version', version=f'terrasim {__version__}')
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


def plain_text(doc: str) -> str:
    """A docstring as terminal help: Sphinx roles and double backquotes removed.

    ``:func:`pkg.mod.f``` -> ``pkg.mod.f``, ````x```` -> ``x``, ``:class:`~a.B``` -> ``B``.
    """
    text = re.sub(r':[a-z]+:`~[\w.]*?\.?(\w+)`', r'\1', doc)
    text = re.sub(r':[a-z]+:`([^`]+)`', r'\1', text)
    return text.replace('``', '')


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
