"""
The measurements of ``lqrfl bench``: run those selected, return the figures as one dict.

The dict is what ``--json`` writes: each figure under its key, every individual run under
``details``, and the machine. :mod:`lqrfl_ros.bench.table` formats it.
"""

from dataclasses import dataclass, fields
import os
import platform

# The figures that run the ROS loop (``--skip-ros`` leaves them out), in the order measured.
ROS_KEYS = ('ros_inprocess_1khz', 'ros_processes_500hz', 'ros_processes_1khz',
            'lockstep_wall_s', 'suite_cpu_cores_1khz', 'fleet_1khz')


@dataclass
class BenchOptions:
    """What ``lqrfl bench`` measures and how long (its options, doc/performance.md)."""

    seconds: float = 10.0
    reference_seconds: float = 0.3
    offline_repeats: int = 5
    skfuzzy_calls: int = 60
    batch_sizes: tuple = None
    batch_seconds: float = None
    rss_samples: int = 10000
    rss_seconds: float = 1.0
    tune_seconds: float = None
    repeats: int = 3
    rt_priority: int = 50
    cpu_latency_us: int = 0
    # The two run lengths (s of loop) whose difference in processor time is the suite's.
    cpu_seconds: tuple = (10.0, 30.0)
    fleet_size: int = 3

    @classmethod
    def fields(cls):
        """Return the option names."""
        return [field.name for field in fields(cls)]


def _fuzzy(options, report, context):
    from lqrfl_ros.bench.fuzzy_gain import fuzzy_speedup
    fuzzy = fuzzy_speedup(reference_calls=options.skfuzzy_calls)
    report['fuzzy_speedup'], report['details']['fuzzy'] = fuzzy['speedup'], fuzzy


def _offline(options, report, context):
    from lqrfl_ros.bench.offline import offline_speed
    offline = offline_speed(options.reference_seconds, options.offline_repeats)
    context['offline_result'] = offline.pop('result')
    report['offline_realtime_factor'] = offline['realtime_factor']
    report['offline_speedup_vs_reference'] = offline['speedup_vs_reference']
    report['details']['offline'] = offline


def _gain(options, report, context):
    from lqrfl_ros.bench.fuzzy_gain import gain_update
    result = context['offline_result']
    gain = gain_update(result.q_diag, result.r)
    report['gain_update_ms_median'], report['details']['gain'] = gain['warm_ms'], gain


def _batch(options, report, context):
    from lqrfl_ros.bench.batch_throughput import batch_throughput
    batch = batch_throughput(**{key: value for key, value in (
        ('counts', options.batch_sizes), ('duration', options.batch_seconds))
        if value is not None})
    report['batch_rollout_steps_per_s'] = batch['rollout_steps_per_s']
    report['batch_speedup_vs_scalar'] = batch['speedup_vs_scalar']
    report['details']['batch'] = batch


def _batch_built(options, report, context):
    from lqrfl_ros.bench.batch_throughput import batch_throughput
    from lqrfl_ros.bench.mujoco_rollout import BUILT_SCENARIO
    batch = report['details']['batch']
    built = batch_throughput(counts=(batch['best_count'],), duration=batch['duration_s'],
                             scenario=BUILT_SCENARIO)
    report['batch_built_rollout_steps_per_s'] = built['rollout_steps_per_s']
    report['details']['batch_built'] = built


def _mujoco(options, report, context):
    from lqrfl_ros.bench.mujoco_rollout import batch_vs_mujoco
    batch = report['details']['batch']
    mujoco = batch_vs_mujoco(batch['best_count'], min(1.0, batch['duration_s']))
    report['batch_vs_mujoco'], report['details']['mujoco'] = mujoco['batch_vs_mujoco'], mujoco


def _rss(options, report, context):
    from lqrfl_ros.bench.batch_throughput import robustness_peak_rss
    rss = robustness_peak_rss(options.rss_samples, max_duration=options.rss_seconds)
    report['robustness_peak_rss_mb'] = rss['peak_rss_mb']
    report['details']['robustness_rss'] = rss


