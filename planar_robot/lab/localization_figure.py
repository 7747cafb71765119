"""The localization figure: truth, dead reckoning and localized paths, and their errors in time.

Left, the room and the three paths; right, the position (m) and heading (deg) errors against
the truth over time, with the goals as lines.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np
from numpy.typing import ArrayLike

from planar_robot.lab import drawing
from planar_robot.lab.drawing import ROBOT_COLOR, PathLike

__all__ = ['DEAD_RECKONING_COLOR', 'LOCALIZED_COLOR', 'TRUTH_COLOR', 'render_localization']

TRUTH_COLOR = 'k'
DEAD_RECKONING_COLOR = ROBOT_COLOR
LOCALIZED_COLOR = 'tab:blue'


def render_localization(truth: ArrayLike, reckoned: ArrayLike, localized: ArrayLike,
                        reckoned_t: ArrayLike, reckoned_err: ArrayLike,
                        localized_t: ArrayLike, localized_err: ArrayLike, path: PathLike, *,
                        segments: ArrayLike | None = None, frame: str = 'map',
                        goals: tuple[float, float] | None = None) -> Path:
    """Draw the figure to ``path``.

    Poses ``(M_k, 3)`` in ``frame`` (m, rad); ``*_t`` ``(M_k,)`` s; ``*_err`` ``(M_k, 2)``
    [position m, heading deg]; ``segments`` ``(K, 2, 2)`` m; ``goals`` (m, deg): worst bounds.
    """
    paths = [np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in (truth, reckoned,
                                                                      localized)]
    fig = Figure(figsize=(12.0, 5.6), dpi=drawing.DPI, layout='constrained')
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.1, 1.0))
    ax = fig.add_subplot(grid[:, 0])
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.4)
    if segments is not None:
        drawing.draw_room(ax, drawing.check_segments(segments))
    styles = (('truth (ground_truth)', TRUTH_COLOR, '-', 2.2),
              ('dead reckoning (odom)', DEAD_RECKONING_COLOR, '--', 1.4),
              ('localized (map -> odom -> base_link)', LOCALIZED_COLOR, '-', 1.2))
    for p, (label, color, style, lw) in zip(paths, styles):
        if p.size:
            ax.plot(p[:, 0], p[:, 1], style, color=color, lw=lw, label=label)
            ax.plot(p[-1, 0], p[-1, 1], 'o', ms=5.0, color=color)
    if paths[0].size:
        ax.plot(paths[0][0, 0], paths[0][0, 1], 'o', ms=8.0, mfc='tab:green', mec='k',
                label='start')
    drawing.labels(ax, frame, 'Truth, dead reckoning and the localizer over the room')
    ax.legend(loc='best', fontsize='small')
    series = ((np.asarray(reckoned_t, dtype=np.float64),
               np.asarray(reckoned_err, dtype=np.float64).reshape(-1, 2),
               'dead reckoning', DEAD_RECKONING_COLOR, '--'),
              (np.asarray(localized_t, dtype=np.float64),
               np.asarray(localized_err, dtype=np.float64).reshape(-1, 2),
               'localized', LOCALIZED_COLOR, '-'))
    for row, (unit, title) in enumerate((('m', 'position error'), ('deg', 'heading error'))):
        axe = fig.add_subplot(grid[row, 1])
        axe.grid(True, alpha=0.4)
        for t, err, label, color, style in series:
            axe.plot(t, err[:, row], style, color=color, lw=1.2, label=label)
        if goals is not None:
            axe.axhline(goals[row], color='tab:green', lw=0.8, ls=':',
                        label=f'goal: worst {goals[row]:g} {unit}')
        axe.set_yscale('symlog', linthresh=0.01 if row == 0 else 0.1)
        axe.set_ylim(bottom=0.0)
        axe.set_ylabel(f'{title} [{unit}]')
        axe.set_xlabel('time [s]')
        axe.legend(loc='best', fontsize='small')
    return drawing.save(fig, path)
