"""
The ``lqrfl`` command line: one entry point, one subcommand per job.

Only the chosen subcommand's module is imported. Each pulls in its own stack (rclpy and
the nodes, matplotlib, Optuna, scipy.stats), and a command should not wait for the
others' (start-up times: doc/performance.md).
"""

import argparse
from importlib import import_module
import sys

from lqrfl_ros.cli.options import output_directories
from lqrfl_ros.suite.errors import SuiteError

# Subcommand name -> the module under lqrfl_ros.cli that registers and runs it.
COMMANDS = ('reproduce', 'run', 'demo', 'monitor', 'experiment', 'robustness', 'score', 'tune',
            'bench', 'recover', 'params', 'results', 'model')


def command_module(name):
    """Return the module of subcommand ``name``."""
    return import_module(f'lqrfl_ros.cli.{name}')


def build_parser(argv=None):
    """
    Return the argument parser.

    When ``argv`` names a subcommand first, only that one is registered; otherwise (help,
    a typo, nothing) every one is, so that argparse can list them all.
    """
    parser = argparse.ArgumentParser(
        prog='lqrfl',
        description='Fuzzy-tuned LQR (LQR-FL) control of a 2-DOF planar arm: reproduce the '
                    'paper offline, run the ROS 2 node suite, benchmark, experiment, '
                    'test robustness, tune.')
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    chosen = [argv[0]] if argv and argv[0] in COMMANDS else COMMANDS
    for name in chosen:
        command_module(name).register(subparsers)
    return parser


def main(argv=None):
    """Parse ``argv`` and run the chosen subcommand; user errors exit 2 with one line."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
    try:
        with output_directories(args):
            return args.run(args) or 0
    except (ValueError, TypeError, OSError, SuiteError) as exc:
        print(f'lqrfl {args.command}: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
