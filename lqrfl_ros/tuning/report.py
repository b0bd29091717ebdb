"""
The write-up of a tuning run: ``report.md``, ``results.json``, plots, best parameters.

It reads the studies back from the storage (every trial of every process), so the report
of a resumed or shared study covers all its trials.
"""

from collections import Counter
import json
import math
from pathlib import Path
import warnings

from lqrfl_ros.analysis.json_data import json_ready
from lqrfl_ros.analysis.robustness.report import signed_percent
from lqrfl_ros.analysis.strata import median_interval, stratum_label
from lqrfl_ros.core.control.registry import describe_controller
from lqrfl_ros.core.fuzzy.rule_base import OUTPUT_NAMES, parse_rule_base
from lqrfl_ros.tuning.best import write_best
from lqrfl_ros.tuning.comparison import (held_out_comparison, held_out_strata,
                                         options_text, pair_rows, scenario_costs,
                                         strata_rows)
from lqrfl_ros.tuning.config import sampler_name
from lqrfl_ros.tuning.front import pareto_lines
from lqrfl_ros.tuning.plots import (plot_front, plot_history, plot_importance, plot_ranges,
                                    plot_sets)
from lqrfl_ros.tuning.space import candidate, family, output_range, paper_rule_data
from lqrfl_ros.tuning.study import (best_trial, budget_used, INTERRUPTED, open_storage,
                                    open_study, trial_cost)

# A difference is called one at this two-sided p value of the paired test.
SIGNIFICANCE = 0.05
SAMPLER_TEXT = {'cmaes': 'CMA-ES (Optuna CmaEsSampler, population = batch)',
                'tpe': 'TPE (Optuna TPESampler, multivariate, constant liar)',
                'nsga2': 'NSGA-II (Optuna NSGAIISampler, population = batch)'}


def _format(value):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    return f'{value:.4g}'


def collect(tuning, storage_url, rules, prefix):
    """Return ``{label: {seed: study}}`` from the storage."""
    storage = open_storage(storage_url)
    return {spec.label: {seed: open_study(storage, tuning, spec, seed, rules, prefix)
                         for seed in tuning.seeds} for spec in tuning.controllers}


def best_candidates(tuning, studies):
    """Return ``{label: {seed: Candidate}}`` of each study's best complete trial."""
    candidates = {}
    for label, by_seed in studies.items():
        for seed, study in by_seed.items():
            best = best_trial(study)
            if best is not None:
                candidates.setdefault(label, {})[seed] = candidate(tuning.spec(label),
                                                                   best.params)
    return candidates


def controller_text(spec):
    """Return a tuned controller as the report names it: label, registry name, options."""
    if spec.label == spec.name and not spec.options:
        return spec.name
    given = f', {options_text(spec.options)}' if spec.options else ''
    return f'{spec.label} ({spec.name}{given})'


def _study_summary(study):
    trials = study.get_trials(deepcopy=False)
    states = Counter(t.state.name for t in trials)
    reasons = Counter(str(t.user_attrs.get('fail_reason', '')).split(':')[0]
                      for t in trials if t.state.name == 'FAIL')
    interrupted = reasons.pop(INTERRUPTED, 0)
    best = best_trial(study)
    return {'trials': budget_used(study), 'complete': states.get('COMPLETE', 0),
            'failed': sum(reasons.values()), 'interrupted': interrupted,
            'fail_reasons': dict(reasons), 'best_value': trial_cost(best) if best else None,
            'best_trial': best.number if best else None,
            'best_params': best.params if best else {},
            'history': [trial_cost(t) if t.state.name == 'COMPLETE' else None
                        for t in sorted(trials, key=lambda t: t.number) if t.state.name in (
                            'COMPLETE', 'FAIL')]}


def _importances(by_seed):
    import optuna
    totals, count = Counter(), 0
    for study in by_seed.values():
        complete = [t for t in study.get_trials(deepcopy=False) if t.state.name == 'COMPLETE']
        if len(complete) < 4:
            continue
        with warnings.catch_warnings():
            # Given a target, PED-ANOVA warns that it ranks for low values: the cost is.
            warnings.filterwarnings('ignore', message='PedAnovaImportanceEvaluator computes')
            values = optuna.importance.get_param_importances(
                study, evaluator=optuna.importance.PedAnovaImportanceEvaluator(),
                target=trial_cost if len(study.directions) > 1 else None)
        totals.update(values)
        count += 1
    return {key: value / count for key, value in totals.most_common()} if count else {}


