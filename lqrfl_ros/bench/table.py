"""The table ``lqrfl bench`` prints: each figure of a report beside its baseline and target."""

from lqrfl_ros.bench.measure import FIGURE_KEYS, median_run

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
    'suite_cpu_cores_1khz': '<= 0.35 cores',
    'fleet_1khz': '3 suites, each >= 99 %',
}


def _fuzzy(report):
    fuzzy = report['details']['fuzzy']
    return (f'{fuzzy["speedup"]:.0f}x ({fuzzy["fast_us"]:.1f} us/call, max |diff| '
            f'{fuzzy["max_abs_difference"]:.1e})',
            f'scikit-fuzzy ControlSystemSimulation {fuzzy["skfuzzy_ms"]:.1f} ms/call')


def _offline_factor(report):
    offline = report['details']['offline']
    return (f'{offline["realtime_factor"]:.1f}x ({offline["wall_s"]:.3f} s for 10 s, '
            f'{offline["fast_us_per_step"]:.0f} us/step)', 'real time (1x)')


def _offline_speedup(report):
    offline = report['details']['offline']
    return (f'{offline["speedup_vs_reference"]:.0f}x (agree to '
            f'{offline["agreement_rad"]:.1e} rad)',
            f'solve_ivp + skfuzzy + control.lqr: {offline["reference_ms_per_step"]:.1f} '
            f'ms/step over {offline["reference_horizon_s"]} s')


def _gain(report):
    gain = report['details']['gain']
    return (f'{gain["warm_ms"]:.4f} ms ({gain["method"]}, max rel. error '
            f'{gain["max_relative_error"]:.1e})', f'control.lqr {gain["control_lqr_ms"]:.3f} ms')


def _batch_rate(report):
    batch = report['details']['batch']
    return (f'{batch["rollout_steps_per_s"]:,.0f} ({batch["workers"]} processes x '
            f'{batch["best_count"]} rollouts, LQR-FL paper model, supervisor '
            f'{batch["supervisor_hz"]:g} Hz, {batch["duration_s"]:g} s runs)',
            f'scalar simulate: {1e6 / batch["scalar_us_per_step"]:,.0f} steps/s')


def _batch_speedup(report):
    batch = report['details']['batch']
    return (f'{batch["speedup_vs_scalar"]:.0f}x',
            f'scalar simulate {batch["scalar_us_per_step"]:.1f} us/step, one process')


def _batch_built(report):
    built, batch = report['details']['batch_built'], report['details']['batch']
    return (f'{built["rollout_steps_per_s"]:,.0f} ({built["workers"]} processes x '
            f'{built["best_count"]} rollouts, the {built["scenario"]} arm: gravity, friction, '
            'armature, lag, delay, encoder)', f'paper arm: {batch["rollout_steps_per_s"]:,.0f}')


def _mujoco(report):
    mujoco = report['details']['mujoco']
    return (f'{mujoco["batch_vs_mujoco"]:.1f}x (batched closed loop '
            f'{mujoco["batch_built_steps_per_s"]:,.0f} steps/s, one process)',
            f'MuJoCo rollout, open loop, one thread: '
            f'{mujoco["mujoco_rollout_steps_per_s"]:,.0f} steps/s')


def _rss(report):
    rss = report['details']['robustness_rss']
    return (f'{rss["peak_rss_mb"]:.0f} MB ({rss["samples"]} samples of {rss["scenario"]}, '
            f'{rss["controller"]}, one process)', 'no trace kept but the overlays')


def _tune(report):
    tune = report['details']['tune']
    return (f'{tune["trials_per_min"]:.1f} per process ({tune["trials"]} LQR-FL trials in one '
            f'batch, {len(tune["scenarios"])} scenarios x {tune["arms"]} arms; '
            f'{tune["speedup_vs_scalar"]:.0f}x, agree to {tune["max_relative_difference"]:.1e})',
            f'scalar simulate: {tune["scalar_trials_per_min"]:.2f} trials/min')


def loop_cell(stats):
    """Return the served share and the latency percentiles of one realtime run, as text."""
    p50, p99 = stats['latency_p50_ms'], stats['latency_p99_ms']
    if p50 is None:
        return f'{stats["served_pct"]:.2f} % served, no answers'
    return f'{stats["served_pct"]:.2f} % served, p50 {p50:.3f} ms, p99 {p99:.3f} ms'


