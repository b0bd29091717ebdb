"""
The write-up of a robustness campaign: ``report.md``, ``samples.csv``, ``results.json``, plots.

``report.md`` has per scenario one row per controller (success rate, unstable samples,
median / p95 / worst of each metric, CVaR95 of ITAE, the worst sample and how to replay
it) and a generated summary; ``samples.csv`` one row per sample, controller and scenario
with the sample's parameters and metrics; ``results.json`` the settings and every
statistic (NaN and Inf written as null); ``plots/`` the overlays of the sampled responses
on the nominal one, the ECDF of ITAE and box plots of the metrics, per scenario. The
campaign's ``compare`` (``conditions.py``) adds ``strata`` and ``pairs`` to
``results.json`` and one table per pair to ``report.md``.
"""

import csv
import json
import math
from pathlib import Path
import shlex

from lqrfl_ros.analysis.json_data import json_ready
from lqrfl_ros.analysis.plots import plot_boxes, plot_ecdf, plot_overlay
from lqrfl_ros.analysis.report_head import report_head
from lqrfl_ros.analysis.robustness.conditions import (campaign_strata, PAIR_METRICS,
                                                      pair_rows, strata_rows)
from lqrfl_ros.analysis.robustness.metrics import METRICS, STEP_METRICS
from lqrfl_ros.analysis.robustness.parameters import PARAMETERS, UNITS
from lqrfl_ros.analysis.robustness.sampling import nominal_values, sample_inputs
from lqrfl_ros.analysis.robustness.summary import is_step, pair_summary, verdicts
from lqrfl_ros.analysis.strata import stratum_label
from lqrfl_ros.core.control.registry import describe_controller
import numpy as np

# The metrics the report tables show, with the statistics shown for each.
TABLE_COLUMNS = (('itae', ('median', 'p95', 'worst')), ('rms_error_deg', ('median', 'p95')),
                 ('final_error_deg', ('p95', 'worst')), ('saturation_pct', ('p95',)),
                 ('peak_torque', ('p95',)))
STEP_COLUMNS = (('ts_s', ('median', 'p95')), ('overshoot_pct', ('p95',)))
BOX_METRICS = ('itae', 'rms_error_deg', 'final_error_deg', 'saturation_pct')
HEADERS = {key: header for key, header, _ in METRICS + STEP_METRICS}
# How report.md names the campaign's physics engine (campaign key ``engine``).
ENGINE_TEXT = {'builtin': "builtin (the project's RK4 on the arm's closed forms)",
               'mujoco': "mujoco (MuJoCo's RK4, one model per sampled arm; the project's "
                         'Coulomb law and drive around it)'}


def _format(value):
    if value is None:
        return 'n/a'
    if isinstance(value, float) and math.isinf(value):
        return 'inf'
    if isinstance(value, float) and math.isnan(value):
        return 'n/a'
    return f'{value:.0f}' if abs(value) >= 1000.0 else f'{value:.3g}'


def replay_command(campaign, pair_summary_, config):
    """Return the command that replays a pair's worst sample through the scalar loop."""
    words = ['lqrfl', 'robustness', '--config', str(config), '--seed', str(campaign.seed),
             '--replay', str(pair_summary_['worst_sample']['index']), '--controllers',
             pair_summary_['controller'], '--scenarios', pair_summary_['scenario']]
    return shlex.join(words)


def summaries(campaign, pairs):
    """Return ``{(scenario index, controller index): summary}``."""
    return {key: pair_summary(campaign, pair) for key, pair in pairs.items()}


