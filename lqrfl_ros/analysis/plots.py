"""PNG figures of closed-loop runs, in the manner of the paper's Figure 7."""

from pathlib import Path

# Figure without pyplot renders with Agg and needs no display (robots, CI).
from matplotlib.figure import Figure
import numpy as np

JOINTS = ('joint 1', 'joint 2')


def _figure(title, rows):
    fig = Figure(figsize=(8, 2.6 * rows))
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)
    fig.suptitle(title)
    axes[-1, 0].set_xlabel('time (s)')
    return fig, axes[:, 0]


def save_figure(fig, path):
    """Lay out ``fig`` and write it to ``path`` as PNG; return the path."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def _plot_joints(results, path, title, series, unit, reference=None):
    """Plot ``series(result)[:, joint]`` of every run per joint, optionally a reference."""
    fig, axes = _figure(title, 2)
    for joint, ax in enumerate(axes):
        if reference is not None:
            first = next(iter(results.values()))
            ax.plot(first.t, reference(first)[:, joint], 'k--', label='reference')
        for name, result in results.items():
            ax.plot(result.t, series(result)[:, joint], label=name)
        ax.set_ylabel(f'{JOINTS[joint]} ({unit})')
        ax.grid(True)
        ax.legend(loc='best')
    return save_figure(fig, path)


def plot_positions(results, path):
    """Plot the joint angles of every run against the reference (deg)."""
    return _plot_joints(results, path, 'Joint positions', lambda r: np.degrees(r.q), 'deg',
                        reference=lambda r: np.degrees(r.q_ref))


def plot_velocities(results, path):
    """Plot the joint rates of every run (deg/s)."""
    return _plot_joints(results, path, 'Joint velocities', lambda r: np.degrees(r.x[:, 2:]),
                        'deg/s')


def plot_torques(results, path):
    """Plot the commanded joint torques of every run (N m)."""
    return _plot_joints(results, path, 'Joint torques', lambda r: r.tau, 'N m')


def plot_errors(results, path):
    """Plot the tracking error ``q_ref - q`` of every run (deg)."""
    return _plot_joints(results, path, 'Tracking error q_ref - q',
                        lambda r: np.degrees(r.q_ref - r.q), 'deg')


def plot_weights(results, path):
    """Plot the LQR weights q1..q4 and r over time of every run."""
    labels = ('q1', 'q2', 'q3', 'q4', 'r')
    fig, axes = _figure('LQR weights Q = diag(q1..q4), R = r I', len(labels))
    for index, ax in enumerate(axes):
        for name, result in results.items():
            series = result.r if index == 4 else result.q_diag[:, index]
            ax.plot(result.t, series, label=name)
        ax.set_ylabel(labels[index])
        ax.grid(True)
        ax.legend(loc='upper right')
    return save_figure(fig, path)


def plot_all(results, out_dir, prefix=''):
    """Write the four figures into ``out_dir``; return their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [plot(results, out_dir / f'{prefix}{name}.png') for name, plot in (
        ('positions', plot_positions), ('velocities', plot_velocities),
        ('torques', plot_torques), ('weights', plot_weights))]


def _grid(count, title, width=11.0, height=2.4):
    """Return a figure with ``count`` panels in two columns and its flat axes."""
    rows = (count + 1) // 2
    fig = Figure(figsize=(width, height * rows))
    axes = fig.subplots(rows, 2, sharex=True, squeeze=False).ravel()
    fig.suptitle(title)
    for ax in axes[count:]:
        ax.set_visible(False)
    return fig, axes[:count]


def plot_overlay(panels, path, title, dpi=80):
    """
    Overlay sampled responses on the nominal one, one panel per controller.

    ``panels`` maps a panel title to ``(samples, nominal)``: ``samples`` a list of
    ``(t, q)`` (q in rad, (n, 2)) drawn thin, ``nominal`` ``(t, q, q_ref)`` drawn bold with
    the reference dashed, as MATLAB's ``stepplot`` of ``usample`` draws an uncertain model.
    """
    fig, axes = _grid(len(panels), title)
    for ax, (name, (samples, nominal)) in zip(axes, panels.items()):
        for t, q in samples:
            ax.plot(t, np.degrees(q[:, 0]), color='C0', alpha=0.25, linewidth=0.6)
            ax.plot(t, np.degrees(q[:, 1]), color='C1', alpha=0.25, linewidth=0.6)
        t, q, q_ref = nominal
        ax.plot(t, np.degrees(q_ref), 'k--', linewidth=0.8)
        ax.plot(t, np.degrees(q[:, 0]), color='navy', linewidth=1.6, label='joint 1 nominal')
        ax.plot(t, np.degrees(q[:, 1]), color='darkred', linewidth=1.6,
                label='joint 2 nominal')
        ax.set_title(name, fontsize=9)
        ax.set_ylabel('angle (deg)')
        ax.grid(True)
    axes[0].legend(loc='best', fontsize=7)
    for ax in axes[-2:]:
        ax.set_xlabel('time (s)')
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    return path


def plot_ecdf(values, path, title, xlabel):
    """Plot the empirical CDF of each series of ``values`` (name -> 1-D array), log x."""
    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    for name, series in values.items():
        series = np.sort(np.asarray(series, dtype=float))
        finite = series[np.isfinite(series)]
        if finite.size:
            ax.step(finite, np.arange(1, finite.size + 1) / series.size, where='post',
                    label=name)
    ax.set_xscale('log')
    ax.set_xlabel(xlabel)
    ax.set_ylabel('share of samples')
    ax.set_title(title)
    ax.grid(True, which='both')
    ax.legend(loc='lower right', fontsize=8)
    return save_figure(fig, path)


def plot_boxes(metrics, path, title):
    """
    Box plots of several metrics, the controllers side by side.

    ``metrics`` maps a metric's label to ``{controller: values}``; non-finite values
    (failed samples) are left out.
    """
    fig = Figure(figsize=(11, 2.8 * len(metrics)))
    axes = fig.subplots(len(metrics), 1, squeeze=False)[:, 0]
    fig.suptitle(title)
    for ax, (label, series) in zip(axes, metrics.items()):
        data = [np.asarray(values, dtype=float) for values in series.values()]
        ax.boxplot([values[np.isfinite(values)] for values in data], whis=(5, 95),
                   showfliers=True, flierprops={'markersize': 2})
        ax.set_xticks(range(1, len(series) + 1), list(series), fontsize=8)
        ax.set_ylabel(label)
        if all(np.all(values[np.isfinite(values)] > 0.0) for values in data):
            ax.set_yscale('log')
        ax.grid(True, axis='y')
    return save_figure(fig, path)
