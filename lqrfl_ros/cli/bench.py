"""``lqrfl bench``: the performance figures, each beside its baseline from the same run."""

import json
import os
import platform

from lqrfl_ros.cli.options import output_file, positive_int, positive_seconds

# The performance targets, printed beside the measurements.
TARGETS = {
    'fuzzy_speedup': '>= 1000x',
    'gain_update_ms_median': '<= 0.3 ms',
    'offline_realtime_factor': '>= 20x',
    'offline_speedup_vs_reference': '>= 100x',
    'ros_inprocess_1khz': '>= 99.9 %, p99 <= 0.6 ms',
    'ros_processes_1khz': '>= 99.5 %, p99 <= 1 ms',
    'ros_processes_500hz': '>= 99.5 %, p99 <= 1 ms',
    'lockstep_wall_s': '<= 3 s',
    'batch_rollout_steps_per_s': '>= 1,000,000',
    'batch_speedup_vs_scalar': '>= 50x',
    'batch_built_rollout_steps_per_s': '>= 2,000,000',
    'batch_vs_mujoco': '>= 5x',
    'robustness_peak_rss_mb': '<= 1024 MB',
    'tune_trials_per_min': '>= 10x the scalar loop',
}


def register(subparsers):
    """Add the ``bench`` subcommand."""
    parser = subparsers.add_parser(
        'bench', help='measure the performance figures (a few minutes)',
        description='Time the fuzzy fast path, the gain update, the offline loop and the ROS '
                    'loop (realtime in one process and in one process per node, lockstep), '
                    'each beside a baseline measured in the same run.')
    parser.add_argument('--json', type=output_file, metavar='PATH',
                        help='write the figures as JSON')
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='plant seconds per realtime ROS measurement; its figures '
                             'cover every state after the first second (default: '
                             '%(default)s)')
    parser.add_argument('--skip-ros', action='store_true', help='offline figures only')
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
    parser.set_defaults(run=run)