def _scenario_table(campaign, scenario_index, stats, config):
    columns = TABLE_COLUMNS + (STEP_COLUMNS if is_step(campaign.scenarios[scenario_index])
                               else ())
    headers = ['controller', 'success', 'unstable']
    for key, kinds in columns:
        headers.append(f'{HEADERS[key]} {" / ".join(kinds)}')
        if key == 'itae':
            headers += ['CVaR95 ITAE', 'nominal ITAE']
    headers.append('worst sample (ITAE)')
    lines = ['| ' + ' | '.join(headers) + ' |', '|---' * len(headers) + '|']
    for j, spec in enumerate(campaign.controllers):
        summary = stats[(scenario_index, j)]
        cells = [spec.label, f'{summary["success_pct"]:.1f} %', str(summary['unstable'])]
        for key, kinds in columns:
            metric = summary['metrics'][key]
            cells.append(' / '.join(_format(metric[kind]) for kind in kinds))
            if key == 'itae':
                cells += [_format(summary['cvar95_itae']), _format(metric['nominal'])]
        worst = summary['worst_sample']
        cells.append(f'#{worst["index"]} (`--replay {worst["index"]}`)')
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def _failure_reasons(campaign, pair):
    """Return the counts of each way the samples of a pair failed."""
    unstable, success = verdicts(campaign, pair)
    columns, criteria = pair.columns, campaign.success
    with np.errstate(invalid='ignore'):
        error = ~unstable & (columns['final_error_deg'] > criteria.final_error_deg)
        saturated = ~unstable & (columns['saturation_pct'] > criteria.max_saturation_pct)
    return {'unstable': int(unstable.sum()), 'final error': int(error.sum()),
            'saturation': int(saturated.sum())}


def summary_lines(campaign, pairs, stats):
    """Return the generated summary: who passes, who degrades least, where each fails."""
    lines = []
    for i, scenario in enumerate(campaign.scenarios):
        ranked = sorted(range(len(campaign.controllers)),
                        key=lambda j: stats[(i, j)]['metrics']['itae']['p95'])
        best = stats[(i, ranked[0])]
        passing = [campaign.controllers[j].label for j in ranked if stats[(i, j)]['passes']]
        ratios = {}
        for j in ranked:
            metric = stats[(i, j)]['metrics']['itae']
            if metric['nominal'] and math.isfinite(metric['p95']):
                ratios[campaign.controllers[j].label] = metric['p95'] / metric['nominal']
        steadiest = min(ratios, key=ratios.get) if ratios else None
        text = (f'- **{scenario.name}**: lowest p95 ITAE **{best["controller"]}** '
                f'({_format(best["metrics"]["itae"]["p95"])} rad s^2); pass: '
                f'{", ".join(passing) if passing else "none"}')
        if steadiest is not None:
            text += (f'; least degraded from its nominal run: **{steadiest}** (p95 ITAE '
                     f'{ratios[steadiest]:.2f}x its nominal)')
        lines.append(text + '.')
    for j, spec in enumerate(campaign.controllers):
        fails = []
        for i, scenario in enumerate(campaign.scenarios):
            reasons = _failure_reasons(campaign, pairs[(i, j)])
            named = [f'{count} {reason}' for reason, count in reasons.items() if count]
            if named:
                fails.append(f'{scenario.name} ({", ".join(named)})')
        rates = ', '.join(f'{campaign.scenarios[i].name} {stats[(i, j)]["success_pct"]:.1f} %'
                          for i in range(len(campaign.scenarios)))
        lines.append(f'- {spec.label}: success {rates}; fails in '
                     + ('; '.join(fails) if fails else 'no scenario') + '.')
    return lines


def samples_rows(campaign, pairs):
    """Yield the rows of ``samples.csv`` as dicts."""
    for (i, j), pair in pairs.items():
        scenario = campaign.scenarios[i]
        unstable, success = verdicts(campaign, pair)
        for k, error in enumerate(pair.errors):
            sample = sample_inputs(campaign, scenario, k)
            row = {'controller': pair.spec.label, 'scenario': scenario.name, 'sample': k,
                   'seed': campaign.seed, 'noise_seed': sample.seed,
                   'success': bool(success[k]), 'unstable': bool(unstable[k]),
                   'error': error or ''}
            row.update({name: sample.values[name] for name in PARAMETERS})
            row.update({key: float(values[k]) for key, values in pair.columns.items()})
            yield row


