"""``lqrfl robustness``: a Monte Carlo campaign over arms that differ from the model."""

import os
from pathlib import Path
import platform
import shlex
import time

from lqrfl_ros.analysis.robustness.campaign import DEFAULT_CONFIG, load_campaign
from lqrfl_ros.analysis.robustness.chunks import run_campaign
from lqrfl_ros.analysis.robustness.errors import RobustnessError
from lqrfl_ros.analysis.robustness.replay import replay
from lqrfl_ros.analysis.robustness.report import write_outputs
from lqrfl_ros.analysis.strata import DEFAULT_BINS, stratum_label
from lqrfl_ros.cli.options import output_dir, positive_int, positive_seconds, progress_bar
from lqrfl_ros.core.config_paths import config_path


def register(subparsers):
    """Add the ``robustness`` subcommand."""
    parser = subparsers.add_parser(
        'robustness', help='Monte Carlo campaign: controllers on sampled arms',
        description='Run every controller of a campaign file on N arms drawn around the '
                    'model (masses, lengths, inertias, payload, noise, torque pulses), '
                    'batched, and write report.md (success rates, median / p95 / worst '
                    'metrics, CVaR95 of ITAE), samples.csv, results.json and plots. '
                    '--pair A B compares two controllers arm by arm, per scenario and per '
                    'stratum of the --by parameters. --replay INDEX re-runs one sample '
                    'through the scalar loop.')
    parser.add_argument('--config', type=Path, default=config_path(DEFAULT_CONFIG),
                        metavar='FILE', help='campaign file (default: %(default)s)')
    parser.add_argument('--samples', type=positive_int, metavar='N',
                        help="sampled arms (default: the file's)")
    parser.add_argument('--controllers', nargs='+', metavar='LABEL',
                        help="run only these controllers (the file's labels or registry "
                             'names)')
    parser.add_argument('--scenarios', nargs='+', metavar='NAME',
                        help='run only these scenarios')
    parser.add_argument('--seed', type=int, metavar='S',
                        help="sampling seed (default: the file's)")
    parser.add_argument('--workers', type=positive_int, default=os.cpu_count(), metavar='W',
                        help='worker processes on this machine (default: %(default)s)')
    parser.add_argument('--scheduler', metavar='ADDRESS',
                        help='run the chunks on this Dask distributed scheduler '
                             '(e.g. tcp://10.0.0.5:8786) instead of local workers')
    parser.add_argument('--out', type=output_dir, default='out/robustness', metavar='DIR',
                        help='output directory, created if missing (default: %(default)s)')
    parser.add_argument('--max-duration', type=positive_seconds, metavar='S',
                        help='shorten every longer scenario to S seconds')
    parser.add_argument('--replay', type=int, metavar='INDEX',
                        help='re-run sample INDEX through the scalar simulate and the '
                             'batched loop and print both metric sets')
    parser.add_argument('--by', nargs='+', metavar='PARAM',
                        help="stratify the pairs' statistics by these sampled parameters "
                             "(keys of the campaign's uncertain; default: the file's "
                             'compare.by)')
    parser.add_argument('--bins', type=int, metavar='K',
                        help='quantile bins of a continuous --by parameter (>= 2; default: '
                             f"the file's compare.bins, else {DEFAULT_BINS})")
    parser.add_argument('--pair', nargs=2, action='append', metavar=('A', 'B'),
                        help='compare controller A with B arm by arm, per scenario and '
                             "stratum (repeatable; default: the file's compare.pairs)")
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.set_defaults(run=run)


def rerun_command(args):
    """Return the shell command that repeats this campaign."""
    words = ['lqrfl', 'robustness', '--config', str(args.config), '--out', str(args.out)]
    for option in ('samples', 'seed', 'max_duration'):
        if getattr(args, option) is not None:
            words += [f'--{option.replace("_", "-")}', str(getattr(args, option))]
    for option in ('scenarios', 'controllers', 'by'):
        if getattr(args, option):
            words += [f'--{option}'] + getattr(args, option)
    if args.bins is not None:
        words += ['--bins', str(args.bins)]
    for pair in args.pair or ():
        words += ['--pair'] + pair
    return shlex.join(words)


def run(args):
    """Run the campaign (or replay one sample) and write the outputs."""
    campaign = load_campaign(args.config).select(args.scenarios, args.controllers,
                                                 args.samples, args.seed, args.max_duration
                                                 ).compared(args.by, args.bins, args.pair)
    if args.replay is not None:
        if args.replay < 0:
            raise RobustnessError(f'--replay needs a sample index >= 0, got {args.replay}')
        agree = replay(campaign, args.replay)
        print('the scalar and batched metrics agree' if agree else
              'the scalar and batched metrics DIFFER')
        return 0 if agree else 1
    where = (f'the Dask scheduler {args.scheduler}' if args.scheduler else
             f'{args.workers} process(es) of {platform.node() or "this machine"} '
             f'({os.cpu_count()} cores)')
    runs = campaign.samples * len(campaign.scenarios) * len(campaign.controllers)
    print(f'{campaign.samples} samples x {len(campaign.scenarios)} scenarios x '
          f'{len(campaign.controllers)} controllers = {runs} runs on {where}', flush=True)
    update, close = progress_bar(runs, args.quiet)
    start = time.perf_counter()
    try:
        pairs = run_campaign(campaign, workers=args.workers, scheduler=args.scheduler,
                             progress=update)
    finally:
        close()
    wall_time = time.perf_counter() - start
    paths, stats, compared = write_outputs(campaign, pairs, args.out, rerun_command(args),
                                           wall_time, where, args.config)
    for summary in sorted(stats.values(), key=lambda s: (s['scenario'], s['controller'])):
        itae = summary['metrics']['itae']
        print(f'{summary["scenario"]:>14s} {summary["controller"]:<16s} success '
              f'{summary["success_pct"]:5.1f} %, unstable {summary["unstable"]}, ITAE median '
              f'{itae["median"]:.4g} p95 {itae["p95"]:.4g}')
    for row in compared['pairs']:
        if row['metric'] == 'itae':
            low, high = row['ci95']
            print(f'{row["scenario"]:>14s} {row["a"]} vs {row["b"]} '
                  f'{stratum_label(row)}: n {row["n"]}, ITAE {row["median_rel_diff_pct"]:+.2f} '
                  f'% [{low:+.2f}, {high:+.2f}], Holm p {row["p_holm"]:.3g}')
    print(f'\n{runs} runs in {wall_time:.1f} s; wrote {paths[0]}, {paths[1]}, {paths[2]} and '
          f'{len(paths) - 3} plots')
    return 0
