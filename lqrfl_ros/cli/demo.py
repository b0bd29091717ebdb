"""``lqrfl demo``: the Table 4 scenario through the node suite, both controllers."""

from pathlib import Path

from lqrfl_ros.cli.run import add_suite_arguments, DISPLAY_NAMES, report, suite_config
from lqrfl_ros.suite.bootstrap import run_suite


def register(subparsers):
    """Add the ``demo`` subcommand."""
    parser = subparsers.add_parser(
        'demo', help='Table 4 through the node suite: LQR and LQR-FL, table and plots',
        description='Run the four nodes for LQR, then for LQR-FL, on the Table 4 step in '
                    "lockstep mode, print the metrics beside the paper's Table 4 and write "
                    'the plots and JSON (what `make demo` runs).')
    add_suite_arguments(parser)
    parser.add_argument('--out', type=Path, default=Path('out/demo'),
                        help='output directory (default: %(default)s)')
    parser.set_defaults(run=run)


def run(args):
    """Run both controllers through the suite and report."""
    results = {}
    for controller in ('lqr', 'lqrfl'):
        config = suite_config(args, controller)
        name = DISPLAY_NAMES[controller]
        print(f'running {name} through the node suite ({args.mode}, scenario '
              f'{args.scenario!r})...')
        probe = run_suite(config, duration=config.scenario.duration)
        results[name] = probe.result()
    args.json, args.plots = args.out / 'metrics.json', args.out
    report(config.scenario, results, args)
    return 0