def write_samples_csv(campaign, pairs, path):
    """Write ``samples.csv``; return its path."""
    names = (['controller', 'scenario', 'sample', 'seed', 'noise_seed', 'success',
              'unstable', 'error'] + list(PARAMETERS)
             + [key for key, _, _ in METRICS + STEP_METRICS])
    with open(path, 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=names, restval='')
        writer.writeheader()
        for row in samples_rows(campaign, pairs):
            writer.writerow(row)
    return path


def results_json(campaign, stats, wall_time, where, conditions=None):
    """Return the ``results.json`` document (``conditions``: ``{'strata', 'pairs'}``)."""
    conditions = conditions or {'strata': [], 'pairs': []}
    return json_ready({
        'campaign': {'source': campaign.source, 'samples': campaign.samples,
                     'seed': campaign.seed, 'chunk_size': campaign.chunk_size,
                     'tau_max': campaign.tau_max, 'engine': campaign.engine,
                     'rates': {'physics': campaign.rates.physics,
                               'control': campaign.rates.control,
                               'supervisor': campaign.rates.supervisor},
                     'arm': campaign.model_params.as_dict(),
                     'uncertain': {name: distribution.describe()
                                   for name, distribution in campaign.uncertain},
                     'success': vars(campaign.success),
                     'scenarios': [scenario.name for scenario in campaign.scenarios],
                     'controllers': [{'label': spec.label, 'controller': spec.name,
                                      'options': spec.options}
                                     for spec in campaign.controllers]},
        'wall_time_s': wall_time, 'ran_on': where,
        'results': [stats[key] for key in sorted(stats)],
        'compare': {'by': list(campaign.compare.by), 'bins': campaign.compare.bins,
                    'pairs': [list(pair) for pair in campaign.compare.pairs],
                    'metrics': list(PAIR_METRICS)},
        'strata': conditions['strata'], 'pairs': conditions['pairs'],
    })


def conditions(campaign, pairs):
    """Return ``{'strata': rows, 'pairs': rows}`` of the campaign's ``compare``."""
    strata = {i: campaign_strata(campaign, campaign.compare, scenario)
              for i, scenario in enumerate(campaign.scenarios)}
    return {'strata': strata_rows(campaign, pairs, strata),
            'pairs': pair_rows(campaign, pairs, strata, campaign.compare)}


def signed_percent(value):
    """Return a relative difference in % with its sign, to 0.01 (n/a if not finite)."""
    # Two decimals: LQR-FL and its mean-weight LQR differ by tenths of a percent.
    return 'n/a' if value is None or not math.isfinite(value) else f'{value:+.2f}'


def pair_table(rows, a, b):
    """Return the lines of the table of pair ``a`` / ``b``: per scenario and stratum."""
    headers = ['scenario', 'stratum', 'n']
    for metric in PAIR_METRICS:
        headers += [f'{HEADERS[metric]}: median (A - B) / B % [95 % CI]', 'Wilcoxon p',
                    'Holm p']
    lines = ['| ' + ' | '.join(headers) + ' |', '|---' * len(headers) + '|']
    cells = {}
    for row in rows:
        if (row['a'], row['b']) != (a, b):
            continue
        key = (row['scenario'], stratum_label(row))
        line = cells.setdefault(key, [row['scenario'], key[1], str(row['n'])])
        low, high = row['ci95']
        line += [f'{signed_percent(row["median_rel_diff_pct"])} [{signed_percent(low)}, '
                 f'{signed_percent(high)}]', _format(row['p_wilcoxon']),
                 _format(row['p_holm'])]
    return lines + ['| ' + ' | '.join(line) + ' |' for line in cells.values()]


