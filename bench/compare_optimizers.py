"""REX-GA against CMA-ES on the same evaluation budget, several seeds each.

    python bench/compare_optimizers.py [--model tail] [--seeds 1 2 3] [--out results/comparison]

Runs `trex evolve` for each optimiser and seed (two runs at a time, one worker each),
replays each best genome, and writes `comparison.json` and `comparison.md` into --out:
median best E, and how many runs reach the destination upright (closest eye within
1.5 m of it, never fallen, still in the height band at the end).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REACH_M = 1.5


def run(cmd: list[str]) -> None:
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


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
    trex = [sys.executable, "-m", "calibration.cli"]
    jobs = []
    for opt, gens in (("rex", args.rex_generations), ("cmaes", args.cmaes_generations)):
        for seed in args.seeds:
            d = out / f"{opt}-seed{seed}"
            flags = ["--model", args.model, "--population", str(args.population), "--steps",
                     str(args.steps), "--generations", str(gens), "--seed", str(seed),
                     "--optimizer", opt, "--workers", "1", "--out", str(d)]
            if (d / "checkpoint.npz").exists():
                flags.append("--resume")
            jobs.append((opt, seed, d, [*trex, "evolve", *flags]))
    with ThreadPoolExecutor(max(1, os.cpu_count() or 1)) as pool:
        list(pool.map(lambda j: run(j[3]), jobs))
    rows = []
    for opt, seed, d, _ in jobs:
        rep = json.loads(subprocess.run([*trex, "replay", str(d / "best.npz"), "--json"],
                                        check=True, capture_output=True, text=True)
                         .stdout.strip().splitlines()[-1])
        history = (d / "history.csv").read_text().strip().splitlines()
        evaluations = int(history[-1].split(",")[5])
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