def _comparison_table(tuning, entries):
    labels = list(entries)
    lines = ['| scenario | ' + ' | '.join(labels) + ' |',
             '|---|' + '---|' * len(labels)]
    summary = {}
    for s, scenario in enumerate(tuning.held_out.scenarios):
        cells = []
        for label in labels:
            values = scenario_costs(entries[label])[:, s]
            median, low, high = median_interval(values)
            summary[(scenario.name, label)] = {'median': median, 'low': low, 'high': high,
                                               'per_seed': values.tolist()}
            one = entries[label].seeds is None or len(entries[label].seeds) < 2
            cells.append(_format(median) if one else
                         f'{_format(median)} [{_format(low)}, {_format(high)}]')
        trained = ' (trained)' if scenario.name in {
            item.name for item in tuning.training.scenarios} else ''
        lines.append(f'| {scenario.name}{trained} | ' + ' | '.join(cells) + ' |')
    return lines, summary


def _pair_table(rows):
    lines = ['| scenario | stratum | LQR-FL | against | n | median change per arm [95 % CI] '
             '| Wilcoxon p | Holm p | verdict |', '|---|---|---|---|---|---|---|---|---|']
    for row in rows:
        if row['n'] == 0:
            verdict = 'no arm ran both'
        elif not row['p_holm'] < SIGNIFICANCE:
            verdict = 'no significant difference'
        else:
            verdict = f'{row["a"] if row["median_rel_diff_pct"] < 0.0 else row["b"]} better'
        low, high = row['ci95']
        lines.append(f'| {row["scenario"]} | {stratum_label(row)} | {row["a"]} | {row["b"]} | '
                     f'{row["n"]} | {signed_percent(row["median_rel_diff_pct"])} % '
                     f'[{signed_percent(low)}, {signed_percent(high)}] | '
                     f'{_format(row["p_wilcoxon"])} | '
                     f'{_format(row["p_holm"])} | {verdict} |')
    return lines


def _setup_lines(tuning, rules, storage_url, prefix):
    training, held_out = tuning.training, tuning.held_out
    cost = ' + '.join(f'{weight:g} x {key}' for key, weight in tuning.cost.items())
    objectives = [] if tuning.objectives is None else [
        f"- objectives of the fixed-weight controllers' studies: "
        f'{" and ".join(tuning.objectives)}, both minimized (their tuned controller below is '
        'the trial of the lowest cost); the LQR-FL studies minimize the cost']
    return [
        f'- controllers: {", ".join(controller_text(spec) for spec in tuning.controllers)}'
        + ('; with the input ranges and the 25 rule consequents' if rules else ''),
        f'- budget: {tuning.trials} trials per study, optimizer seeds '
        f'{", ".join(str(s) for s in tuning.seeds)}, {tuning.batch} trials asked at once',
        f'- sampler: {SAMPLER_TEXT[sampler_name(tuning, rules)]}',
    ] + objectives + [
        f'- storage: `{storage_url}`, studies `{prefix + "-" if prefix else ""}'
        f'LABEL{"-rules" if rules else ""}-seedS`',
        f"- cost per rollout: {cost}; a trial's cost is the mean over the training "
        'scenarios of the mean over the arms',
        f'- training: {", ".join(s.name for s in training.scenarios)} on arms '
        f'{training.first_sample}..{training.indices[-1]}',
        f'- held out: {", ".join(s.name for s in held_out.scenarios)} on arms '
        f'{held_out.first_sample}..{held_out.indices[-1]} (no trial ever ran them)',
        f'- arms: the campaign `{tuning.campaign.source}` (sampled: '
        f'{", ".join(tuning.campaign.uncertain_names)}); scenarios at most '
        f'{max(s.duration for s in held_out.scenarios):g} s, rates '
        f'{tuning.campaign.rates.physics:g} / {tuning.campaign.rates.control:g} / '
        f'{tuning.campaign.rates.supervisor:g} Hz, torque limit {tuning.campaign.tau_max:g} '
        'N m',
    ]


