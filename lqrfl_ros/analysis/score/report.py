"""
The write-up of a score: ``results.json``, ``report.md`` and one plot per category.

``results.json`` has the settings, one row per controller, category and level
(``controller``, ``category``, ``parameter``, ``level``, ``value``, ``unit``, ``success``,
the successes of its repetitions, and per reference the successes, the diverged
rollouts and the final errors), the realtime rows and the scores under
``scores: {controller: {category: x, overall: y}}``. ``report.md`` has the leaderboard,
the criterion, the levels, the realtime level and the plots: per category the share of
repetitions that succeed against the level, and a summary of every score.
"""

import json
from pathlib import Path

from lqrfl_ros.analysis.json_data import json_ready
from lqrfl_ros.analysis.plots import save_figure
from lqrfl_ros.analysis.report_head import report_head
from lqrfl_ros.analysis.score.levels import rollouts, UNITS
from lqrfl_ros.analysis.score.scores import (controller_scores, leaderboard, level_passes,
                                             ranked)
from lqrfl_ros.core.control.registry import describe_controller
import numpy as np


def _labels(config):
    return [spec.label for spec in config.controllers]


def _level_positions(config):
    """Return ``{level: [positions of its repetitions in rollouts(config)]}``, in order."""
    positions = {}
    for k, rollout in enumerate(rollouts(config)):
        positions.setdefault(rollout.level, []).append(k)
    return positions


def level_rows(config, results):
    """
    Return the rows of every controller, category and level (see the module docstring).

    A repetition succeeds if it succeeds on every reference; a level passes if more than
    half of its repetitions do (:func:`scores.level_passes`).
    """
    rows = []
    positions = _level_positions(config)
    for j, spec in enumerate(config.controllers):
        batches = [results[(j, i)] for i in range(len(config.references))]
        for level, where in positions.items():
            both = np.logical_and.reduce([batch.success[where] for batch in batches])
            rows.append({
                'controller': spec.label, 'category': level.category,
                'parameter': level.parameter,
                'level': level.index, 'value': level.value, 'unit': UNITS[level.category],
                'success': level_passes(both), 'repetitions': len(where),
                'successes': int(np.count_nonzero(both)),
                'by_reference': {scenario.name: {
                    'successes': int(np.count_nonzero(batch.success[where])),
                    'diverged': int(np.count_nonzero(batch.unstable[where])),
                    'final_error_deg': batch.columns['final_error_deg'][where]}
                    for scenario, batch in zip(config.references, batches)}})
    return rows


def all_scores(config, rows):
    """Return ``{controller: {category: score, 'overall': mean}}``."""
    names = [category.name for category in config.categories]
    return {spec.label: controller_scores(
        [row for row in rows if row['controller'] == spec.label], names)
        for spec in config.controllers}


def _category_settings(category):
    values = [level.value for level in category.levels]
    settings = {'unit': UNITS[category.name], 'levels': len(values),
                'repetitions': category.repetitions}
    if category.name == 'model_inaccuracy':
        settings['parameters'] = {}
        for level in category.levels:
            settings['parameters'].setdefault(level.parameter, []).append(level.value)
        settings['parameters'] = {key: [min(v), max(v)]
                                  for key, v in settings['parameters'].items()}
    else:
        settings['range'] = [min(values), max(values)]
    if category.name == 'perturbation':
        settings.update(duration=category.pulse_duration, start=list(category.pulse_start))
    return settings


def results_json(config, rows, scores, realtime, wall_time, where):
    """Return the ``results.json`` document."""
    return json_ready({
        'score': {'source': config.source, 'scenario': config.scenario.name,
                  'seed': config.seed, 'tau_max': config.tau_max,
                  'rates': {'physics': config.rates.physics, 'control': config.rates.control,
                            'supervisor': config.rates.supervisor},
                  'references': {s.name: {'trajectory': s.trajectory, 'duration': s.duration}
                                 for s in config.references},
                  'success': vars(config.criterion),
                  'controllers': [{'label': spec.label, 'controller': spec.name,
                                   'options': spec.options} for spec in config.controllers],
                  'categories': {c.name: _category_settings(c) for c in config.categories}},
        'wall_time_s': wall_time, 'ran_on': where,
        'scores': scores, 'rows': rows, 'realtime': realtime,
    })


def _success_share(rows, name, category, parameter=None):
    """Return ``(values, share of repetitions that succeed)`` of one controller's levels."""
    chosen = [row for row in rows if row['controller'] == name and row['category'] == category
              and row['parameter'] == parameter]
    return ([row['value'] for row in chosen],
            [row['successes'] / row['repetitions'] for row in chosen])


