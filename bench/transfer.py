"""How much of a full-size gait survives on the 1:20 servo rig (issue 8).

    python bench/transfer.py results/paper/tail/best.npz [--scenarios robust --episodes 100]

Evaluates the genome on the full-size tail model for its 50 s episode, and on the rig model
with the Froude-adapted controller (CPG rates × √20, the reflexes' times ÷ √20, distances
× 1/20; calibration.scaling.adapt_brain) for the same number
of gait cycles (50 s × √(1/20) = 11.2 s of rig time). Distances are compared in body
lengths (divided by the model's scale).

With --scenarios (issue 15, item 7), also the success rate on held-out scenarios of that
set at both sizes (`trex evaluate`'s rule and seed; the rig's scenarios scale with it):
how much of a robust gait's robustness survives the trip to the rig.

The rig has no hip yaw joints; a genome whose brain steers with them runs there with
`yaw_gain = 0` and the output says `"rig_yaw_dropped": true`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from calibration.scaling import adapt_brain, time_factor
from sim.builder import yaw_actuators
from sim.replay import replay, report
from sim.variants import build_variant
from trex.genomes import read_genome


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("genome", nargs="?", default="results/paper/tail/best.npz")
    ap.add_argument("--scenarios", help="a scenario set or file: success at both sizes")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1_000_003)
    args = ap.parse_args()
    path = args.genome
    g = read_genome(path)
    vec, brain, steps = g.vector, g.brain, g.steps
    full_model = g.build()  # on the physics it was evolved under
    full = report(replay(full_model, vec, brain, steps)[0], steps)
    rig_model = build_variant("rig")
    s = rig_model.scale
    rig_steps = round(steps / time_factor(1.0, s))
    rig_brain = adapt_brain(brain, 1.0, s)
    # The rig has six servos and no hip yaw: a gait that steers with the yaw goes there
    # without it (and says so), the only body the rig's legs can give it.
    yaw_dropped = bool(rig_brain.yaw_gain) and not yaw_actuators(rig_model.model).size
    if yaw_dropped:
        rig_brain = dataclasses.replace(rig_brain, yaw_gain=0.0, yaw_deadband=0.0)
    rig = report(replay(rig_model, vec, rig_brain, rig_steps)[0], rig_steps)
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
        "rig_yaw_dropped": yaw_dropped,
    }
    if args.scenarios:
        from trex.evaluating import episodes_on, summarise
        from trex.scenarios import scenarios

        chosen = scenarios(args.scenarios, args.episodes, args.seed, "evaluate")
        for label, model, b, n in (("full", full_model, brain, steps),
                                   ("rig", rig_model, rig_brain, rig_steps)):
            rep = summarise(path, label, args.scenarios, args.seed,
                            episodes_on(model, vec, b, n, chosen)[1])
            out[f"{label}_success_rate"] = rep.success_rate
            out[f"{label}_success_interval_95"] = list(rep.success_interval_95)
            out[f"{label}_falls"] = sum(r["fell"] for r in rep.rows)  # of the scenarios
        out["scenarios"], out["episodes"], out["seed"] = args.scenarios, len(chosen), args.seed
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
