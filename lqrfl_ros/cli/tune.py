"""``lqrfl tune``: equal-budget tuning of LQR and LQR-FL in a database, and its comparison."""

import datetime
import os
from pathlib import Path
import platform
import shlex
import sys
import time

from lqrfl_ros.analysis.strata import DEFAULT_BINS, stratum_label
from lqrfl_ros.cli.options import output_dir, positive_int
from lqrfl_ros.core.config_paths import config_path
from lqrfl_ros.tuning.comparison import compare, held_out_comparison
from lqrfl_ros.tuning.config import (COST_METRICS, DEFAULT_CONFIG, load_tuning,
                                     MULTI_OBJECTIVE_SAMPLERS, SAMPLERS, TuningError)
from lqrfl_ros.tuning.front import pareto_results, VERDICT_TEXT
from lqrfl_ros.tuning.report import best_candidates, collect, write_outputs
from lqrfl_ros.tuning.runner import run_tuning
from lqrfl_ros.tuning.space import family


def register(subparsers):
    """Add the ``tune`` subcommand."""
    parser = subparsers.add_parser(
        'tune', help='tune controllers with one trial budget (Optuna) and compare them',
        description='Tune each controller (LQR: q1..q4, r; LQR-FL: the output ranges of '
                    'Table 3, with --rules also the input ranges and the 25 rules; PD and '
                    'computed torque: their gains) on sampled arms with Optuna, one study '
                    'per controller and seed in a database; rerunning resumes. Then run '
                    'the paper, average-weight and tuned controllers on held-out arms and '
                    'write report.md, results.json, plots and each best as a params file.')
    parser.add_argument('--config', type=Path, default=config_path(DEFAULT_CONFIG),
                        metavar='FILE', help='tuning file (default: %(default)s)')
    parser.add_argument('--controller', nargs='+', metavar='NAME',
                        help="controllers to tune: labels of the file's or registry names "
                             "(default: the file's)")
    parser.add_argument('--trials', type=positive_int, metavar='N',
                        help="trials per study (default: the file's)")
    parser.add_argument('--seed', type=int, nargs='+', metavar='S',
                        help="optimizer seeds, one study each (default: the file's)")
    parser.add_argument('--storage', metavar='URL',
                        help='Optuna RDB storage URL (default: sqlite:///DIR/study.db); '
                             'several processes or machines on one URL share the studies')
    parser.add_argument('--study', metavar='NAME',
                        help='prefix of the study names (NAME-CONTROLLER-seedS)')
    parser.add_argument('--scenarios', nargs='+', metavar='NAME',
                        help="training scenarios (default: the file's)")
    parser.add_argument('--samples', type=positive_int, metavar='K',
                        help="sampled arms per training scenario (default: the file's)")
    parser.add_argument('--batch', type=positive_int, metavar='B',
                        help="trials asked at once per study (default: the file's)")
    parser.add_argument('--rules', action='store_true',
                        help='LQR-FL: tune the input ranges and the rule consequents too')
    parser.add_argument('--objectives', nargs='+', metavar='METRIC',
                        help='two metrics that make the study of each fixed-weight '
                             'controller multi-objective, its front judged against the '
                             f'LQR-FL points on the held-out arms ({", ".join(COST_METRICS)};'
                             " default: the file's, if any)")
    parser.add_argument('--sampler', choices=SAMPLERS,
                        help="Optuna sampler (default: the file's; with --objectives and a "
                             'file of cmaes, which takes one objective: tpe)')
    parser.add_argument('--workers', type=positive_int, default=os.cpu_count(), metavar='W',
                        help='worker processes (default: %(default)s)')
    parser.add_argument('--out', type=output_dir, default='out/tune', metavar='DIR',
                        help='output directory, created if missing (default: %(default)s)')
    parser.add_argument('--by', nargs='+', metavar='PARAM',
                        help='stratify the held-out paired tests by these sampled parameters '
                             'of the campaign besides payload (keys of its uncertain)')
    parser.add_argument('--bins', type=int, metavar='K',
                        help=f'quantile bins of a continuous stratum (>= 2; default '
                             f'{DEFAULT_BINS})')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.set_defaults(run=run)


