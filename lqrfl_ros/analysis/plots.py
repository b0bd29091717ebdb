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


def _save(fig, path):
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
    return _save(fig, path)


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
    return _save(fig, path)


def plot_all(results, out_dir, prefix=''):
    """Write the four figures into ``out_dir``; return their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [plot(results, out_dir / f'{prefix}{name}.png') for name, plot in (
        ('positions', plot_positions), ('velocities', plot_velocities),
        ('torques', plot_torques), ('weights', plot_weights))]
