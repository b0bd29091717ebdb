"""``lqrfl score``: a robustness score per controller, in six categories of perturbation."""

import os
from pathlib import Path
import platform
import shlex
import time

from lqrfl_ros.analysis.score.config import DEFAULT_CONFIG, load_score
from lqrfl_ros.analysis.score.levels import rollouts
from lqrfl_ros.analysis.score.realtime import run_realtime
from lqrfl_ros.analysis.score.report import write_outputs
from lqrfl_ros.analysis.score.run import run_score
from lqrfl_ros.cli.options import output_dir, positive_int, progress_bar
from lqrfl_ros.core.config_paths import config_path


def register(subparsers):
    """Add the ``score`` subcommand."""
    parser = subparsers.add_parser(
        'score', help='robustness score: share of perturbation levels each controller passes',
        description='Score every controller of a score file (default: every registry '
                    'controller and the gravity-compensated LQR designs, on the '
                    'real-motors arm) in six categories: model '
                    'inaccuracy, velocity noise, torque noise, torque response, time delay '
                    'and torque pulses, each a grid of levels; a category scores the share '
                    'of its levels passed, overall their mean. Writes report.md (the '
                    "leaderboard), results.json and plots, and runs the file's realtime "
                    'controllers once through the node suite (its measured delay).')
    parser.add_argument('--config', type=Path, default=config_path(DEFAULT_CONFIG),
                        metavar='FILE', help='score file (default: %(default)s)')
    parser.add_argument('--controllers', nargs='+', metavar='NAME',
                        help="score only these controllers, the file's labels or registry names "
                             "(default: the file's)")
    parser.add_argument('--seed', type=int, metavar='S',
                        help="seed of the noise and pulses (default: the file's)")
    parser.add_argument('--workers', type=positive_int, default=os.cpu_count(), metavar='W',
                        help='worker processes on this machine (default: %(default)s)')
    parser.add_argument('--out', type=output_dir, default='out/score', metavar='DIR',
                        help='output directory, created if missing (default: %(default)s)')
    parser.add_argument('--no-realtime', action='store_true',
                        help='skip the realtime runs through the node suite')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.set_defaults(run=run)


def rerun_command(args):
    """Return the shell command that repeats this score."""
    words = ['lqrfl', 'score', '--config', str(args.config), '--out', str(args.out)]
    if args.seed is not None:
        words += ['--seed', str(args.seed)]
    if args.controllers:
        words += ['--controllers'] + args.controllers
    if args.no_realtime:
        words.append('--no-realtime')
    return shlex.join(words)


def run(args):
    """Run the score and write the outputs."""
    config = load_score(args.config).select(args.controllers, args.seed)
    where = (f'{args.workers} process(es) of {platform.node() or "this machine"} '
             f'({os.cpu_count()} cores)')
    count = len(rollouts(config)) * len(config.references) * len(config.controllers)
    print(f'{len(config.controllers)} controllers x {len(config.references)} references x '
          f'{len(rollouts(config))} rollouts = {count} runs on {where}', flush=True)
    update, close = progress_bar(count, args.quiet)
    start = time.perf_counter()
    try:
        results = run_score(config, workers=args.workers, progress=update)
    finally:
        close()
    offline = time.perf_counter() - start
    realtime = [] if args.no_realtime else run_realtime(config)
    wall_time = time.perf_counter() - start
    paths, data = write_outputs(config, results, realtime, args.out, rerun_command(args),
                                wall_time, where)
    for name, scores in sorted(data['scores'].items(), key=lambda kv: -kv[1]['overall']):
        print(f'{name:<18s} overall {scores["overall"]:.3f}  ' + '  '.join(
            f'{key} {value:.2f}' for key, value in scores.items() if key != 'overall'))
    print(f'\n{count} runs in {offline:.1f} s, {len(realtime)} realtime run(s), '
          f'{wall_time:.1f} s in all; wrote {paths[0]}, {paths[1]} and {len(paths) - 2} plots')
    return 0