def strata_table(rows, campaign):
    """Return the lines of the table of every controller's median ITAE and success per stratum."""
    headers = ['scenario', 'stratum', 'n'] + [spec.label for spec in campaign.controllers]
    lines = ['| ' + ' | '.join(headers) + ' |', '|---' * len(headers) + '|']
    cells = {}
    for row in rows:
        if row['param'] is None:
            continue
        key = (row['scenario'], stratum_label(row))
        line = cells.setdefault(key, [row['scenario'], key[1], str(row['n'])])
        line.append(f'{_format(row["itae_median"])} ({row["success_pct"]:.0f} %)')
    return lines + ['| ' + ' | '.join(line) + ' |' for line in cells.values()]


def conditions_lines(campaign, compared):
    """Return the report's section by condition (none without ``compare``: no lines)."""
    if not campaign.compare.pairs and not campaign.compare.by:
        return []
    by = ', '.join(f'`{name}`' for name in campaign.compare.by) or 'nothing'
    lines = ['', '## By condition', '',
             f'The arms of every scenario cut by {by}: a parameter drawn from a list of '
             f'values by value, any other in {campaign.compare.bins} quantile bins of the '
             'values drawn. The arms of a stratum are the same for every controller.']
    if campaign.compare.by:
        lines += ['', '### Median ITAE (rad s^2) and success per stratum', ''] + strata_table(
            compared['strata'], campaign)
    if campaign.compare.pairs:
        lines += ['', 'The pairs, arm by arm, per scenario, for the whole campaign (`all`) and '
                  'per stratum. A cell is the median over the arms of the relative difference '
                  '(A - B) / B in %, negative when A is lower (better), with its 95 % '
                  'bootstrap interval; the two-sided Wilcoxon signed-rank p of the paired '
                  "differences, and that p corrected by Holm's method over every scenario and "
                  'stratum of the pair and metric. An arm where either controller failed is '
                  'left out (`n` counts the rest).']
    for a, b in campaign.compare.pairs:
        lines += ['', f'### {a} (A) against {b} (B)', ''] + pair_table(compared['pairs'], a, b)
    return lines