def write_outputs(tuning, studies, entries, out, rules, storage_url, prefix, command,
                  header_lines=(), comparison=None, pareto=(), pareto_failures=()):
    """
    Write report.md, results.json, the plots and the best files.

    The tables (:func:`_training_lines`, :func:`_held_out_lines`, ...), the plots
    (:func:`_plots`) and the files (:func:`_write_best_files`, :func:`_results`) are each
    their own function; this one puts them together.

    :param comparison: the strata of the paired tests (default: by payload,
        :func:`~lqrfl_ros.tuning.comparison.held_out_comparison`).
    :param pareto: the fronts of ``front.pareto_results`` (none: no section), and
        ``pareto_failures`` its front designs that failed on the held-out arms.
    :returns: ``(report, best files, figures, held-out costs, pairs rows)``.
    """
    out = Path(out)
    summaries = {name: {seed: _study_summary(study) for seed, study in by_seed.items()}
                 for name, by_seed in studies.items()}
    comparison = comparison or held_out_comparison(tuning)
    strata = held_out_strata(tuning, comparison)
    pairs = pair_rows(tuning, entries, strata)
    written, bests = _write_best_files(tuning, studies, summaries, out)
    held_out, summary = _held_out_lines(tuning, entries, comparison, pairs)
    figures = _plots(tuning, studies, summaries, pareto, out / 'plots')
    lines = ['# lqrfl tune', '', f'`{command}`', ''] + list(header_lines) + [
        '', '## Setup', ''] + _setup_lines(tuning, rules, storage_url, prefix)
    lines += _training_lines(summaries) + held_out
    lines += ['', '## Compared controllers', '']
    lines += [f'- {label}: {describe_controller(entry.name)}'
              + (f'; {options_text(entry.options)}' if entry.options else '')
              for label, entry in entries.items() if entry.seeds is None]
    lines += ['', 'The best trial of each tuned controller over the seeds:', ''] + bests
    lines += _pareto_section(tuning, pareto, pareto_failures)
    lines += ['', '## Plots', ''] + [f'![{path.stem}](plots/{path.name})' for path in figures]
    report = out / 'report.md'
    report.write_text('\n'.join(lines) + '\n')
    results = _results(tuning, command, rules, summaries, summary, comparison,
                       strata_rows(tuning, entries, strata), pairs, written, pareto)
    (out / 'results.json').write_text(json.dumps(json_ready(results), indent=1))
    return report, written, figures, summary, pairs


def _training_lines(summaries):
    """Return the training table, and the failed trials by reason."""
    lines = ['', '## Training', '', '| controller | seed | trials | failed | interrupted | '
             'best training cost | best trial |', '|---|---|---|---|---|---|---|']
    failures = []
    for label, by_seed in summaries.items():
        for seed, summary in by_seed.items():
            lines.append(f'| {label} | {seed} | {summary["trials"]} | {summary["failed"]} | '
                         f'{summary["interrupted"]} | {_format(summary["best_value"])} | '
                         f'{summary["best_trial"]} |')
        reasons = Counter()
        for summary in by_seed.values():
            reasons.update(summary['fail_reasons'])
        if reasons:
            failures.append(f'- {label}: ' + ', '.join(
                f'{reason} {count}' for reason, count in reasons.most_common()))
    if failures:
        lines += ['', 'Failed trials by reason (their full reasons are in the storage, '
                  'trial attribute `fail_reason`):', ''] + failures
    return lines


def _write_best_files(tuning, studies, summaries, out):
    """
    Write the best files of each tuned controller (its best seed's best trial).

    :returns: ``(paths written, one report line per controller)``.
    """
    written, bests = [], []
    for label, by_seed in summaries.items():
        complete = {seed: s for seed, s in by_seed.items() if s['best_value'] is not None}
        if not complete:
            continue
        seed = min(complete, key=lambda k: complete[k]['best_value'])
        best = complete[seed]
        trial = studies[label][seed].trials[best['best_trial']]
        spec = tuning.spec(label)
        written += write_best(out / label, spec, trial, seed, tuning.trials,
                              candidate(spec, best['best_params']))
        bests.append(f'- {label} tuned: seed {seed}, trial {trial.number}, training cost '
                     f'{_format(trial_cost(trial))}: ' + ', '.join(
                         f'{key} {_format(value)}' for key, value in trial.params.items())
                     + f'; files in `{label}/`')
    return written, bests


