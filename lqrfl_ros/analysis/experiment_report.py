"""
The write-up of an experiment: ``report.md``, ``results.json`` and per-scenario plots.

``report.md`` has one table per scenario with every controller side by side and the best
value of each column in bold, links to the plots and a generated summary of who won
what. ``results.json`` holds every metric of every run, NaN written as ``null``.
"""

from dataclasses import dataclass
import json
import math
from pathlib import Path

from lqrfl_ros.analysis.experiment import RECOVERY_BAND_DEG
from lqrfl_ros.analysis.json_data import json_ready
from lqrfl_ros.analysis.plots import plot_errors, plot_positions, plot_torques, plot_weights
from lqrfl_ros.analysis.report_head import report_head
from lqrfl_ros.analysis.workers import process_pool
from lqrfl_ros.core.control.registry import describe_controller, get_controller
import numpy as np

PLOTS = (('tracking', plot_positions), ('errors', plot_errors), ('torques', plot_torques),
         ('weights', plot_weights))


@dataclass(frozen=True)
class Column:
    """A report column: ``value(metrics) -> float or None``; ``better`` 'min', 'max', None."""

    header: str
    value: object
    better: str = 'min'


def _get(*keys):
    def value(metrics):
        for key in keys:
            if not isinstance(metrics, dict) or metrics.get(key) is None:
                return None
            metrics = metrics[key]
        return metrics
    return value


def _slower_settling(metrics):
    times = [_get('step', joint, 'ts')(metrics) for joint in ('joint1', 'joint2')]
    if any(t is None for t in times):
        return None
    return max(times)


STEP_COLUMNS = (
    Column('ts1 (s)', _get('step', 'joint1', 'ts')),
    Column('ts2 (s)', _get('step', 'joint2', 'ts')),
    Column('OS1 (%)', _get('step', 'joint1', 'overshoot_pct')),
    Column('OS2 (%)', _get('step', 'joint2', 'overshoot_pct')),
)
DISTURBANCE_COLUMNS = (
    Column('pulse dev. (deg)', _get('disturbance', 'peak_deviation_deg')),
    Column('recovery (s)', _get('disturbance', 'recovery_s')),
)
ERROR_COLUMNS = (
    Column('RMS e (deg)', _get('rms_error_deg_overall')),
)
# The largest error of a step is the step itself: shown for the other references only.
PEAK_ERROR_COLUMNS = (
    Column('max e (deg)', _get('max_error_deg_overall')),
)
TRACKING_COLUMNS = (
    Column('IAE (rad s)', lambda m: sum(m['iae'])),
    Column('ITAE (rad s^2)', lambda m: sum(m['itae'])),
    Column('energy (N^2 m^2 s)', _get('control_energy')),
    Column('peak tau (N m)', lambda m: max(m['peak_torque'])),
    Column('sat. (%)', _get('saturation_pct'), None),
    Column('min zeta', _get('stability', 'design', 'min_damping_ratio'), 'max'),
    Column('unstable', _get('stability', 'design', 'unstable_updates')),
    Column('min zeta arm', _get('stability', 'arm', 'min_damping_ratio'), 'max'),
    Column('unstable arm', _get('stability', 'arm', 'unstable_updates')),
)

LEGEND = f"""\
Columns: `ts`, `OS` settling time (2 % band) and overshoot per joint of a step (n/a:
not settled within the run); `pulse dev.` the largest joint deviation from the same
controller's undisturbed run and `recovery` the time from the end of the pulse until
that deviation stays within {RECOVERY_BAND_DEG} deg; `RMS e`, `max e` the tracking error
`q_ref - q` over both joints (no `max e` for a step, where it is the step itself); `IAE`,
`ITAE` summed over the joints; `energy` the integral of `tau^T tau`; `sat.` the share of
samples with a torque at the limit; `min zeta` the least damping ratio of `A - B K` over
every gain update on the model it was designed for and `unstable` the updates unstable
there; `... arm` the same on the simulated arm's Jacobian about the reference at each
update (frozen-time; n/a for computed torque, whose law is not `-K (x - x_ref)`). Bold:
the best value of the column."""


def _format(value):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    if isinstance(value, int):
        return str(value)
    return f'{value:.0f}' if abs(value) >= 1000.0 else f'{value:.3g}'


def _finite(value):
    return value is not None and math.isfinite(value)


def columns_for(scenario):
    """Return the report columns of ``scenario``: step and pulse ones where they apply."""
    is_step = scenario.trajectory.get('type') == 'step'
    pulse = DISTURBANCE_COLUMNS if scenario.disturbance is not None else ()
    return ((STEP_COLUMNS if is_step else ()) + pulse + ERROR_COLUMNS
            + (() if is_step else PEAK_ERROR_COLUMNS) + TRACKING_COLUMNS)


def _best(values, better):
    """Return the best finite value of ``values`` (None if there is none)."""
    finite = [value for value in values if _finite(value)]
    if not finite or better is None:
        return None
    return min(finite) if better == 'min' else max(finite)


