"""`trex evaluate --plot`: the paths to the goals, seen from above (issue 15).

One line per episode, the head's ground track (midway between the eyes, which success is
judged by) from the start (a black dot) to where it ended (a cross; red where it fell),
each goal a ring of the success radius, green where that episode succeeded. Steering
shows at a glance: tracks that bend towards goals on either side, or all run one way
whatever the goal.
"""

from __future__ import annotations

import os

import numpy as np

from controller.atomic import atomic_path

MAX_PATHS = 20


def plot_paths(paths: list[np.ndarray], goals: np.ndarray, success: list[bool],
               fell: list[bool], radius_m: float, title: str,
               out: str | os.PathLike[str]) -> None:
    """`paths`: one (T, 2) ground track per episode; `goals`: (N, 2)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    for xy, goal, ok, down in zip(paths, goals, success, fell, strict=True):
        colour = "tab:green" if ok else "tab:gray"
        ax.add_patch(plt.Circle(tuple(goal), radius_m, fill=False, color=colour, lw=1.0))
        if len(xy):
            ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.2, alpha=0.9)
            ax.plot(*xy[-1], marker="x", color="tab:red" if down else colour, ms=7)
            ax.plot([xy[0, 0], goal[0]], [xy[0, 1], goal[1]], color=colour, lw=0.5, ls=":",
                    alpha=0.6)
    starts = np.array([xy[0] for xy in paths if len(xy)])
    if starts.size:
        ax.plot(*starts.mean(axis=0), "ko", ms=6)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m), the start's facing")
    ax.set_ylabel("y (m), + to the left")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(out, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