def _held_out_lines(tuning, entries, comparison, pairs):
    """Return the held-out sections (costs, paired tests, failed runs) and the costs."""
    lines = ['', '## Held-out comparison', '',
             'Cost on the held-out arms (mean over the arms, lower is better); for the tuned '
             'controllers the median over the seeds and its 95 % bootstrap interval.', '']
    table, summary = _comparison_table(tuning, entries)
    lines += table
    if pairs:
        by = ', '.join(f'`{name}`' for name in comparison.by) or 'nothing'
        lines += ['', '## What the online adaptation adds', '',
                  "Each LQR-FL against fixed weights, arm by arm (the change is LQR-FL's "
                  "cost over the other's, minus 1, its median over the arms and that "
                  "median's 95 % bootstrap interval; a tuned controller's cost on an arm is "
                  'its median over the seeds), on all the held-out arms (`all`) and by '
                  f'{by} (a parameter drawn from a list of values by value, any other in '
                  f'{comparison.bins} quantile bins). The Holm p corrects the Wilcoxon p '
                  'over every scenario and stratum of the pair; a difference is called one '
                  f'at a Holm p < {SIGNIFICANCE:g}.', '']
        lines += _pair_table(pairs)
    errors = [f'- {label}: {error}' for label, entry in entries.items()
              for error in entry.errors]
    if errors:
        lines += ['', 'Held-out runs that failed (their arms count as NaN and are left out '
                  'of the paired tests):', ''] + errors
    return lines, summary


def _pareto_section(tuning, pareto, pareto_failures):
    """Return the Pareto section (none without fronts)."""
    if not pareto:
        return []
    plane = ', '.join(tuning.objectives)
    lines = ['', '## Pareto front of the fixed weights', '',
             f'The held-out front of the fixed-weight designs in ({plane}), per scenario and '
             'stratum of the arms, and where each compared controller lies to it '
             '(doc/tuning.md, "Pareto front").']
    lines += pareto_lines(pareto, tuning.objectives)
    if pareto_failures:
        lines += ['', 'Front designs that failed on the held-out arms (left out):', '']
        lines += [f'- {failure}' for failure in pareto_failures]
    return lines


def _plots(tuning, studies, summaries, pareto, plots):
    """Draw the plots into the directory ``plots``; return their paths."""
    plots.mkdir(parents=True, exist_ok=True)
    histories = {name: {seed: s['history'] for seed, s in by_seed.items()}
                 for name, by_seed in summaries.items()}
    figures = [plot_history(histories, plots / 'history.png')]
    importances = {name: _importances(by_seed) for name, by_seed in studies.items()}
    importances = {name: values for name, values in importances.items() if values}
    if importances:
        figures.append(plot_importance(importances, plots / 'importance.png'))
    paper = paper_rule_data()
    for label, by_seed in summaries.items():
        spec = tuning.spec(label)
        if family(spec.name) != 'fuzzy':
            continue
        tuned = {seed: {output: output_range(s['best_params'], output)
                        for output in OUTPUT_NAMES}
                 for seed, s in by_seed.items() if s['best_value'] is not None}
        if not tuned:
            continue
        figures.append(plot_ranges({output: tuple(paper['outputs'][output]['range'])
                                    for output in OUTPUT_NAMES}, tuned,
                                   plots / f'{label}_ranges.png'))
        bases = {'paper': parse_rule_base(paper)}
        bases.update({f'seed {seed}': parse_rule_base(candidate(
            spec, by_seed[seed]['best_params']).rule_base) for seed in tuned})
        figures.append(plot_sets(bases, plots / f'{label}_sets.png'))
    scenarios = list(dict.fromkeys(result['scenario'] for result in pareto))
    figures += [plot_front([result for result in pareto if result['scenario'] == scenario],
                           tuning.objectives, plots / f'pareto_{scenario}.png')
                for scenario in scenarios]
    return figures


def _results(tuning, command, rules, summaries, summary, comparison, strata, pairs,
             written, pareto):
    """Return the content of results.json."""
    return {'command': command,
            'controllers': [{'label': spec.label, 'controller': spec.name, **spec.options}
                            for spec in tuning.controllers],
            'seeds': list(tuning.seeds), 'trials': tuning.trials, 'rules': rules,
            'cost': tuning.cost, 'studies': summaries,
            'held_out': {f'{scenario}|{label}': value
                         for (scenario, label), value in summary.items()},
            'compare': {'by': list(comparison.by), 'bins': comparison.bins,
                        'metrics': ['cost']},
            'strata': strata, 'pairs': pairs,
            'best_files': [str(path) for path in written],
            'objectives': None if tuning.objectives is None else list(tuning.objectives),
            'pareto': list(pareto)}
