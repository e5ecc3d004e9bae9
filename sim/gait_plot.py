"""A gait diagram of a recorded episode: when each foot carries weight, and its path.

Top: each foot's loaded ticks (vertical ground force above 5 % of body weight, the gait
figures' rule) as bars over time — a walk shows alternating bars with overlaps (double
support), a shuffle shows both bars nearly solid. Bottom: each sole's path, height over
forward position — a step lifts the foot and sets it down ahead; a skating foot draws a
flat line along the ground.
"""

from __future__ import annotations

import os

import numpy as np

from controller.atomic import atomic_path
from controller.brain import CONTROL_DT
from sim.builder import BuiltModel
from sim.contacts import FEET, LOADED_BW, SOLES, body_weight_n
from sim.readout import SensorLayout


def gait_diagram(built: BuiltModel, sensordata: np.ndarray, path: str | os.PathLike[str],
                 title: str = "") -> None:
    """Write the diagram of one recorded episode (`sensordata` (T + 1, nsd)) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    layout = SensorLayout.of(built.model, built.joint_names, built.destination)
    finite = np.all(np.isfinite(sensordata), axis=1)
    sd = sensordata[: int(np.argmin(finite)) if not finite.all() else len(sensordata)]
    t = np.arange(len(sd)) * CONTROL_DT
    weight = body_weight_n(built.model)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 5.5),
                                      gridspec_kw={"height_ratios": [1, 2]})
    colours = ("tab:blue", "tab:orange")
    for row, (foot, sole, colour) in enumerate(zip(FEET, SOLES, colours, strict=True)):
        loaded = sd[:, layout.slices[foot].start + 3] > LOADED_BW * weight
        edges = np.flatnonzero(np.diff(np.r_[0, loaded.astype(int), 0]))
        spans = [(t[a], (b - a) * CONTROL_DT) for a, b in zip(edges[::2], edges[1::2],
                                                               strict=True)]
        side = foot.split("_")[1]
        top.broken_barh(spans, (row - 0.35, 0.7), color=colour, label=f"{side} foot")
        pos = sd[:, layout.slices[f"{sole}_pos"]]
        bottom.plot(pos[:, 0], pos[:, 2], color=colour, lw=0.8, label=f"{side} sole")
    top.set_yticks([0, 1], ["left", "right"])
    top.set_xlabel("time (s)")
    top.set_title(title or "gait diagram: a bar while the foot carries > 5 % of body weight")
    bottom.set_xlabel("forward position (m)")
    bottom.set_ylabel("sole height (m)")
    bottom.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)
