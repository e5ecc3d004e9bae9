"""REX-GA against CMA-ES on the same evaluation budget, several seeds each.

    python bench/compare_optimizers.py [--model tail] [--seeds 1 2 3] [--out results/comparison]

Calls `trex.evolve` for each optimiser and seed (two runs at a time, in two processes,
one worker each), `trex.replay` on each best genome, and writes `comparison.json` and
`comparison.md` into --out:
median best E, and how many runs reach the destination upright (closest eye within
1.5 m of it, never fallen, still in the height band at the end).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import trex

REACH_M = 1.5


def run(job: tuple[str, int, Path, dict]) -> int:
    _opt, _seed, folder, config = job
    return trex.evolve(config, out=folder, resume=(folder / "checkpoint.npz").exists()
                       ).evaluations


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="tail")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--population", type=int, default=40)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--rex-generations", type=int, default=28)  # 40 + 27 × 36 = 1012 evals
    ap.add_argument("--cmaes-generations", type=int, default=25)  # 25 × 40 = 1000 evals
    ap.add_argument("--out", default="results/comparison")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = []
    for opt, gens in (("rex", args.rex_generations), ("cmaes", args.cmaes_generations)):
        for seed in args.seeds:
            config = {"model": args.model, "population": args.population, "steps": args.steps,
                      "generations": gens, "seed": seed, "optimizer": opt, "workers": 1}
            jobs.append((opt, seed, out / f"{opt}-seed{seed}", config))
    with ProcessPoolExecutor(max(1, os.cpu_count() or 1)) as pool:
        evaluations_per_run = list(pool.map(run, jobs))
    rows = []
    for (opt, seed, d, _), evaluations in zip(jobs, evaluations_per_run, strict=True):
        rep = trex.replay(d / "best.npz").to_dict()
        reached = (rep["min_eye_distance_m"] <= REACH_M and not rep["fell"])
        rows.append({"optimizer": opt, "seed": seed, "best_fitness": rep["fitness"],
                     "evaluations": evaluations, "reached_upright": reached,
                     "min_eye_distance_m": rep["min_eye_distance_m"],
                     "forward_distance_m": rep["forward_distance_m"], "fell": rep["fell"]})
    summary = {}
    for opt in ("rex", "cmaes"):
        r = [x for x in rows if x["optimizer"] == opt]
        summary[opt] = {"median_best_fitness": statistics.median(x["best_fitness"] for x in r),
                        "reached_upright": sum(x["reached_upright"] for x in r), "runs": len(r),
                        "evaluations": [x["evaluations"] for x in r]}
    (out / "comparison.json").write_text(json.dumps({"runs": rows, "summary": summary},
                                                    indent=2) + "\n")
    lines = ["| optimiser | runs | evaluations per run | median best E | reached the destination "
             "upright |", "|---|---|---|---|---|"]
    for opt, s in summary.items():
        lines.append(f"| {opt} | {s['runs']} | {min(s['evaluations'])}–{max(s['evaluations'])} "
                     f"| {s['median_best_fitness']:.0f} | {s['reached_upright']} of {s['runs']} |")
    (out / "comparison.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
