"""``lqrfl experiment``: a batch of scenarios x controllers offline, written up as a report."""

from pathlib import Path
import shlex
import time

from lqrfl_ros.analysis.experiment import DEFAULT_CONFIG, load_experiment, run_experiment
from lqrfl_ros.analysis.experiment_report import summary, write_report
from lqrfl_ros.cli.options import output_dir, positive_int
from lqrfl_ros.core.config_paths import config_path


def register(subparsers):
    """Add the ``experiment`` subcommand."""
    parser = subparsers.add_parser(
        'experiment', help='run scenarios x controllers offline and write a report',
        description='Simulate every scenario of an experiment file with every controller '
                    'it lists, on the nonlinear arm, and write report.md (one table per '
                    'scenario, best values in bold, a summary), results.json and plots.')
    parser.add_argument('--config', type=Path, default=config_path(DEFAULT_CONFIG),
                        metavar='PATH', help='experiment file (default: %(default)s)')
    parser.add_argument('--out', type=output_dir, default='out/experiment', metavar='DIR',
                        help='output directory (default: %(default)s)')
    parser.add_argument('--jobs', type=positive_int, default=2, metavar='N',
                        help='worker processes (default: %(default)s)')
    parser.add_argument('--scenarios', nargs='+', metavar='NAME',
                        help="run only these of the file's scenarios")
    parser.add_argument('--controllers', nargs='+', metavar='LABEL',
                        help="run only these of the file's controllers")
    parser.set_defaults(run=run)


def rerun_command(args):
    """Return the shell command that repeats this run."""
    words = ['lqrfl', 'experiment', '--config', str(args.config), '--out', str(args.out)]
    for option in ('scenarios', 'controllers'):
        if getattr(args, option):
            words += [f'--{option}'] + getattr(args, option)
    return shlex.join(words)


def run(args):
    """Run the experiment, print the summary and write the report."""
    experiment = load_experiment(args.config).select(args.scenarios, args.controllers)
    print(f'{len(experiment.scenarios)} scenarios x {len(experiment.controllers)} '
          f'controllers on {args.jobs} process(es)')
    start = time.perf_counter()
    runs = run_experiment(experiment, jobs=args.jobs)
    wall_time = time.perf_counter() - start
    paths = write_report(experiment, runs, args.out, rerun_command(args), wall_time,
                         args.jobs)
    print(summary(runs, experiment.controllers))
    print(f'\n{len(runs)} runs in {wall_time:.1f} s; wrote {paths[0]}, {paths[1]} and '
          f'{len(paths) - 2} plots')
    return 1 if any(result.error for result in runs) else 0
