"""``lqrfl run``: start the node suite (the bootstrap) and report what it did."""

import argparse
import json

from lqrfl_ros.analysis.reproduction import comparison_table, json_metrics, table4_metrics
from lqrfl_ros.cli.options import (add_rates, output_dir, output_file, port_number,
                                   positive_seconds, rates_from)
from lqrfl_ros.core.arm.engines import ENGINES
from lqrfl_ros.core.control.registry import CONTROLLER_NAMES, get_controller
from lqrfl_ros.core.sim.metrics import tracking_metrics
from lqrfl_ros.core.sim.scenarios import get_scenario, load_scenarios
from lqrfl_ros.ros.modes import MODES
from lqrfl_ros.suite.bootstrap import run_suite, SuiteConfig
from lqrfl_ros.tools.foxglove_bridge import DEFAULT_PORT, serving
from lqrfl_ros.tools.origin_gate import FOXGLOVE_APP_ORIGINS, normal_origin, OriginError
from lqrfl_ros.tools.recorder import recording


def add_suite_arguments(parser):
    """Add the options shared by ``run`` and ``demo``: scenario, mode, rates, processes."""
    parser.add_argument('--scenario', default='table4',
                        help=f'scenario from config/scenarios.yaml: '
                             f'{", ".join(load_scenarios())} (default: %(default)s)')
    parser.add_argument('--mode', choices=MODES, default='lockstep',
                        help='lockstep: deterministic, as fast as the machine allows; '
                             'realtime: wall-clock timers (default: %(default)s)')
    add_rates(parser)
    parser.add_argument('--engine', choices=ENGINES, default=None,
                        help="the plant's physics engine (default: the params file's, else "
                             'builtin; doc/arm_model.md)')
    parser.add_argument('--namespace', default='', metavar='NS',
                        help='run every node and topic under this namespace, so that several '
                             'suites share one ROS_DOMAIN_ID (default: the root namespace)')
    parser.add_argument('--params-file', metavar='FILE',
                        help='ROS 2 params file (node_name: ros__parameters:) applied on top '
                             'of config/params.yaml')
    parser.add_argument('--processes', action='store_true',
                        help='run every node in its own OS process (as on several machines)')
    parser.add_argument('--rt-priority', type=int, default=0, metavar='N',
                        help='SCHED_FIFO priority 1..99 for the state-to-torque path: the '
                             'whole suite, or with --processes the plant and controller '
                             'processes (needs CAP_SYS_NICE or ulimit -r; default: normal '
                             'scheduling)')
    parser.add_argument('--pin-cpus', action='store_true',
                        help='with --processes: pin the plant and the controller to one CPU '
                             'each')
    parser.add_argument('--cpu-latency-us', type=int, default=None, metavar='N',
                        help='keep idle CPUs able to wake within N us while the suite runs '
                             '(0: they poll instead of halting, machine-wide; needs write '
                             'access to /dev/cpu_dma_latency; default: no request)')


def register(subparsers):
    """Add the ``run`` subcommand."""
    parser = subparsers.add_parser(
        'run', help='run the ROS 2 node suite',
        description='Start plant_sim, ik_trajectory, lqr_controller (hosting the controller '
                    'named) and (for the lqrfl_* controllers) fuzzy_supervisor, wired by '
                    'topics. Without --duration it '
                    'runs until Ctrl-C so you can watch it (lqrfl monitor, ros2 topic echo).')
    parser.add_argument('--controller', choices=CONTROLLER_NAMES, default='lqrfl_paper',
                        help='lqr_*: fixed weights, no supervisor; lqrfl_*: fuzzy-tuned; '
                             '*_paper: designed on Eq. 22-23, *_exact: on Eq. 9 linearized '
                             'along the reference; lqr_flmean*: LQR on the weights that '
                             'lqr_controller q_diag and r give in --params-file; pd, '
                             'computed_torque: the baselines, gains from lqr_controller wn '
                             'and zeta (default: %(default)s)')
    add_suite_arguments(parser)
    parser.add_argument('--duration', type=positive_seconds, metavar='S',
                        help='stop after S seconds of plant time and print the metrics')
    parser.add_argument('--json', type=output_file, metavar='PATH',
                        help='write the metrics as JSON')
    parser.add_argument('--plots', type=output_dir, metavar='DIR',
                        help='write PNG figures into DIR')
    parser.add_argument('--inactive', action='store_true',
                        help='start lqr_controller unconfigured: it answers no state until '
                             'its lifecycle services configure and activate it (ros2 '
                             'lifecycle set /lqr_controller configure, then activate)')
    parser.add_argument('--record', type=output_file, metavar='FILE.mcap',
                        help='record every topic into an MCAP file')
    parser.add_argument('--no-viz', action='store_true',
                        help='leave out arm_visualizer (the arm as markers on /arm_markers)')
    parser.add_argument('--foxglove', type=port_number, nargs='?', const=DEFAULT_PORT,
                        metavar='PORT',
                        help='serve the live suite to the Foxglove app on ws://127.0.0.1:PORT '
                             '(default port %(const)s; 0: a free one, named in the log); web '
                             'pages of other origins than the '
                             f'app\'s ({", ".join(FOXGLOVE_APP_ORIGINS)}) are refused')
    parser.add_argument('--foxglove-allow-origin', type=origin, action='append', default=[],
                        metavar='ORIGIN',
                        help='with --foxglove: let web pages of ORIGIN (scheme://host[:port]) '
                             'connect too (repeatable)')
    parser.add_argument('--foxglove-publish', action='store_true',
                        help='with --foxglove: let clients publish on /target_point and '
                             "ik_trajectory's inputs, which moves the arm (off by default)")
    parser.set_defaults(run=run)