def plot_category(config, category, rows, realtime, path):
    """Plot the share of successful repetitions against the level, one line per controller."""
    from matplotlib.figure import Figure
    parameters = sorted({level.parameter for level in category.levels},
                        key=lambda p: [level.parameter for level in category.levels].index(p))
    columns = min(len(parameters), 4)
    lines = (len(parameters) + columns - 1) // columns
    width = max(7.0, 3.2 * columns + 2.5)
    fig = Figure(figsize=(width, 2.6 * lines + 0.9))
    axes = fig.subplots(lines, columns, squeeze=False, sharey=True).ravel()
    fig.suptitle(f'{category.name}: share of repetitions that succeed\n(a level passes above '
                 f'the dotted line)', fontsize=10)
    for ax, parameter in zip(axes, parameters):
        for k, spec in enumerate(config.controllers):
            values, share = _success_share(rows, spec.label, category.name, parameter)
            ax.plot(values, share, marker='o', markersize=3, color=f'C{k % 10}',
                    label=spec.label)
        if category.name == 'time_delay':
            for row in realtime:
                k = _labels(config).index(row['controller'])
                if row['value'] is not None:
                    ax.plot([row['value']], [1.0 if row['success'] else 0.0], marker='*',
                            markersize=12, color=f'C{k % 10}', linestyle='none')
        ax.axhline(0.5, color='k', linestyle=':', linewidth=0.8)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(f'{parameter} ({UNITS[category.name]})' if parameter else
                      UNITS[category.name])
        ax.grid(True)
    for ax in axes[len(parameters):]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='center right', fontsize=8)
    fig.tight_layout(rect=(0.0, 0.0, 1.0 - 2.3 / width, 1.0))
    fig.savefig(path, dpi=90)
    return path


def plot_summary(config, scores, path):
    """Plot every score as a grid: a row per controller, best overall first, a column each."""
    from matplotlib.figure import Figure
    names = [category.name for category in config.categories] + ['overall']
    controllers = ranked(scores)
    values = np.array([[scores[label][name] for name in names] for label in controllers])
    fig = Figure(figsize=(1.3 * len(names) + 2.5, 0.45 * len(controllers) + 1.6))
    ax = fig.subplots()
    image = ax.imshow(values, vmin=0.0, vmax=1.0, cmap='viridis', aspect='auto')
    for (i, j), value in np.ndenumerate(values):
        ax.text(j, i, f'{value:.2f}', ha='center', va='center', fontsize=8,
                color='black' if value > 0.6 else 'white')
    ax.set_xticks(range(len(names)), names, fontsize=8, rotation=20, ha='right')
    ax.set_yticks(range(len(controllers)), controllers, fontsize=8)
    ax.set_title(f'Robustness score on the {config.scenario.name} arm (share of levels '
                 'passed)', fontsize=10)
    fig.colorbar(image, ax=ax, fraction=0.04)
    return save_figure(fig, path)


