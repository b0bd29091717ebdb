"""``lqrfl params``: the parameter files generated from the nodes' declarations."""

from pathlib import Path

from lqrfl_ros.core.config_paths import config_dir
from lqrfl_ros.suite.param_reference import params_yaml, stale_files, write_generated


def register(subparsers):
    """Add the ``params`` subcommand."""
    parser = subparsers.add_parser(
        'params', help='print or regenerate config/params.yaml and doc/parameters.md',
        description="Without options, print the nodes' default parameters as a ROS 2 params "
                    'file (a start for one of your own). --write regenerates '
                    'config/params.yaml and doc/parameters.md of the source tree from the '
                    "nodes' declarations; --check lists the files that differ from them.")
    action = parser.add_mutually_exclusive_group()
    action.add_argument('--write', action='store_true', help='write both files')
    action.add_argument('--check', action='store_true',
                        help='exit 1 if a file differs from what the declarations give')
    parser.add_argument('--root', type=Path, default=config_dir().parent, metavar='DIR',
                        help='the source tree (default: %(default)s)')
    parser.set_defaults(run=run)


def run(args):
    """Print, write or check the generated files."""
    if args.write:
        for path in write_generated(args.root):
            print(f'wrote {path}')
        return 0
    if args.check:
        stale = stale_files(args.root)
        for name in stale:
            print(f'{args.root / name} differs from the declarations: run lqrfl params --write')
        return 1 if stale else 0
    print(params_yaml(), end='')
    return 0