def origin(text):
    """Return the origin ``text`` normalized; argparse's type for --foxglove-allow-origin."""
    try:
        return normal_origin(text)
    except OriginError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def foxglove_options(args):
    """Return the FoxgloveBridge keyword arguments of the --foxglove options, or None."""
    if args.foxglove is None:
        if args.foxglove_allow_origin or args.foxglove_publish:
            raise ValueError('--foxglove-allow-origin and --foxglove-publish need --foxglove')
        return None
    return {'port': args.foxglove, 'publish': args.foxglove_publish,
            'allowed_origins': tuple(args.foxglove_allow_origin)}


def suite_config(args, controller):
    """Return the SuiteConfig the shared options describe."""
    return SuiteConfig(
        scenario=get_scenario(args.scenario), controller=controller, mode=args.mode,
        rates=rates_from(args), params_file=args.params_file, processes=args.processes,
        rt_priority=args.rt_priority, pin_cpus=args.pin_cpus,
        cpu_latency_us=args.cpu_latency_us, inactive=getattr(args, 'inactive', False),
        namespace=args.namespace, engine=args.engine)


def scenario_metrics(scenario, results):
    """Return Table 4 metrics for a step scenario, tracking metrics otherwise."""
    if scenario.trajectory['type'] == 'step':
        return json_metrics(table4_metrics(results))
    return {name: tracking_metrics(r.t, r.q, r.q_ref, r.tau) for name, r in results.items()}


def report(scenario, results, args):
    """Print the metrics and write the requested JSON and plots."""
    metrics = scenario_metrics(scenario, results)
    if scenario.name == 'table4' and len(results) == 2:
        print('Each cell: measured / paper.\n')
        print(comparison_table(table4_metrics(results)))
    else:
        print(json.dumps(metrics, indent=2))
    if args.json:
        args.json.write_text(json.dumps(metrics, indent=2) + '\n')
        print(f'wrote {args.json}')
    if args.plots:
        # matplotlib only when plots are asked for: it is much of a start-up otherwise.
        from lqrfl_ros.analysis.animation import write_arm_gif
        from lqrfl_ros.analysis.plots import plot_all
        for path in plot_all(results, args.plots):
            print(f'wrote {path}')
        print(f'wrote {write_arm_gif(results, args.plots / "arm.gif")}')
    return metrics


def run(args):
    """Run the suite once with the chosen controller."""
    config = suite_config(args, args.controller)
    config.visualizer = not args.no_viz
    name = get_controller(args.controller).label
    print(f'running {args.controller} on scenario {args.scenario!r} in {args.mode} mode'
          f'{" (one process per node)" if args.processes else ""}; Ctrl-C stops')
    foxglove = foxglove_options(args)
    probe = run_suite(config, duration=args.duration,
                      recorder=None if args.record is None else recording(args.record),
                      check_conflicts=True,
                      listeners=() if foxglove is None else (serving(**foxglove),))
    if args.record:
        print(f'recorded {args.record}')
    if args.duration is None:
        return 0
    report(config.scenario, {name: probe.result()}, args)
    return 0
