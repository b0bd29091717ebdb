"""
The arm following its reference, as an animated GIF (``arm.gif`` beside the plots).

Each run of a comparison is drawn as links and joints from the same forward kinematics as
the live visualizer (``core/arm/drawing``), over the reference as a dashed ghost, with the
hand's trail of the last second. A run longer than ``max_seconds`` is played faster, so the
file stays small whatever the run's length.
"""

from pathlib import Path

from lqrfl_ros.core.arm.drawing import link_points, reach
from lqrfl_ros.core.arm.dynamics import ArmParams
from matplotlib.animation import FuncAnimation, PillowWriter
# Figure without pyplot renders with Agg and needs no display (robots, CI).
from matplotlib.figure import Figure
import numpy as np

FPS = 12
MAX_SECONDS = 10.0
TRAIL_SECONDS = 1.0
COLORS = ('tab:blue', 'tab:orange', 'tab:green', 'tab:red')


def frame_indices(t, fps=FPS, max_seconds=MAX_SECONDS):
    """
    Return the sample indices of ``t`` (s, increasing) shown as the animation's frames.

    Frames are ``1 / fps`` apart in the run's time, or further apart when the run is longer
    than ``max_seconds``, so that there are at most ``fps * max_seconds`` of them.
    """
    t = np.asarray(t, dtype=float)
    span = t[-1] - t[0]
    count = max(int(min(span, max_seconds) * fps), 1) + 1
    times = np.linspace(t[0], t[-1], count)
    return np.minimum(np.searchsorted(t, times), len(t) - 1)


def write_arm_gif(results, path, params=None, fps=FPS, max_seconds=MAX_SECONDS):
    """
    Write the animation of ``results`` (``{label: SimResult}`` on one reference) to ``path``.

    The reference drawn is the first run's; every run must share its time base.
    """
    params = params if params is not None else ArmParams()
    runs = list(results.items())
    first = runs[0][1]
    frames = frame_indices(first.t, fps, max_seconds)
    size = 1.1 * reach(params)
    fig = Figure(figsize=(4.0, 4.0), dpi=72)
    ax = fig.add_axes((0.02, 0.02, 0.96, 0.96))
    ax.set_xlim(-size, size)
    ax.set_ylim(-size, size)
    ax.set_aspect('equal')
    ax.set_xticks([])
    ax.set_yticks([])
    angles = np.linspace(0.0, 2.0 * np.pi, 97)
    ax.plot(reach(params) * np.sin(angles), reach(params) * np.cos(angles), color='0.85', lw=1)
    ghost_points = link_points(params, first.q_ref)
    # On top, thin: a run that tracks well would hide it otherwise.
    (ghost,) = ax.plot([], [], '--o', color='0.2', lw=1, ms=3, zorder=3, label='reference')
    arms, trails, hands = [], [], []
    for number, (label, result) in enumerate(runs):
        color = COLORS[number % len(COLORS)]
        arms.append(ax.plot([], [], '-o', color=color, lw=3, ms=5, label=label)[0])
        trails.append(ax.plot([], [], '-', color=color, lw=1, alpha=0.6)[0])
        hands.append(link_points(params, result.q)[:, 2])
    clock = ax.text(0.03, 0.95, '', transform=ax.transAxes, va='top')
    ax.legend(loc='lower right', fontsize=8, frameon=False)
    step = float(np.median(np.diff(first.t))) if len(first.t) > 1 else 1.0
    trail_samples = max(int(TRAIL_SECONDS / step), 1)

    def draw(k):
        ghost.set_data(ghost_points[k, :, 0], ghost_points[k, :, 1])
        for arm, trail, hand, (_, result) in zip(arms, trails, hands, runs):
            points = link_points(params, result.q[k])
            arm.set_data(points[:, 0], points[:, 1])
            recent = hand[max(k - trail_samples, 0):k + 1]
            trail.set_data(recent[:, 0], recent[:, 1])
        clock.set_text(f't = {first.t[k]:.2f} s')
        return [ghost, *arms, *trails, clock]

    path = Path(path)
    animation = FuncAnimation(fig, draw, frames=frames.tolist(), blit=False)
    animation.save(path, writer=PillowWriter(fps=fps))
    return path