def rerun_command(args):
    """Return the shell command that repeats (and so resumes) this tuning run."""
    words = ['lqrfl', 'tune', '--config', str(args.config), '--out', str(args.out)]
    for option in ('trials', 'storage', 'study', 'samples', 'batch', 'sampler', 'bins'):
        if getattr(args, option) is not None:
            words += [f'--{option}', str(getattr(args, option))]
    for option in ('controller', 'seed', 'scenarios', 'objectives', 'by'):
        if getattr(args, option):
            words += [f'--{option}'] + [str(value) for value in getattr(args, option)]
    return shlex.join(words + (['--rules'] if args.rules else []))


def _progress(total, quiet):
    """Return ``(update, close)`` of a bar over ``total`` trials (tqdm), set to a count."""
    if quiet:
        return None, (lambda: None)
    from tqdm import tqdm
    bar = tqdm(total=total, unit='trial', desc='trials', file=sys.stderr, smoothing=0.1)

    def update(count):
        bar.update(max(0, min(count, total) - bar.n))
    return update, bar.close


def run(args):
    """Tune, compare on the held-out set, write the outputs."""
    tuning = load_tuning(args.config)
    sampler = args.sampler
    if args.objectives and sampler is None and tuning.sampler not in MULTI_OBJECTIVE_SAMPLERS:
        sampler = MULTI_OBJECTIVE_SAMPLERS[0]
    tuning = tuning.select(args.controller, args.seed, args.trials, args.scenarios,
                           args.samples, args.batch, args.rules, args.objectives, sampler)
    families = [family(spec.name) for spec in tuning.controllers]
    if args.rules and 'fuzzy' not in families:
        raise TuningError('--rules tunes LQR-FL rule bases: give an lqrfl_* controller')
    if args.rules and any(name != 'fuzzy' for name in families):
        raise TuningError('--rules applies to every tuned controller: give lqrfl_* only')
    comparison = held_out_comparison(tuning, args.by, args.bins)
    storage = args.storage or f'sqlite:///{Path(args.out).resolve() / "study.db"}'
    total = tuning.trials * len(tuning.seeds) * len(tuning.controllers)
    print(f'{len(tuning.controllers)} controller(s) x {len(tuning.seeds)} seed(s) x '
          f'{tuning.trials} trials on {len(tuning.training.scenarios)} scenarios x '
          f'{tuning.training.samples} arms; sampler {tuning.sampler}; '
          + (f'objectives {" and ".join(tuning.objectives)} for the fixed-weight controllers; '
             if tuning.objectives else '') + f'storage {storage}', flush=True)
    update, close = _progress(total, args.quiet)
    start = time.perf_counter()
    try:
        told = run_tuning(tuning, storage, rules=args.rules, prefix=args.study,
                          workers=args.workers, progress=update)
    finally:
        close()
    tune_time = time.perf_counter() - start
    studies = collect(tuning, storage, args.rules, args.study)
    candidates = best_candidates(tuning, studies)
    if not candidates:
        raise TuningError('no trial completed: every trial failed (see the fail_reason of '
                          'the trials in the storage); widen or move the bounds')
    compare_start = time.perf_counter()
    entries = compare(tuning, candidates)
    pareto, pareto_failures = pareto_results(tuning, studies, entries, args.workers)
    compare_time = time.perf_counter() - compare_start
    when = datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')
    header = [f'{when} on {platform.node() or "this machine"} ({os.cpu_count()} cores, load '
              f'{os.getloadavg()[0]:.1f} at the end): {told} trials run here in '
              f'{tune_time:.0f} s on {args.workers} worker(s), the held-out comparison in '
              f'{compare_time:.0f} s.']
    report, written, figures, _, pairs = write_outputs(
        tuning, studies, entries, args.out, args.rules, storage, args.study,
        rerun_command(args), header, comparison, pareto, pareto_failures)
    for row in pairs:
        print(f'{row["scenario"]:>14s} {row["a"]:<20s} vs {row["b"]:<18s} '
              f'{stratum_label(row):<24s} {row["median_rel_diff_pct"]:+7.2f} % per arm, '
              f'Holm p {row["p_holm"]:.3g}')
    for result in pareto:
        for row in result['points']:
            print(f'{result["scenario"]:>14s} {result["stratum"]:<22s} {row["label"]:<20s} '
                  f'{VERDICT_TEXT.get(row["verdict"], "failed")}')
    print(f'{told} trials in {tune_time:.0f} s, comparison in {compare_time:.0f} s; wrote '
          f'{report}, {len(written)} parameter file(s) and {len(figures)} plots')
    return 0
