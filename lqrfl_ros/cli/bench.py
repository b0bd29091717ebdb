"""``lqrfl bench``: the performance figures, each beside its baseline from the same run."""

import json

from lqrfl_ros.cli.options import output_file, positive_int, positive_seconds


def register(subparsers):
    """Add the ``bench`` subcommand."""
    parser = subparsers.add_parser(
        'bench', help='measure the performance figures (several minutes)',
        description='Time the fuzzy fast path, the gain update, the offline loop and the ROS '
                    'loop (realtime in one process and in one process per node, lockstep, '
                    'the processor time of one suite, several suites at once), each beside '
                    'a baseline measured in the same run.')
    parser.add_argument('--json', type=output_file, metavar='PATH',
                        help='write the figures as JSON')
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='plant seconds per realtime ROS measurement; its figures '
                             'cover every state after the first second (default: '
                             '%(default)s)')
    parser.add_argument('--skip-ros', action='store_true', help='offline figures only')
    parser.add_argument('--only', nargs='+', metavar='KEY',
                        help='measure these figures only (JSON keys, doc/performance.md), '
                             'with those whose results they use')
    parser.add_argument('--reference-seconds', type=positive_seconds, default=0.3, metavar='S',
                        help='plant seconds of the straightforward reference loop the '
                             'offline loop is compared with per step (default: %(default)s)')
    parser.add_argument('--offline-repeats', type=positive_int, default=5, metavar='N',
                        help='runs of the 10 s offline loop; the quickest is reported '
                             '(default: %(default)s)')
    parser.add_argument('--skfuzzy-calls', type=positive_int, default=60, metavar='N',
                        help='scikit-fuzzy calls timed for the fuzzy speed-up, about 0.1 s '
                             'each (default: %(default)s)')
    parser.add_argument('--batch-sizes', type=positive_int, nargs='+', default=None,
                        metavar='N',
                        help='rollouts per batch tried for the batched throughput (default: '
                             '1000 2000 4000 8000)')
    parser.add_argument('--batch-seconds', type=positive_seconds, default=None, metavar='S',
                        help='simulated seconds of the batched and scalar runs compared '
                             '(default: 10, the Table 4 run)')
    parser.add_argument('--rss-samples', type=positive_int, default=10000, metavar='N',
                        help='samples of the campaign whose peak RSS is measured (default: '
                             '%(default)s)')
    parser.add_argument('--rss-seconds', type=positive_seconds, default=1.0, metavar='S',
                        help='run length of that campaign; its memory does not grow with it '
                             '(default: %(default)s)')
    parser.add_argument('--tune-seconds', type=positive_seconds, default=None, metavar='S',
                        help='cap on the training scenarios of the tuning throughput '
                             "(default: the tuning file's)")
    parser.add_argument('--repeats', type=positive_int, default=3, metavar='N',
                        help='runs of each realtime and lockstep ROS measurement; the '
                             'median run is reported, every run is in the JSON details '
                             '(default: %(default)s)')
    parser.add_argument('--rt-priority', type=int, default=50, metavar='N',
                        help='SCHED_FIFO priority of the plant and controller processes in '
                             'the one-process-per-node measurements, used when permitted '
                             '(default: %(default)s, as ros2_control; 0: normal scheduling '
                             'only)')
    parser.add_argument('--cpu-latency-us', type=int, default=0, metavar='N',
                        help='CPU wake-up latency requested during the realtime measurements '
                             'and their bare rclpy baselines, used when permitted (default: '
                             '%(default)s, CPUs poll instead of halting; -1: no request)')
    parser.add_argument('--cpu-seconds', type=positive_seconds, nargs=2, default=(10.0, 30.0),
                        metavar=('S1', 'S2'),
                        help='loop lengths of the two runs whose difference in processor '
                             'time gives suite_cpu_cores_1khz, start-up left out (default: '
                             '10 30)')
    parser.add_argument('--fleet-size', type=positive_int, default=3, metavar='K',
                        help='suites run at once for fleet_1khz (default: %(default)s)')
    parser.set_defaults(run=run)


def run(args):
    """Measure the figures selected, print the table, write the JSON."""
    from lqrfl_ros.bench.measure import BenchOptions, check_options, run_bench, selected_steps
    from lqrfl_ros.bench.table import table_lines
    from lqrfl_ros.suite.bootstrap import localhost_only
    localhost_only()
    steps = selected_steps(args.only, args.skip_ros)
    options = BenchOptions(**{key: getattr(args, key) for key in BenchOptions.fields()})
    check_options(options, steps)
    report = run_bench(options, steps, progress=lambda label: print(label, flush=True))
    print(f'\nMachine: {report["machine"]}\n')
    print('\n'.join(table_lines(report)))
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + '\n')
        print(f'\nwrote {args.json}')
    return 0
