"""Held-out success of single-scenario and robust genomes, side by side (issue 15, item 5).

    python bench/robust_report.py tail=results/paper/tail/best.npz,runs/tail-robust/best.npz \
        biped=… [--episodes 100] [--seed 1000003] [--json FILE]

For each genome: `trex evaluate` on `goals` and on `robust` (the same held-out scenarios
for every genome: one seed, purpose "evaluate"), success with its 95 % interval, falls,
median arrival; and on the paper scenario the replay's gait figures (final distance,
speed, slip ÷ distance, peak force, weight on the feet). Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import trex


def paper_figures(genome: str) -> dict:
    r = trex.replay(genome).to_dict()
    gait = r["gait"]
    return {"final_eye_m": r["final_eye_distance_m"], "fell": r["fell"],
            "speed_m_s": gait["speed_until_arrival_m_s"],
            "slip_per_distance": gait["foot_slip_per_distance"],
            "peak_bw": gait["peak_ground_force_bw"],
            "feet_share": gait["vertical_impulse_share"]["feet"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sets", nargs="+", help="model=GENOME[,GENOME…]")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1_000_003)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", help="write every figure here too")
    args = ap.parse_args()
    rows = []
    for item in args.sets:
        model, _, genomes = item.partition("=")
        for genome in genomes.split(","):
            row: dict = {"model": model, "genome": genome}
            for spec in ("goals", "robust"):
                t = time.perf_counter()
                r = trex.evaluate(genome, scenarios_spec=spec, episodes=args.episodes,
                                  seed=args.seed, workers=args.workers)
                row[spec] = {"successes": r.successes, "episodes": r.episodes,
                             "interval_95": list(r.success_interval_95),
                             "fell": sum(x["fell"] for x in r.rows),
                             "median_arrival_s": r.median_arrival_s,
                             "wall_s": round(time.perf_counter() - t, 1)}
            row["paper"] = paper_figures(genome)
            rows.append(row)
            print(json.dumps(row), file=sys.stderr)
    print("| model | genome | robust: succeeded (95 %) | fell | goals: succeeded (95 %) | "
          "fell | median arrival (robust) | paper scenario: final distance, speed, slip ÷ "
          "distance, peak, feet |")
    print("|---|---|---|---|---|---|---|---|")
    for row in rows:
        cells = []
        for spec in ("robust", "goals"):
            s = row[spec]
            lo, hi = s["interval_95"]
            cells += [f"{s['successes']} of {s['episodes']} ({100 * lo:.0f}–{100 * hi:.0f} %)",
                      str(s["fell"])]
        arr = row["robust"]["median_arrival_s"]
        p = row["paper"]
        print(f"| {row['model']} | `{row['genome']}` | {' | '.join(cells)} | "
              f"{'—' if arr is None else f'{arr:.1f} s'} | {p['final_eye_m']:.2f} m"
              f"{' (fell)' if p['fell'] else ''}, {p['speed_m_s']:.2f} m/s, "
              f"{p['slip_per_distance']:.2f}, {p['peak_bw']:.2f} BW, "
              f"{100 * p['feet_share']:.0f} % |")
    if args.json:
        from controller.atomic import atomic_path

        with atomic_path(args.json, suffix=".json") as tmp, open(tmp, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
