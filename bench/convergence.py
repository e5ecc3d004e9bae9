"""Does an outcome belong to the gait or to the physics step? (issue 14, item 1)

    python bench/convergence.py [--models tail biped] [--substeps 4 8 16] [--steps 3000]

Replays each committed genome with the model's physics timestep divided 1, 2, 4 … times
(the same 1/60 s control tick: more physics substeps per tick) and prints, per run, the
closest and final eye-to-destination distance, the fall verdict under both fall rules,
where the weight went, and the physics cost per simulated second. The criterion of the
issue: closest and final eye distance agree within max(0.3 m, 10 %), and the fall verdict
is the same, at the chosen timestep and at half of it.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time

from sim.builder import build_spec
from sim.evaluator import EpisodeSpec, PopulationEvaluator
from sim.variants import morphology
from trex.genomes import read_genome


def run(model: str, substeps: int, steps: int) -> dict:
    g = read_genome(f"results/{model}/best.npz")
    m = morphology(model).with_changes(physics_substeps=substeps)
    built = build_spec(m, scale=g.scale, name=model)
    out: dict = {"model": model, "substeps": substeps, "timestep_s": m.timestep}
    for rule in ("height", "contact"):
        t0 = time.perf_counter()
        with PopulationEvaluator(built, g.brain, EpisodeSpec(steps=steps, fall_rule=rule)) as ev:
            r = ev.evaluate(g.vector[None])
        wall = time.perf_counter() - t0
        out[f"fell_{rule}"] = bool(r.fell[0])
        if rule == "height":
            c = r.contacts
            total = float(c.vertical_impulse_n_s[0].sum())
            out.update({
                "fitness": float(r.fitness[0]),
                "min_eye_m": float(r.min_eye_distance_m[0]),
                "final_eye_m": float(r.final_eye_distance_m[0]),
                "forward_m": float(r.forward_distance_m[0]),
                "weight_on_feet": float(c.vertical_impulse_n_s[0][0] / total),
                "head_touch_s": None if math.isnan(c.body_touch_time_s[0])
                else float(c.body_touch_time_s[0]),
                "wall_s_per_simulated_s": wall / (steps / 60.0),
            })
    return out


def agree(a: dict, b: dict) -> bool:
    ok = all(abs(a[k] - b[k]) <= max(0.3, 0.1 * max(a[k], b[k]))
             for k in ("min_eye_m", "final_eye_m"))
    return ok and a["fell_contact"] == b["fell_contact"] and a["fell_height"] == b["fell_height"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["tail", "biped"])
    ap.add_argument("--substeps", type=int, nargs="+", default=[4, 8, 16])
    ap.add_argument("--steps", type=int, default=3000)
    args = ap.parse_args()
    rows = []
    for model in args.models:
        runs = [run(model, n, args.steps) for n in args.substeps]
        for r in runs:
            rows.append(r)
            print(f"{model:6s} {r['substeps']:3d} substeps: closest eye {r['min_eye_m']:5.2f} m, "
                  f"final {r['final_eye_m']:5.2f} m, forward {r['forward_m']:5.2f} m, fell "
                  f"(height/contact) {r['fell_height']}/{r['fell_contact']}, feet carry "
                  f"{100 * r['weight_on_feet']:.0f} %, {r['wall_s_per_simulated_s'] * 1e3:.1f} "
                  f"ms per simulated s")
        for a, b in itertools.pairwise(runs):
            print(f"  {a['substeps']} vs {b['substeps']} substeps: "
                  f"{'agree' if agree(a, b) else 'DIFFER'}")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
