"""``lqrfl demo``: the Table 4 scenario through the node suite, both controllers."""


from lqrfl_ros.analysis.reproduction import table4_controllers
from lqrfl_ros.cli.options import add_model, output_dir
from lqrfl_ros.cli.run import add_suite_arguments, report, suite_config
from lqrfl_ros.core.control.registry import get_controller
from lqrfl_ros.suite.bootstrap import run_suite


def register(subparsers):
    """Add the ``demo`` subcommand."""
    parser = subparsers.add_parser(
        'demo', help='Table 4 through the node suite: LQR and LQR-FL, table and plots',
        description='Run the four nodes for LQR, then for LQR-FL, on the Table 4 step in '
                    "lockstep mode, print the metrics beside the paper's Table 4 and write "
                    'the plots and JSON (what `make demo` runs).')
    add_model(parser)
    add_suite_arguments(parser)
    parser.add_argument('--out', type=output_dir, default='out/demo',
                        help='output directory (default: %(default)s)')
    parser.set_defaults(run=run)


def run(args):
    """Run both controllers through the suite and report."""
    results = {}
    for controller in table4_controllers(args.model):
        config = suite_config(args, controller)
        name = get_controller(controller).label
        print(f'running {controller} through the node suite ({args.mode}, scenario '
              f'{args.scenario!r})...')
        probe = run_suite(config, duration=config.scenario.duration, check_conflicts=True)
        results[name] = probe.result()
    args.json, args.plots = args.out / 'metrics.json', args.out
    report(config.scenario, results, args)
    return 0