def write_plots(config, rows, scores, realtime, out_dir):
    """Write one plot per category and the summary; return ``{name: path}``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    plots = {category.name: plot_category(config, category, rows, realtime,
                                          out_dir / f'{category.name}.png')
             for category in config.categories}
    plots['summary'] = plot_summary(config, scores, out_dir / 'summary.png')
    return plots


def _levels_text(settings):
    if 'parameters' in settings:
        return ', '.join(f'`{name}` x {lo:g} to {hi:g}'
                         for name, (lo, hi) in settings['parameters'].items())
    text = f'{settings["range"][0]:g} to {settings["range"][1]:g} {settings["unit"]}'
    if 'duration' in settings:
        text += (f', {settings["duration"]:g} s pulses starting between '
                 f'{settings["start"][0]:g} and {settings["start"][1]:g} s')
    return text


def realtime_lines(realtime):
    """Return the lines of the realtime table (none without realtime rows)."""
    if not realtime:
        return []
    lines = ['| controller | reference | level (ms) | modelled delay (ms) | latency p50 / p99 '
             '(ms) | served | final e (deg) | success |', '|---' * 8 + '|']
    for row in realtime:
        lines.append(
            f'| `{row["controller"]}` | {row["reference"]} | {_number(row["value"])} | '
            f'{_number(row["modelled_delay_ms"])} | {_number(row["latency_p50_ms"])} / '
            f'{_number(row["latency_p99_ms"])} | {_number(row["served_pct"])} % | '
            f'{_number(row["final_error_deg"])} | '
            f'{_verdict(row)} |')
    return lines


def failure_lines(config, rows):
    """Return the lines of the table of what the rollouts of each controller did."""
    names = [scenario.name for scenario in config.references]
    lines = ['| controller | ' + ' | '.join(
        f'{name}: succeeded / diverged / median final e (deg)' for name in names) + ' |',
        '|---' * (len(names) + 1) + '|']
    for label in _labels(config):
        mine = [row['by_reference'] for row in rows if row['controller'] == label]
        count = sum(row['repetitions'] for row in rows if row['controller'] == label)
        cells = []
        for name in names:
            errors = np.concatenate([row[name]['final_error_deg'] for row in mine])
            finite = errors[np.isfinite(errors)]
            cells.append(f'{sum(row[name]["successes"] for row in mine)} / '
                         f'{sum(row[name]["diverged"] for row in mine)} of {count} / '
                         f'{_number(float(np.median(finite)) if finite.size else None)}')
        lines.append(f'| `{label}` | ' + ' | '.join(cells) + ' |')
    return lines


def _verdict(row):
    if row['error'] is not None:
        return f'not measured: {row["error"]}'
    return 'yes' if row['success'] else 'no'


def _number(value):
    return 'n/a' if value is None or not np.isfinite(value) else f'{value:.3g}'


def report_markdown(config, rows, data, plots, command=None):
    """Return the text of ``report.md``: the :func:`level_rows`, ``results.json``'s ``data``."""
    settings = data['score']
    lines = report_head('Robustness score', config.description, 'Score', config.source,
                        command)
    lines += [f'- Arm: the `{config.scenario.name}` scenario ({config.scenario.description}); '
              'the controllers are designed on its model and keep it',
              '- References: ' + ', '.join(
                  f'{s.name} ({s.duration:g} s)' for s in config.references),
              f'- Seed {config.seed}; rates: physics {config.rates.physics:g} Hz, control '
              f'{config.rates.control:g} Hz, supervisor {config.rates.supervisor:g} Hz; '
              f'torque limit {config.tau_max:g} N m',
              f'- Wall time: {data["wall_time_s"]:.1f} s on {data["ran_on"]}'
              if data.get('wall_time_s') else None]
    lines = [line for line in lines if line is not None]
    lines += ['', '## Leaderboard', '',
              'Per category the share of its levels passed, overall the mean of the '
              'categories; equal overall scores share a rank.', ''] + leaderboard(
                  [category.name for category in config.categories], data['scores'])
    lines += ['', f'![summary](plots/{Path(plots["summary"]).name})', '',
              '## Success', '', config.criterion.describe()
              + ', on every reference. A level passes if more than half of its repetitions '
              'succeed.', '', 'What the rollouts did, every category and level together:',
              '']
    lines += failure_lines(config, rows)
    lines += ['', '## Categories', '', '| category | levels | repetitions | grid |',
              '|---|---|---|---|']
    for name, category in settings['categories'].items():
        lines.append(f'| {name} | {category["levels"]} | {category["repetitions"]} | '
                     f'{_levels_text(category)} |')
    if data['realtime']:
        lines += ['', '## The delay through the node suite', '',
                  'Each controller below ran the reference once through the node suite in '
                  'realtime: its level is the modelled delay of the arm plus the median '
                  'latency the plant measured from a state to its torque. Measured, so it '
                  'varies from run to run: it is drawn as a star on the delay plot and left '
                  'out of the scores.', ''] + realtime_lines(data['realtime'])
    lines += ['', '## Controllers', '']
    lines += [f'- `{spec.label}`: {describe_controller(spec.name)}'
              + (f'; options {spec.options}' if spec.options else '')
              for spec in config.controllers]
    lines += ['', '## Plots', '']
    for category in config.categories:
        lines += [f'### {category.name}', '',
                  f'![{category.name}](plots/{Path(plots[category.name]).name})', '']
    return '\n'.join(lines).rstrip('\n') + '\n'


def write_outputs(config, results, realtime, out_dir, command=None, wall_time=None,
                  where=None):
    """Write ``results.json``, ``report.md`` and ``plots/``; return ``(paths, data)``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = level_rows(config, results)
    scores = all_scores(config, rows)
    data = results_json(config, rows, scores, realtime, wall_time, where)
    plots = write_plots(config, rows, scores, realtime, out_dir / 'plots')
    results_path = out_dir / 'results.json'
    results_path.write_text(json.dumps(data, indent=1, allow_nan=False) + '\n')
    report = out_dir / 'report.md'
    report.write_text(report_markdown(config, rows, data, plots, command))
    return [report, results_path] + list(plots.values()), data
