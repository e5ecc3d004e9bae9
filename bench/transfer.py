"""How much of a full-size gait survives on the 1:20 servo rig (issue 8).

    python bench/transfer.py results/tail/best.npz

Evaluates the genome on the full-size tail model for its 50 s episode, and on the rig model
with the Froude-adapted controller (CPG rates × √20, distances × 1/20) for the same number
of gait cycles (50 s × √(1/20) = 11.2 s of rig time). Distances are compared in body
lengths (divided by the model's scale).
"""

from __future__ import annotations

import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from calibration.scaling import adapt_brain, time_factor
from sim.replay import replay, report
from sim.variants import build_variant
from trex.genomes import read_genome


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else "results/tail/best.npz"
    g = read_genome(path)
    vec, brain, steps = g.vector, g.brain, g.steps
    full_model = build_variant(g.model)
    full = report(replay(full_model, vec, brain, steps)[0], steps)
    rig_model = build_variant("rig")
    s = rig_model.scale
    rig_steps = round(steps / time_factor(1.0, s))
    rig = report(replay(rig_model, vec, adapt_brain(brain, 1.0, s), rig_steps)[0], rig_steps)
    out = {
        "genome": path, "rig_scale": s, "rig_steps": rig_steps,
        "full_forward_m": full["forward_distance_m"],
        "rig_forward_m": rig["forward_distance_m"],
        "rig_forward_full_size_equivalent_m": rig["forward_distance_m"] / s,
        "forward_fraction_kept": rig["forward_distance_m"] / s / full["forward_distance_m"],
        "full_min_eye_m": full["min_eye_distance_m"],
        "rig_min_eye_full_size_equivalent_m": rig["min_eye_distance_m"] / s,
        "full_in_band": full["in_band_fraction"], "rig_in_band": rig["in_band_fraction"],
        "full_fell": full["fell"], "rig_fell": rig["fell"],
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
