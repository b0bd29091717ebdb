"""
One delay level measured through the node suite in realtime, beside the offline levels.

The offline delay levels are a model: the sensor reading is so many physics steps old and
the torque is computed at once. Through the node suite in realtime the loop also has the
time a state takes from the plant to the controller and its torque back (the plant
measures it: ``ros/loop_timing.py``). Each controller the file names runs the reference
once that way on the same arm (``lqrfl run --mode realtime``); its level is the arm's
modelled delay plus the measured median latency, and it succeeds by the file's criterion.
It is measured, so it differs from run to run and machine to machine: it is reported
beside the delay category and left out of the scores.
"""

from lqrfl_ros.analysis.robustness.metrics import metric_columns, offline_metrics
from lqrfl_ros.analysis.robustness.summary import sample_verdicts
from lqrfl_ros.core.reference.generators import JointStep


def realtime_row(config, label, probe):
    """Return the realtime row of the controller labelled ``label`` from its run's Probe."""
    scenario = config.reference(config.realtime.reference)
    reference = scenario.reference(scenario.arm_params(config.model_params))
    metrics = offline_metrics(probe.result(), reference, config.tau_max)
    columns = metric_columns(metrics, isinstance(reference, JointStep))
    unstable, success = sample_verdicts(config.criterion, columns, [None])
    timing = probe.plant_loop_timing()
    modelled_ms = 1e3 * scenario.drive.delay_steps / config.rates.physics
    latency = timing['latency_p50_ms']
    return {'controller': label, 'category': 'time_delay', 'level': 'realtime',
            'value': None if latency is None else modelled_ms + latency,
            'success': bool(success[0]), 'unstable': bool(unstable[0]),
            'reference': scenario.name, 'modelled_delay_ms': modelled_ms,
            'latency_p50_ms': latency, 'latency_p99_ms': timing['latency_p99_ms'],
            'served_pct': timing['served_pct'],
            'final_error_deg': float(columns['final_error_deg']),
            'max_error_deg': float(columns['max_error_deg']),
            'saturation_pct': float(columns['saturation_pct']), 'error': None}


def unmeasured_row(config, label, reason):
    """Return the realtime row of a run the suite could not make, with the reason."""
    scenario = config.reference(config.realtime.reference)
    return {'controller': label, 'category': 'time_delay', 'level': 'realtime',
            'value': None, 'success': None, 'unstable': None, 'reference': scenario.name,
            'modelled_delay_ms': 1e3 * scenario.drive.delay_steps / config.rates.physics,
            'latency_p50_ms': None, 'latency_p99_ms': None, 'served_pct': None,
            'final_error_deg': None, 'max_error_deg': None, 'saturation_pct': None,
            'error': reason}


def run_realtime(config, report=print):
    """
    Run each of the file's realtime controllers through the node suite; return their rows.

    One run at a time, after the offline batches, so the pool does not load the loop. A run
    the suite refuses (another plant in its namespace, a node that failed) is reported and
    its row says why: the offline score stands without it.
    """
    # rclpy and the nodes only for this level: the offline score runs without them.
    from lqrfl_ros.suite.bootstrap import run_suite, SuiteConfig
    from lqrfl_ros.suite.errors import SuiteError
    scenario = config.reference(config.realtime.reference)
    rows = []
    names = {spec.label: spec.name for spec in config.controllers}
    for label in config.realtime.controllers:
        report(f'realtime: {label} on {scenario.name} through the node suite '
               f'({scenario.duration:g} s)')
        suite = SuiteConfig(scenario=scenario, controller=names[label], mode='realtime',
                            rates=config.rates, visualizer=False)
        try:
            probe = run_suite(suite, duration=scenario.duration, check_conflicts=True)
        except SuiteError as exc:
            report(f'realtime: {label} not measured: {exc}')
            rows.append(unmeasured_row(config, label, str(exc)))
            continue
        rows.append(realtime_row(config, label, probe))
    return rows
