"""The ``lateral-line`` command: offline tools of the package, one subcommand each."""

import argparse
import importlib
import sys

from lateral_line_estimator import __version__

#: Subcommand modules under ``lateral_line_estimator.commands``; each defines
#: ``register(subparsers)`` which adds its parser and sets ``func(args) -> int``.
COMMANDS = ('simulate', 'analyze', 'decode', 'train', 'calibrate', 'evaluate', 'record',
            'dataset', 'mix', 'demo', 'bench', 'size_study', 'fidelity')


def build_parser():
    """Return the argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog='lateral-line',
        description='Offline tools of lateral_line_estimator: flume simulator, analysis, '
                    'training, evaluation, bag recording and benchmarks.')
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    subparsers = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name in COMMANDS:
        importlib.import_module(f'lateral_line_estimator.commands.{name}').register(subparsers)
    return parser


def main(argv=None):
    """Entry point of ``lateral-line``; returns the process exit code."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args) or 0
    except KeyboardInterrupt:
        return 130
    except (OSError, ValueError) as error:
        print(f'lateral-line {args.command}: error: {error}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
