"""The ``lqrfl`` command line: one entry point, one subcommand per job."""

import argparse
import sys

from lqrfl_ros.cli import (bench, demo, experiment, monitor, params, recover, reproduce,
                           robustness, run, tune)
from lqrfl_ros.cli.options import make_output_directories
from lqrfl_ros.tools.probe import SuiteError

COMMANDS = (reproduce, run, demo, monitor, experiment, robustness, tune, bench, recover,
            params)


def build_parser():
    """Return the argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog='lqrfl',
        description='Fuzzy-tuned LQR (LQR-FL) control of a 2-DOF planar arm: reproduce the '
                    'paper offline, run the ROS 2 node suite, benchmark, experiment, '
                    'test robustness, tune.')
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for command in COMMANDS:
        command.register(subparsers)
    return parser


def main(argv=None):
    """Parse ``argv`` and run the chosen subcommand; user errors exit 2 with one line."""
    args = build_parser().parse_args(argv)
    try:
        make_output_directories(args)
        return args.run(args) or 0
    except (ValueError, TypeError, OSError, SuiteError) as exc:
        print(f'lqrfl {args.command}: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