def median_run(runs, key='served_pct'):
    """Return the run with the median ``key`` (the lower middle of an even count)."""
    return sorted(runs, key=lambda run: run[key])[(len(runs) - 1) // 2]


def _loop_cell(stats):
    p50, p99 = stats['latency_p50_ms'], stats['latency_p99_ms']
    if p50 is None:
        return f'{stats["served_pct"]:.2f} % served, no answers'
    return f'{stats["served_pct"]:.2f} % served, p50 {p50:.3f} ms, p99 {p99:.3f} ms'


def _loop_row(name, measured, plain, baseline):
    runs = f'median of {measured["runs"]} runs' if measured['runs'] > 1 else 'one run'
    settings = []
    if measured['cpu_latency_us'] is not None:
        settings.append(f'CPU wake-up latency {measured["cpu_latency_us"]} us')
    if measured['rt_priority']:
        settings.append(f'SCHED_FIFO {measured["rt_priority"]}' + (
            ', plant and controller pinned' if measured['pinned_cpus'] else ''))
    how = ', '.join([runs] + settings)
    if settings:
        how += f'; without: {_loop_cell(plain)}'
    else:
        how += ', normal scheduling'
    return name, f'{_loop_cell(measured)} ({how})', f'bare rclpy: {_loop_cell(baseline)}'


def run(args):
    """Measure everything, print the table, write the JSON."""
    from lqrfl_ros.bench.batch import batch_throughput, robustness_peak_rss
    from lqrfl_ros.bench.fuzzy_gain import fuzzy_speedup, gain_update
    from lqrfl_ros.bench.mujoco_rollout import batch_vs_mujoco, BUILT_SCENARIO
    from lqrfl_ros.bench.offline import offline_speed
    from lqrfl_ros.bench.tune import tune_throughput
    from lqrfl_ros.suite.bootstrap import localhost_only
    localhost_only()
    if not args.skip_ros:
        from lqrfl_ros.bench.ros_loop import check_run_seconds
        check_run_seconds(args.seconds)
    rows, figures, details = [], {}, {}

    print('fuzzy inference...', flush=True)
    fuzzy = fuzzy_speedup(reference_calls=args.skfuzzy_calls)
    figures['fuzzy_speedup'], details['fuzzy'] = fuzzy['speedup'], fuzzy
    rows.append(('fuzzy_speedup', f'{fuzzy["speedup"]:.0f}x ({fuzzy["fast_us"]:.1f} us/call, '
                 f'max |diff| {fuzzy["max_abs_difference"]:.1e})',
                 f'scikit-fuzzy ControlSystemSimulation {fuzzy["skfuzzy_ms"]:.1f} ms/call'))

    print('offline loop and reference loop...', flush=True)
    offline = offline_speed(args.reference_seconds, args.offline_repeats)
    result = offline.pop('result')
    figures['offline_realtime_factor'] = offline['realtime_factor']
    figures['offline_speedup_vs_reference'] = offline['speedup_vs_reference']
    details['offline'] = offline
    rows.append(('offline_realtime_factor', f'{offline["realtime_factor"]:.1f}x '
                 f'({offline["wall_s"]:.3f} s for 10 s, {offline["fast_us_per_step"]:.0f} '
                 'us/step)', 'real time (1x)'))
    rows.append(('offline_speedup_vs_reference', f'{offline["speedup_vs_reference"]:.0f}x '
                 f'(agree to {offline["agreement_rad"]:.1e} rad)',
                 f'solve_ivp + skfuzzy + control.lqr: {offline["reference_ms_per_step"]:.1f} '
                 f'ms/step over {offline["reference_horizon_s"]} s'))

    print('gain update...', flush=True)
    gain = gain_update(result.q_diag, result.r)
    figures['gain_update_ms_median'], details['gain'] = gain['warm_ms'], gain
    rows.append(('gain_update_ms_median', f'{gain["warm_ms"]:.4f} ms ({gain["method"]}, max '
                 f'rel. error {gain["max_relative_error"]:.1e})',
                 f'control.lqr {gain["control_lqr_ms"]:.3f} ms'))

    print('batched loop against the scalar loop...', flush=True)
    batch = batch_throughput(**{key: value for key, value in (
        ('counts', args.batch_sizes), ('duration', args.batch_seconds)) if value is not None})
    figures['batch_rollout_steps_per_s'] = batch['rollout_steps_per_s']
    figures['batch_speedup_vs_scalar'] = batch['speedup_vs_scalar']
    details['batch'] = batch
    rows.append(('batch_rollout_steps_per_s', f'{batch["rollout_steps_per_s"]:,.0f} '
                 f'({batch["workers"]} processes x {batch["best_count"]} rollouts, LQR-FL '
                 f'paper model, supervisor {batch["supervisor_hz"]:g} Hz, '
                 f'{batch["duration_s"]:g} s runs)',
                 f'scalar simulate: {1e6 / batch["scalar_us_per_step"]:,.0f} steps/s'))
    rows.append(('batch_speedup_vs_scalar', f'{batch["speedup_vs_scalar"]:.0f}x',
                 f'scalar simulate {batch["scalar_us_per_step"]:.1f} us/step, one process'))
    print('batched loop on the built arm, and MuJoCo...', flush=True)
    built = batch_throughput(counts=(batch['best_count'],), duration=batch['duration_s'],
                             scenario=BUILT_SCENARIO)
    figures['batch_built_rollout_steps_per_s'] = built['rollout_steps_per_s']
    details['batch_built'] = built
    rows.append(('batch_built_rollout_steps_per_s', f'{built["rollout_steps_per_s"]:,.0f} '
                 f'({built["workers"]} processes x {built["best_count"]} rollouts, the '
                 f'{BUILT_SCENARIO} arm: gravity, friction, armature, lag, delay, encoder)',
                 f'paper arm: {batch["rollout_steps_per_s"]:,.0f}'))
    mujoco = batch_vs_mujoco(batch['best_count'], min(1.0, batch['duration_s']))
    figures['batch_vs_mujoco'], details['mujoco'] = mujoco['batch_vs_mujoco'], mujoco
    rows.append(('batch_vs_mujoco', f'{mujoco["batch_vs_mujoco"]:.1f}x (batched closed loop '
                 f'{mujoco["batch_built_steps_per_s"]:,.0f} steps/s, one process)',
                 f'MuJoCo rollout, open loop, one thread: '
                 f'{mujoco["mujoco_rollout_steps_per_s"]:,.0f} steps/s'))
    print('robustness campaign memory...', flush=True)
    rss = robustness_peak_rss(args.rss_samples, max_duration=args.rss_seconds)
    figures['robustness_peak_rss_mb'], details['robustness_rss'] = rss['peak_rss_mb'], rss
    rows.append(('robustness_peak_rss_mb', f'{rss["peak_rss_mb"]:.0f} MB ({rss["samples"]} '
                 f'samples of {rss["scenario"]}, {rss["controller"]}, one process)',
                 'no trace kept but the overlays'))
    print('tuning throughput...', flush=True)
    tune = tune_throughput(max_duration=args.tune_seconds)
    figures['tune_trials_per_min'], details['tune'] = tune['trials_per_min'], tune
    rows.append(('tune_trials_per_min', f'{tune["trials_per_min"]:.1f} per process '
                 f'({tune["trials"]} LQR-FL trials in one batch, {len(tune["scenarios"])} '
                 f'scenarios x {tune["arms"]} arms; {tune["speedup_vs_scalar"]:.0f}x, agree to '
                 f'{tune["max_relative_difference"]:.1e})',
                 f'scalar simulate: {tune["scalar_trials_per_min"]:.2f} trials/min'))

    if not args.skip_ros:
        from lqrfl_ros.bench.bare_loop import measure
        from lqrfl_ros.bench.ros_loop import lockstep_wall, realtime_loop
        from lqrfl_ros.ros.realtime import cpu_latency_permitted, cpu_wakeup_latency, \
            fifo_permitted
        # The figures under the target keys come from the deployment one would choose: a
        # CPU wake-up latency request and, with one process per node, the plant and the
        # controller under SCHED_FIFO and pinned, as far as the machine allows; a run
        # without them is measured beside it. In one process there is no other process of
        # the suite to preempt. The bare rclpy baseline runs under the same request.
        priority = args.rt_priority if fifo_permitted(args.rt_priority) else 0
        latency = args.cpu_latency_us if args.cpu_latency_us >= 0 and \
            cpu_latency_permitted(args.cpu_latency_us) else None
        for key, rate, processes in (('ros_inprocess_1khz', 1000.0, False),
                                     ('ros_processes_500hz', 500.0, True),
                                     ('ros_processes_1khz', 1000.0, True)):
            print(f'{key}...', flush=True)
            plain = realtime_loop(rate, processes, args.seconds)
            fifo = priority if processes else 0
            tuned = bool(fifo) or latency is not None
            runs = [] if tuned else [plain]
            with cpu_wakeup_latency(latency):
                runs += [realtime_loop(rate, processes, args.seconds, fifo)
                         for _ in range(args.repeats - len(runs))]
                baseline = measure(rate, min(args.seconds, 5.0), separate_process=processes)
            details[f'{key}_runs'] = runs
            if tuned:
                details[f'{key}_plain'] = plain
            figures[key] = {**median_run(runs), 'rt_priority': fifo, 'pinned_cpus': bool(fifo),
                            'cpu_latency_us': latency, 'runs': len(runs)}
            details[f'{key}_bare_rclpy'] = baseline
            rows.append(_loop_row(key, figures[key], plain, baseline))
        print('lockstep...', flush=True)
        runs = [lockstep_wall(record=False) for _ in range(args.repeats)]
        lockstep = median_run(runs, 'loop_wall_s')
        recorded = lockstep_wall(record=True)
        figures['lockstep_wall_s'] = lockstep['loop_wall_s']
        details['lockstep_runs'], details['lockstep_recorded'] = runs, recorded
        rows.append(('lockstep_wall_s', f'{lockstep["loop_wall_s"]:.2f} s loop, median of '
                     f'{len(runs)} ({lockstep["total_wall_s"]:.2f} s with start-up) for '
                     f'{lockstep["simulated_s"]:.1f} s; {recorded["loop_wall_s"]:.2f} s with '
                     'every state and reference recorded (lqrfl demo)', '10 s of real time'))

    machine = f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores, ' \
              f'Python {platform.python_version()}'
    print(f'\nMachine: {machine}\n')
    print('| figure | measured | baseline (same run) | target |')
    print('|---|---|---|---|')
    for name, measured, baseline in rows:
        print(f'| {name} | {measured} | {baseline} | {TARGETS[name]} |')
    if args.json:
        args.json.write_text(json.dumps({**figures, 'details': details, 'machine': machine},
                                        indent=2) + '\n')
        print(f'\nwrote {args.json}')
    return 0
