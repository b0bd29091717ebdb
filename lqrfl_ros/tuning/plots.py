"""The figures of a tuning run: history, parameter importance, tuned ranges and sets."""

from lqrfl_ros.analysis.plots import save_figure
from lqrfl_ros.core.fuzzy.layout import INPUT_SETS
from lqrfl_ros.core.fuzzy.rule_base import OUTPUT_NAMES
from matplotlib.figure import Figure
import numpy as np


def plot_history(histories, path):
    """
    Plot the best training cost so far against the trial, per controller and seed.

    :param histories: ``{controller: {seed: [cost or NaN per trial, in trial order]}}``.
    """
    fig = Figure(figsize=(8, 4))
    ax = fig.subplots()
    for k, (name, by_seed) in enumerate(histories.items()):
        colour = f'C{k}'
        for j, (seed, costs) in enumerate(by_seed.items()):
            values = np.array(costs, dtype=float)
            best = np.fmin.accumulate(np.where(np.isfinite(values), values, np.inf))
            ax.plot(np.arange(1, len(best) + 1), np.where(np.isfinite(best), best, np.nan),
                    color=colour, alpha=0.8, label=name if j == 0 else None)
    ax.set_yscale('log')
    ax.set_xlabel('trial')
    ax.set_ylabel('best training cost so far')
    ax.set_title('optimization history (one line per seed)')
    ax.grid(True, which='both', alpha=0.4)
    ax.legend(loc='best')
    return save_figure(fig, path)


def plot_importance(importances, path):
    """Bar-plot the parameter importances ``{controller: {param: importance}}``."""
    rows = len(importances)
    fig = Figure(figsize=(8, 2.8 * rows))
    axes = np.atleast_1d(fig.subplots(rows, 1, squeeze=False)[:, 0])
    for ax, (name, values) in zip(axes, importances.items()):
        names = list(values)[:12]
        ax.barh(names[::-1], [values[key] for key in names][::-1])
        ax.set_title(f'{name}: parameter importance (PED-ANOVA, mean over seeds)')
        ax.set_xlabel('importance (normalized)')
    return save_figure(fig, path)


def plot_ranges(paper, tuned, path):
    """
    Draw each output's range ``[lo, hi]``: the paper's beside each seed's tuned one.

    :param paper: ``{output: (lo, hi)}``; :param tuned: ``{seed: {output: (lo, hi)}}``.
    """
    fig = Figure(figsize=(8, 1.2 + 0.9 * len(OUTPUT_NAMES)))
    ax = fig.subplots()
    for row, output in enumerate(OUTPUT_NAMES):
        rows = [('paper', paper[output], 'k')] + [
            (f'seed {seed}', ranges[output], 'C0') for seed, ranges in tuned.items()]
        for j, (_, (lo, hi), colour) in enumerate(rows):
            y = row + 0.8 * j / max(len(rows), 1)
            ax.plot([lo, hi], [y, y], color=colour, lw=3, solid_capstyle='butt')
    ax.set_yticks(np.arange(len(OUTPUT_NAMES)) + 0.35, OUTPUT_NAMES)
    ax.set_xscale('log')
    ax.set_xlabel('output range [lo, hi] (log scale); black: Table 3, blue: tuned, per seed')
    ax.set_title("LQR-FL output ranges: the paper's and the tuned ones")
    ax.grid(True, which='both', axis='x', alpha=0.4)
    return save_figure(fig, path)


def plot_sets(rule_bases, path):
    """Draw the membership functions of each rule base ``{label: RuleBase}``, per variable."""
    variables = [var.name for var in next(iter(rule_bases.values())).inputs] + list(
        OUTPUT_NAMES)
    fig = Figure(figsize=(10, 2.0 * len(variables)))
    axes = fig.subplots(len(variables), 1, squeeze=False)[:, 0]
    for k, (label, rule_base) in enumerate(rule_bases.items()):
        by_name = {var.name: var for var in rule_base.inputs + rule_base.outputs}
        for ax, name in zip(axes, variables):
            var = by_name[name]
            x = np.linspace(var.lo, var.hi, 401)
            for j, fuzzy_set in enumerate(var.sets):
                ax.plot(x, fuzzy_set.mf(x), color=f'C{k}', ls='-' if k == 0 else '--',
                        label=label if j == 0 else None)
            ax.set_ylabel(name)
    axes[0].legend(loc='upper right')
    axes[0].set_title(f'membership functions ({", ".join(INPUT_SETS)}; S, M, B)')
    return save_figure(fig, path)


def plot_front(results, objectives, path):
    """
    Draw one scenario's fronts, one panel per stratum, with the compared points on them.

    :param results: the ``pareto`` entries of one scenario (``front.pareto_results``).
    :param objectives: the two objective names, x then y.
    """
    first, second = objectives
    columns = min(3, len(results))
    rows = -(-len(results) // columns)
    fig = Figure(figsize=(4.6 * columns, 4.0 * rows))
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    markers = 'osD^vP*X'
    for ax, result in zip(axes, results):
        x = [row[first] for row in result['front']]
        y = [row[second] for row in result['front']]
        ax.step(x, y, where='post', color='0.4', lw=1.0)
        ax.plot(x, y, 'o', color='0.4', ms=3, label='fixed-weight front')
        for k, row in enumerate(result['points']):
            if row['verdict'] is None:
                continue
            ax.plot(row[first], row[second], markers[k % len(markers)], color=f'C{k}',
                    ms=7, label=f'{row["label"]} ({row["verdict"]})')
        ax.set_title(f'{result["scenario"]}, {result["stratum"]}', fontsize=9)
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xlabel(f'{first} (mean over the arms)')
        ax.set_ylabel(f'{second} (mean over the arms)')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(loc='best', fontsize=6)
    for ax in axes[len(results):]:
        ax.set_visible(False)
    return save_figure(fig, path)