def loop_row(measured, plain, baseline):
    """
    Return the measured and the baseline cell of a realtime loop figure.

    ``measured`` is the figure (its median run and its settings), ``plain`` the run
    without the settings (None if it was measured without any), ``baseline`` the bare
    rclpy pair's run.
    """
    runs = f'median of {measured["runs"]} runs' if measured['runs'] > 1 else 'one run'
    settings = []
    if measured['cpu_latency_us'] is not None:
        settings.append(f'CPU wake-up latency {measured["cpu_latency_us"]} us')
    if measured['rt_priority']:
        settings.append(f'SCHED_FIFO {measured["rt_priority"]}' + (
            ', plant and controller pinned' if measured['pinned_cpus'] else ''))
    how = ', '.join([runs] + settings)
    if settings:
        how += f'; without: {loop_cell(plain)}'
    else:
        how += ', normal scheduling'
    return f'{loop_cell(measured)} ({how})', f'bare rclpy: {loop_cell(baseline)}'


def _realtime(key):
    def cells(report):
        details = report['details']
        return loop_row(report[key], details.get(f'{key}_plain'), details[f'{key}_bare_rclpy'])
    return cells


def _lockstep(report):
    details = report['details']
    runs, recorded = details['lockstep_runs'], details['lockstep_recorded']
    lockstep = median_run(runs, 'loop_wall_s')
    return (f'{lockstep["loop_wall_s"]:.2f} s loop, median of {len(runs)} '
            f'({lockstep["total_wall_s"]:.2f} s with start-up) for '
            f'{lockstep["simulated_s"]:.1f} s; {recorded["loop_wall_s"]:.2f} s with every state '
            'and reference recorded (lqrfl demo)', '10 s of real time')


def _per_state(figure):
    per_state = figure['cpu_ms_per_state']
    return 'no state timed' if per_state is None else f'{per_state:.3f} ms per state'


def _suite_cpu(report):
    suite, bare = report['details']['suite_cpu'], report['details']['suite_cpu_bare_rclpy']
    lengths = ' and '.join(f'{seconds:g}' for seconds in suite['seconds'])
    cpu = ' / '.join(f'{seconds:.1f}' for seconds in suite['cpu_s'])
    states = ' / '.join(str(run['states']) for run in suite['runs'])
    return (f'{suite["cpu_cores"]:.3f} cores (CPU-s per s of loop; runs of {lengths} s: '
            f'{cpu} CPU-s, {states} states timed, {_per_state(suite)}; one process, '
            'recording)',
            f'bare rclpy pair, one process: {bare["cpu_cores"]:.3f} cores, {_per_state(bare)}')


def _fleet(report):
    fleet = report['fleet_1khz']
    served = ' / '.join('no report' if served is None else f'{served:.2f}'
                        for served in fleet['served_pct'])
    states = ' / '.join(str(states) for states in fleet['states'])
    alone = report['details'].get('suite_cpu')
    # A plant that falls behind skips ticks: fewer states, each of them maybe served.
    return (f'{fleet["suites"]} suites at once, one process each: {served} % served of '
            f'{states} states ({1000 * fleet["seconds"]:.0f} at 1 kHz)',
            'one suite alone: ' + (f'{alone["runs"][-1]["served_pct"]:.2f} % served of '
                                   f'{alone["runs"][-1]["states"]} states'
                                   if alone else 'not measured'))


CELLS = {
    'fuzzy_speedup': _fuzzy, 'offline_realtime_factor': _offline_factor,
    'offline_speedup_vs_reference': _offline_speedup, 'gain_update_ms_median': _gain,
    'batch_rollout_steps_per_s': _batch_rate, 'batch_speedup_vs_scalar': _batch_speedup,
    'batch_built_rollout_steps_per_s': _batch_built, 'batch_vs_mujoco': _mujoco,
    'robustness_peak_rss_mb': _rss, 'tune_trials_per_min': _tune,
    **{key: _realtime(key) for key in ('ros_inprocess_1khz', 'ros_processes_500hz',
                                       'ros_processes_1khz')},
    'lockstep_wall_s': _lockstep, 'suite_cpu_cores_1khz': _suite_cpu, 'fleet_1khz': _fleet,
}


def table_lines(report):
    """Return the Markdown table of the figures in ``report``, in the order measured."""
    lines = ['| figure | measured | baseline (same run) | target |', '|---|---|---|---|']
    for key in FIGURE_KEYS:
        if key in report:
            measured, baseline = CELLS[key](report)
            lines.append(f'| {key} | {measured} | {baseline} | {TARGETS[key]} |')
    return lines