def write_plots(campaign, pairs, stats, out_dir):
    """Write the overlay, ECDF and box plots of every scenario; return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {}
    for i, scenario in enumerate(campaign.scenarios):
        panels, itae, boxes = {}, {}, {key: {} for key in BOX_METRICS}
        for j, spec in enumerate(campaign.controllers):
            pair = pairs[(i, j)]
            samples = [(t, q) for index, (t, q, _) in sorted(pair.traces.items()) if index >= 0]
            summary = stats[(i, j)]
            panels[f'{spec.label}: {summary["success_pct"]:.0f} % success'] = (
                samples, pair.traces[-1])
            itae[spec.label] = pair.columns['itae']
            for key in BOX_METRICS:
                boxes[key][spec.label] = pair.columns[key]
        written[scenario.name] = {
            'overlay': plot_overlay(panels, out_dir / f'{scenario.name}_overlay.png',
                                    f'{scenario.name}: {len(samples)} sampled arms (thin) '
                                    f'and the model arm (bold)'),
            'itae_ecdf': plot_ecdf(itae, out_dir / f'{scenario.name}_itae_ecdf.png',
                                   f'{scenario.name}: ITAE over {campaign.samples} arms',
                                   'ITAE (rad s^2)'),
            'boxes': plot_boxes({HEADERS[key]: boxes[key] for key in BOX_METRICS},
                                out_dir / f'{scenario.name}_boxes.png',
                                f'{scenario.name}: metrics over {campaign.samples} arms '
                                '(boxes: quartiles, whiskers: 5-95 %)'),
        }
    return written


def report_markdown(campaign, pairs, stats, plots, command=None, wall_time=None,
                    where=None, config=None, compared=None):
    """Return the text of ``report.md`` (``compared``: the :func:`conditions`)."""
    rates = campaign.rates
    limit = 'none' if campaign.tau_max is None else f'{campaign.tau_max:g} N m'
    lines = report_head('Robustness campaign', campaign.description, 'Campaign',
                        campaign.source, command)
    lines += [f'- {campaign.samples} sampled arms x {len(campaign.scenarios)} scenarios x '
              f'{len(campaign.controllers)} controllers, seed {campaign.seed} (every '
              f'controller and scenario sees the same arms)',
              f'- Rates: physics {rates.physics:g} Hz, control {rates.control:g} Hz, '
              f'supervisor {rates.supervisor:g} Hz; torque limit {limit}; physics engine '
              f'{ENGINE_TEXT[campaign.engine]}',
              f'- Wall time: {wall_time:.1f} s on {where}' if wall_time else None,
              '', '## Uncertainty', '',
              'Controllers are designed on the model arm and references planned on it; each '
              'sample is an arm drawn around it:', '',
              '| parameter | distribution | nominal |', '|---|---|---|']
    lines = [line for line in lines if line is not None]
    nominal = nominal_values(campaign, campaign.scenarios[0])
    for name, distribution in campaign.uncertain:
        lines.append(f'| `{name}` ({UNITS[name]}) | {distribution.describe()} | '
                     f'{nominal[name]:g} |')
    lines += ['', '## Success', '', campaign.success.describe(), '', '## Controllers', '']
    lines += [f'- `{spec.label}`: {describe_controller(spec.name)}'
              + (f'; options {spec.options}' if spec.options else '')
              for spec in campaign.controllers]
    lines += ['', '## Summary', ''] + summary_lines(campaign, pairs, stats)
    lines += conditions_lines(campaign, compared or conditions(campaign, pairs))
    lines += ['', '## Results', '',
              'Statistics over the samples; a failed sample counts as inf. `success`: share '
              'of samples meeting the criteria; `unstable`: samples that diverged; '
              '`CVaR95 ITAE`: the mean ITAE of the worst 5 % of samples; `nominal`: the '
              'model arm itself. `worst sample`: its index for `--replay` (with the '
              'campaign file and seed of this run).']
    for i, scenario in enumerate(campaign.scenarios):
        lines += ['', f'### {scenario.name}', '',
                  f'{scenario.description} ({scenario.duration:g} s).', '',
                  _scenario_table(campaign, i, stats, config)]
        links = [f'[{kind}](plots/{Path(path).name})'
                 for kind, path in plots.get(scenario.name, {}).items()]
        if links:
            overlay = Path(plots[scenario.name]['overlay']).name
            lines += ['', f'![{scenario.name} overlay](plots/{overlay})', '',
                      'Plots: ' + ', '.join(links) + '.']
        worst = [f'`{replay_command(campaign, stats[(i, j)], config)}`'
                 for j in range(len(campaign.controllers))]
        lines += ['', 'Replay the worst sample of each controller: ' + ', '.join(worst) + '.']
    return '\n'.join(lines) + '\n'


def write_outputs(campaign, pairs, out_dir, command=None, wall_time=None, where=None,
                  config=None):
    """
    Write ``report.md``, ``samples.csv``, ``results.json`` and ``plots/``.

    :returns: ``(paths, stats, compared)``: the files written, the :func:`summaries` and
        the :func:`conditions`.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stats = summaries(campaign, pairs)
    compared = conditions(campaign, pairs)
    plots = write_plots(campaign, pairs, stats, out_dir / 'plots')
    report = out_dir / 'report.md'
    report.write_text(report_markdown(campaign, pairs, stats, plots, command, wall_time,
                                      where, config or campaign.source, compared))
    samples = write_samples_csv(campaign, pairs, out_dir / 'samples.csv')
    results = out_dir / 'results.json'
    results.write_text(json.dumps(results_json(campaign, stats, wall_time, where, compared),
                                  indent=2, allow_nan=False) + '\n')
    return [report, samples, results] + [path for kinds in plots.values()
                                         for path in kinds.values()], stats, compared