def _tune(options, report, context):
    from lqrfl_ros.bench.tune import tune_throughput
    tune = tune_throughput(max_duration=options.tune_seconds)
    report['tune_trials_per_min'], report['details']['tune'] = tune['trials_per_min'], tune


def median_run(runs, key='served_pct'):
    """Return the run with the median ``key`` (the lower middle of an even count)."""
    return sorted(runs, key=lambda run: run[key])[(len(runs) - 1) // 2]


def _realtime(key, rate, processes):
    """Return the measurement of the realtime loop figure ``key``."""
    def measure(options, report, context):
        from lqrfl_ros.bench.bare_loop import measure as bare_loop
        from lqrfl_ros.bench.ros_loop import realtime_loop
        from lqrfl_ros.ros.realtime import cpu_latency_permitted, cpu_wakeup_latency, \
            fifo_permitted
        # The figures under the target keys come from the deployment one would choose: a
        # CPU wake-up latency request and, with one process per node, the plant and the
        # controller under SCHED_FIFO and pinned, as far as the machine allows; a run
        # without them is measured beside it. In one process there is no other process of
        # the suite to preempt. The bare rclpy baseline runs under the same request.
        priority = options.rt_priority if fifo_permitted(options.rt_priority) else 0
        latency = options.cpu_latency_us if options.cpu_latency_us >= 0 and \
            cpu_latency_permitted(options.cpu_latency_us) else None
        details = report['details']
        plain = realtime_loop(rate, processes, options.seconds)
        fifo = priority if processes else 0
        tuned = bool(fifo) or latency is not None
        runs = [] if tuned else [plain]
        with cpu_wakeup_latency(latency):
            runs += [realtime_loop(rate, processes, options.seconds, fifo)
                     for _ in range(options.repeats - len(runs))]
            baseline = bare_loop(rate, min(options.seconds, 5.0), separate_process=processes)
        details[f'{key}_runs'] = runs
        if tuned:
            details[f'{key}_plain'] = plain
        report[key] = {**median_run(runs), 'rt_priority': fifo, 'pinned_cpus': bool(fifo),
                       'cpu_latency_us': latency, 'runs': len(runs)}
        details[f'{key}_bare_rclpy'] = baseline
    return measure


def _lockstep(options, report, context):
    from lqrfl_ros.bench.ros_loop import lockstep_wall
    runs = [lockstep_wall(record=False) for _ in range(options.repeats)]
    report['lockstep_wall_s'] = median_run(runs, 'loop_wall_s')['loop_wall_s']
    report['details']['lockstep_runs'] = runs
    report['details']['lockstep_recorded'] = lockstep_wall(record=True)


def _suite_cpu(options, report, context):
    from lqrfl_ros.bench.cpu_load import BARE_PAIR, cpu_cores, SUITE
    suite = cpu_cores(SUITE, options.cpu_seconds)
    report['suite_cpu_cores_1khz'] = suite['cpu_cores']
    report['details']['suite_cpu'] = suite
    report['details']['suite_cpu_bare_rclpy'] = cpu_cores(BARE_PAIR, options.cpu_seconds)


def _fleet(options, report, context):
    from lqrfl_ros.bench.cpu_load import fleet
    runs = fleet(options.fleet_size, options.seconds)
    served = [run['served_pct'] for run in runs]
    # None (no report of the plant's timing) for a suite whose plant never reported.
    report['fleet_1khz'] = {'suites': len(runs), 'seconds': options.seconds,
                            'served_pct_min': None if None in served else min(served),
                            'served_pct': served,
                            'states': [run['states'] for run in runs]}
    report['details']['fleet_runs'] = runs


@dataclass(frozen=True)
class Measurement:
    """One step of the bench: the figures it writes and the steps whose results it uses."""

    keys: tuple
    run: object
    label: str
    needs: tuple = ()


MEASUREMENTS = {
    'fuzzy': Measurement(('fuzzy_speedup',), _fuzzy, 'fuzzy inference'),
    'offline': Measurement(('offline_realtime_factor', 'offline_speedup_vs_reference'),
                           _offline, 'offline loop and reference loop'),
    'gain': Measurement(('gain_update_ms_median',), _gain, 'gain update', ('offline',)),
    'batch': Measurement(('batch_rollout_steps_per_s', 'batch_speedup_vs_scalar'), _batch,
                         'batched loop against the scalar loop'),
    'batch_built': Measurement(('batch_built_rollout_steps_per_s',), _batch_built,
                               'batched loop on the built arm', ('batch',)),
    'mujoco': Measurement(('batch_vs_mujoco',), _mujoco, 'MuJoCo rollout', ('batch',)),
    'rss': Measurement(('robustness_peak_rss_mb',), _rss, 'robustness campaign memory'),
    'tune': Measurement(('tune_trials_per_min',), _tune, 'tuning throughput'),
    **{key: Measurement((key,), _realtime(key, rate, processes), key)
       for key, rate, processes in (('ros_inprocess_1khz', 1000.0, False),
                                    ('ros_processes_500hz', 500.0, True),
                                    ('ros_processes_1khz', 1000.0, True))},
    'lockstep': Measurement(('lockstep_wall_s',), _lockstep, 'lockstep'),
    'suite_cpu': Measurement(('suite_cpu_cores_1khz',), _suite_cpu,
                             'processor time of one suite and of the bare rclpy pair'),
    'fleet': Measurement(('fleet_1khz',), _fleet, 'suites at once'),
}
# Every figure key, in the order measured.
FIGURE_KEYS = tuple(key for step in MEASUREMENTS.values() for key in step.keys)


class UnknownFigure(ValueError):
    """A figure asked for that the bench does not measure."""


def selected_steps(keys=None, skip_ros=False):
    """
    Return the names of the steps that measure ``keys`` (None: every figure), in order.

    A step whose results a selected one uses is selected too. ``skip_ros`` leaves out
    every figure of the ROS loop.
    """
    keys = set(FIGURE_KEYS if keys is None else keys)
    unknown = keys - set(FIGURE_KEYS)
    if unknown:
        raise UnknownFigure(f'no such figure: {", ".join(sorted(unknown))}; the figures are '
                            f'{", ".join(FIGURE_KEYS)}')
    if skip_ros:
        keys -= set(ROS_KEYS)
    wanted = {name for name, step in MEASUREMENTS.items() if keys & set(step.keys)}
    for name in list(wanted):
        wanted.update(MEASUREMENTS[name].needs)
    return [name for name in MEASUREMENTS if name in wanted]


# The steps whose realtime runs last ``seconds`` (with a warm-up left out).
REALTIME_STEPS = ('ros_inprocess_1khz', 'ros_processes_500hz', 'ros_processes_1khz', 'fleet')


def check_options(options, steps):
    """Refuse options the measurements ``steps`` cannot run with (ValueError)."""
    if set(steps) & set(REALTIME_STEPS):
        from lqrfl_ros.bench.ros_loop import check_run_seconds
        check_run_seconds(options.seconds)
    if 'suite_cpu' in steps:
        from lqrfl_ros.bench.cpu_load import check_run_lengths
        check_run_lengths(options.cpu_seconds)


def machine():
    """Return the processor, the core count and the Python of this machine, as one line."""
    return f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores, ' \
           f'Python {platform.python_version()}'


def run_bench(options, steps, progress=print):
    """
    Run the measurements ``steps`` (from :func:`selected_steps`); return the report dict.

    ``progress`` gets the label of each step as it starts.
    """
    report, context = {'details': {}}, {}
    for name in steps:
        step = MEASUREMENTS[name]
        progress(f'{step.label}...')
        step.run(options, report, context)
    report['machine'] = machine()
    return report