def scenario_table(scenario, runs):
    """Return the Markdown table of ``scenario``: one row per run, best values in bold."""
    columns = columns_for(scenario)
    values = [[None if run.error else column.value(run.metrics) for column in columns]
              for run in runs]
    best = [_format(_best([row[i] for row in values], column.better))
            for i, column in enumerate(columns)]
    lines = ['| controller | ' + ' | '.join(column.header for column in columns) + ' |',
             '|---|' + '---|' * len(columns)]
    for run, row in zip(runs, values):
        if run.error:
            lines.append(f'| {run.controller} | failed: {run.error} |' + ' |' * (len(row) - 1))
            continue
        cells = [_format(value) for value in row]
        cells = [f'**{cell}**' if cell == best[i] and cell != 'n/a' else cell
                 for i, cell in enumerate(cells)]
        lines.append(f'| {run.controller} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def _leaders(runs, value):
    """
    Return ``(tied, best, other, second)`` by the lowest ``value``, or None.

    ``tied`` are the runs whose value prints like the best one; ``other`` is the best of
    the rest (None if there is no rest) and ``second`` its value.
    """
    scored = sorted((value(run.metrics), index) for index, run in enumerate(runs)
                    if not run.error and _finite(value(run.metrics)))
    if not scored:
        return None
    best = scored[0][0]
    tied = [runs[index] for score, index in scored if _format(score) == _format(best)]
    rest = scored[len(tied):]
    if not rest:
        return tied, best, None, None
    return tied, best, runs[rest[0][1]], rest[0][0]


def _lead_text(what, unit, found):
    tied, best, other, second = found
    names = ' = '.join(f'**{run.controller}**' for run in tied)
    text = f'{what}: {names} ({_format(best)} {unit}'
    if other is None:
        return text + ')'
    below = f'{_format(100.0 * (second - best) / second)} % below ' if second > 0.0 else ''
    return text + f', {below}the next, {other.controller} at {_format(second)} {unit})'


def _by_scenario(runs):
    grouped = {}
    for run in runs:
        grouped.setdefault(run.scenario, []).append(run)
    return grouped


def fuzzy_pairs(controllers):
    """
    Return ``(fuzzy label, fixed label)`` pairs: LQR-FL against LQR, and its mean weights.

    A fuzzy-tuned design pairs with the plain LQR of the same model and the same options
    among ``controllers`` (the experiment's ControllerSpecs), the paper's claim, and with
    the LQR on its own time-average weights (``lqr_flmean``), what the adaptation adds;
    a fuzzy-tuned LQI with the plain LQI likewise.
    """
    def key(spec):
        entry = get_controller(spec.name)
        return (entry.model, entry.integral, entry.weights_of,
                tuple(sorted(spec.options.items())))
    fixed = {key(spec): spec.label for spec in controllers
             if get_controller(spec.name).model and not get_controller(spec.name).supervised}
    pairs = []
    for spec in controllers:
        if get_controller(spec.name).supervised:
            model, integral, _, options = key(spec)
            pairs += [(spec.label, fixed[k]) for k in ((model, integral, None, options),
                                                       (model, integral, spec.name, options))
                      if k in fixed]
    return tuple(pairs)


def summary(runs, controllers):
    """Return the generated summary: per-scenario winners, LQR-FL against LQR, stability."""
    lines = []
    wins = {}
    for scenario, group in _by_scenario(runs).items():
        leads = []
        for what, unit, value in (('lowest RMS error', 'deg', _get('rms_error_deg_overall')),
                                  ('fastest settling of the slower joint', 's',
                                   _slower_settling),
                                  ('least control energy', 'N^2 m^2 s',
                                   _get('control_energy'))):
            found = _leaders(group, value)
            if found is None:
                continue
            leads.append(_lead_text(what, unit, found))
            if what == 'lowest RMS error':
                for run in found[0]:
                    wins[run.controller] = wins.get(run.controller, 0) + 1
        lines.append(f'- **{scenario}**: ' + '; '.join(leads) + '.')
    if wins:
        ranking = ', '.join(f'{name} {count}' for name, count in
                            sorted(wins.items(), key=lambda item: -item[1]))
        lines.append(f'- Lowest RMS error, scenarios won: {ranking}.')
    lines += _fuzzy_lines(runs, fuzzy_pairs(controllers)) + _stability_lines(runs)
    failed = [f'{run.controller} on {run.scenario}' for run in runs if run.error]
    if failed:
        lines.append(f'- Failed runs: {", ".join(failed)} (see the tables).')
    return '\n'.join(lines)


def _fuzzy_lines(runs, pairs):
    """Return how LQR-FL compares with LQR of the same model, scenario by scenario."""
    lines = []
    rms = _get('rms_error_deg_overall')
    for fuzzy, plain in pairs:
        ratios = []
        for group in _by_scenario(runs).values():
            pair = {run.controller: run for run in group if not run.error}
            if fuzzy in pair and plain in pair and _finite(rms(pair[plain].metrics)) \
                    and rms(pair[plain].metrics) > 0.0:
                ratios.append(rms(pair[fuzzy].metrics) / rms(pair[plain].metrics))
        if ratios:
            better = sum(ratio < 1.0 for ratio in ratios)
            lines.append(f'- {fuzzy} against {plain}: lower RMS error in {better} of '
                         f'{len(ratios)} scenarios; median ratio {np.median(ratios):.2f}.')
    return lines


def _stability_lines(runs):
    lines = []
    for where, text in (('design', 'on the model it was designed for'),
                        ('arm', "on the simulated arm's linearization")):
        value = _get('stability', where, 'unstable_updates')
        flagged = [f'{run.controller} on {run.scenario} ({value(run.metrics)})'
                   for run in runs if not run.error and value(run.metrics)]
        lines.append(f'- Unstable gain updates {text}: '
                     + (', '.join(flagged) if flagged else 'none') + '.')
    return lines


def results_json(experiment, runs):
    """Return the ``results.json`` document: the experiment's settings and every run."""
    return json_ready({
        'experiment': {'source': experiment.source, 'seed': experiment.seed,
                       'tau_max': experiment.tau_max,
                       'rates': {'physics': experiment.rates.physics,
                                 'control': experiment.rates.control,
                                 'supervisor': experiment.rates.supervisor},
                       'arm': experiment.model_params.as_dict()},
        'runs': [{'controller': run.controller, 'scenario': run.scenario,
                  'metrics': run.metrics, 'wall_time_s': run.wall_time, 'error': run.error}
                 for run in runs],
    })


def plot_scenario(scenario, traces, out_dir):
    """Write the plots of one scenario's ``{controller: SimResult}``; return kind -> path."""
    # Controllers without LQR weights (the baselines) log NaN ones: leave them out there.
    weighted = {name: trace for name, trace in traces.items() if np.any(np.isfinite(trace.r))}
    written = {}
    for kind, plot in PLOTS:
        series = weighted if kind == 'weights' else traces
        if series:
            written[kind] = plot(series, Path(out_dir) / f'{scenario}_{kind}.png')
    return written


def write_plots(runs, out_dir, jobs=1):
    """Write every scenario's plots into ``out_dir`` on ``jobs`` processes."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    traces = {}
    for run in runs:
        if run.trace is not None:
            traces.setdefault(run.scenario, {})[run.controller] = run.trace
    if jobs == 1:
        return {name: plot_scenario(name, group, out_dir) for name, group in traces.items()}
    with process_pool(jobs) as pool:
        futures = {name: pool.submit(plot_scenario, name, group, out_dir)
                   for name, group in traces.items()}
        return {name: future.result() for name, future in futures.items()}


def report_markdown(experiment, runs, plots, command=None, wall_time=None):
    """Return the text of ``report.md``; ``plots`` maps scenario -> kind -> path."""
    rates = experiment.rates
    limit = 'none' if experiment.tau_max is None else f'{experiment.tau_max:g} N m'
    lines = report_head('LQR-FL experiment', experiment.description, 'Experiment',
                        experiment.source, command)
    lines += [f'- Rates: physics {rates.physics:g} Hz, control {rates.control:g} Hz, '
              f'supervisor {rates.supervisor:g} Hz; torque limit {limit}; '
              f'noise seed {experiment.seed}',
              f'- Wall time: {wall_time:.1f} s for {len(runs)} runs' if wall_time else None,
              '', '## Controllers', '']
    lines = [line for line in lines if line is not None]
    lines += [f'- `{spec.label}`: {describe_controller(spec.name)}'
              + (f'; options {spec.options}' if spec.options else '')
              for spec in experiment.controllers]
    lines += ['', '## Summary', '', summary(runs, experiment.controllers), '', '## Results', '',
              LEGEND]
    groups = _by_scenario(runs)
    for scenario in experiment.scenarios:
        if scenario.name not in groups:
            continue
        lines += ['', f'### {scenario.name}', '',
                  f'{scenario.description} ({scenario.duration:g} s).', '',
                  scenario_table(scenario, groups[scenario.name])]
        links = [f'[{kind}]({Path(path).parent.name}/{Path(path).name})'
                 for kind, path in plots.get(scenario.name, {}).items()]
        if links:
            lines += ['', 'Plots: ' + ', '.join(links) + '.']
    return '\n'.join(lines) + '\n'


def write_report(experiment, runs, out_dir, command=None, wall_time=None, jobs=1):
    """Write ``report.md``, ``results.json`` and ``plots/`` into ``out_dir``; return paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    plots = write_plots(runs, out_dir / 'plots', jobs)
    report = out_dir / 'report.md'
    report.write_text(report_markdown(experiment, runs, plots, command, wall_time))
    results = out_dir / 'results.json'
    results.write_text(json.dumps(results_json(experiment, runs), indent=2,
                                  allow_nan=False) + '\n')
    return [report, results] + [path for kinds in plots.values() for path in kinds.values()]
