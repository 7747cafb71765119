"""Benchmark: the motion GIF, drawn by blitting (``animation.render_animation``) vs FuncAnimation.

``render_animation`` draws what stays once and, for each frame, only what moves on a copy of
it. matplotlib's own ``FuncAnimation`` saved with ``PillowWriter`` (``blit`` does not apply when
saving) draws the whole figure for every frame. Both draw the same scene: the survey-like
motion (a 2 m circle in 11 s at 50 Hz), 110 scans of 361 points, the lab room, 60 frames.
Times are the best of a few rounds of process CPU time; the ratio is what the hand-rolled
blitting in ``lab/animation.py`` is kept for.
"""

from __future__ import annotations

from pathlib import Path
import tempfile
import time

from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.figure import Figure
import numpy as np

from planar_robot.lab import animation
from planar_robot.room import load_room

ROUNDS = 3
FRAMES = 60
ROOM = Path(__file__).resolve().parents[1] / 'data' / 'room.yaml'


def scene() -> tuple[np.ndarray, np.ndarray, list[tuple[float, np.ndarray]], np.ndarray]:
    """Times (s), poses (M, 3), scans ``(t, (361, 2) points)`` and room segments (K, 2, 2)."""
    t = np.arange(551) * 0.02
    a = t * 2.0 * np.pi / 11.0
    poses = np.stack([5.0 + 2.0 * np.cos(a), -7.0 + 2.0 * np.sin(a), a + np.pi / 2], axis=1)
    beams = np.linspace(-np.pi / 2, np.pi / 2, 361)
    scans = []
    for k in range(110):
        i = 5 * k
        r = 2.0 + 0.3 * np.sin(beams * 3 + k)
        heading = poses[i, 2] + beams
        scans.append((float(t[i]), np.stack([poses[i, 0] + r * np.cos(heading),
                                             poses[i, 1] + r * np.sin(heading)], axis=1)))
    return t, poses, scans, load_room(ROOM).segments


def func_animation(t: np.ndarray, poses: np.ndarray, scans: list, segments: np.ndarray,
                   out: Path) -> None:
    """The same scene with matplotlib's FuncAnimation + PillowWriter (a full draw per frame)."""
    fig = Figure(figsize=(4.5, 4.5), dpi=80, layout='constrained')
    ax = fig.add_subplot()
    ax.set_aspect('equal', adjustable='box')
    for seg in segments:
        ax.plot(seg[:, 0], seg[:, 1], '-', color='0.3', lw=1.0)
    scan_t = np.array([s for s, _ in scans])
    clouds = [c for _, c in scans]
    swept = np.concatenate(clouds)
    ends = np.cumsum([c.shape[0] for c in clouds])
    every = np.concatenate([poses[:, :2], swept, segments.reshape(-1, 2)])
    ax.set_xlim(every[:, 0].min() - 0.5, every[:, 0].max() + 0.5)
    ax.set_ylim(every[:, 1].min() - 0.5, every[:, 1].max() + 0.5)
    (trail_pts,) = ax.plot([], [], '.', ms=1.5, color='0.7')
    (scan,) = ax.plot([], [], '.', ms=2.5, color='tab:orange')
    (trail,) = ax.plot([], [], '-', lw=1.5)
    (robot,) = ax.plot([], [], 'o', ms=9.0, mec='k')
    heading = ax.quiver([poses[0, 0]], [poses[0, 1]], [1.0], [0.0], angles='xy',
                        scale_units='xy', scale=1.0 / 0.4, width=0.008)
    frames = animation.animation_frames(t, FRAMES)

    def draw(i: int) -> None:
        k = int(np.searchsorted(scan_t, t[i], side='right')) - 1
        scan.set_data(clouds[k][:, 0], clouds[k][:, 1])
        before = swept[: ends[k - 1]] if k >= 1 else swept[:0]
        trail_pts.set_data(before[:, 0], before[:, 1])
        trail.set_data(poses[: i + 1, 0], poses[: i + 1, 1])
        robot.set_data([poses[i, 0]], [poses[i, 1]])
        heading.set_offsets([[poses[i, 0], poses[i, 1]]])
        heading.set_UVC([np.cos(poses[i, 2])], [np.sin(poses[i, 2])])
        ax.set_title(f'Robot motion, t = {t[i] - t[0]:5.2f} s')

    FuncAnimation(fig, draw, frames=frames).save(out, writer=PillowWriter(fps=10))


def best_cpu(run) -> float:
    """The least process CPU time (s) of ``ROUNDS`` calls of ``run``."""
    best = float('inf')
    for _ in range(ROUNDS):
        start = time.process_time()
        run()
        best = min(best, time.process_time() - start)
    return best


def main() -> None:
    t, poses, scans, segments = scene()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        blit = best_cpu(lambda: animation.render_animation(
            t, poses, out / 'blit.gif', max_frames=FRAMES, scans=scans, segments=segments))
        full = best_cpu(lambda: func_animation(t, poses, scans, segments, out / 'full.gif'))
    print(f'motion GIF, {FRAMES} frames, {len(scans)} scans of 361 points (best of {ROUNDS}, '
          'process CPU):')
    print(f'  animation.render_animation (blitting)      {blit:6.2f} s')
    print(f'  FuncAnimation + PillowWriter (full draws)  {full:6.2f} s')
    print(f'  ratio: {full / blit:.1f}x')


if __name__ == '__main__':
    main()
