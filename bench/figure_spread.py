"""Whether a genome's gait figures belong to its gait or to one lucky draw of its genes.

    python bench/figure_spread.py GENOME [GENOME …] [--neighbours 40] [--spread 0.003]
                                  [--seed 3] [--json]

A gait's figures on the paper scenario come from one deterministic episode, and a walk is
a chaotic system: the peak ground force is one landing's maximum, and the slip a sum of
skids. Selection keeps whichever genome's episode happened to meet them, so a committed
figure can sit on a knife edge. This replays `--neighbours` genomes around each one, every
gene moved uniformly within ±spread × half its bound (as `trex evolve --init G
--init-spread F` seeds a run), on the genome's own paper scenario and physics, batched in
one evaluator (early stop on, as in evolution; the figures of a body that stays up are the
same as without it), and prints for each of issue 14's figures its median and range over
the neighbours and how many meet it, and how many meet all of them at once.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

FEET_SHARE = 0.99  # issue 14: the feet carry ≥ 99 % of the weight


def spread(genome: str, neighbours: int, width: float, seed: int) -> dict:
    from controller.genome import bounds
    from sim.contacts import GROUPS
    from sim.evaluator import EpisodeSpec, PopulationEvaluator
    from sim.objective import PEAK_BW, SLIP_PER_DISTANCE, SPEED_M_S, TAIL_SHARE
    from trex.evaluating import ARRIVAL_M, PITCH_DEG
    from trex.genomes import read_genome

    g = read_genome(genome)
    lo, hi = bounds()
    rng = np.random.default_rng(seed)
    moves = width * 0.5 * (hi - lo) * rng.uniform(-1, 1, (neighbours, g.vector.size))
    pop = np.clip(g.vector + moves, lo, hi)
    with PopulationEvaluator(g.build(), g.brain,
                             EpisodeSpec(steps=g.steps, early_stop=True)) as ev:
        r = ev.evaluate(np.vstack([g.vector[None], pop]))
    gait = r.gait
    share = gait.vertical_impulse_share
    values = {
        "feet_share": share[:, GROUPS.index("feet")],
        "slip_per_distance": np.nan_to_num(gait.foot_slip_per_distance, nan=np.inf),
        "peak_bw": gait.peak_ground_force_bw,
        "speed_until_arrival_m_s": np.nan_to_num(gait.speed_until_arrival_m_s, nan=0.0),
        "final_eye_distance_m": r.final_eye_distance_m,
        "final_abs_pitch_deg": np.degrees(np.abs(r.final_pitch_rad)),
    }
    speed_min = SPEED_M_S * np.sqrt(g.scale)
    if g.morphology().tail_may_touch:
        # the tail-support rule (issue 14): it may rest on its tail, which carries at most
        # TAIL_SHARE of the weight and never pushes it along, over the 50 s or while walking
        tail = GROUPS.index("tail")
        values["tail_share"] = share[:, tail]
        values["tail_push_n_s"] = gait.net_horizontal_impulse_n_s[:, tail]
        values["tail_push_walking_n_s"] = gait.net_horizontal_impulse_walking_n_s[:, tail]
        support = {"tail_share": values["tail_share"] <= TAIL_SHARE,
                   "tail_push_n_s": values["tail_push_n_s"] <= 0.0,
                   "tail_push_walking_n_s": values["tail_push_walking_n_s"] <= 0.0}
    else:
        support = {"feet_share": values["feet_share"] >= FEET_SHARE}
    meets = {
        **support,
        "slip_per_distance": values["slip_per_distance"] <= SLIP_PER_DISTANCE,
        "peak_bw": values["peak_bw"] <= PEAK_BW,
        "speed_until_arrival_m_s": values["speed_until_arrival_m_s"] >= speed_min,
        "final_eye_distance_m": values["final_eye_distance_m"] <= ARRIVAL_M * g.scale,
        "final_abs_pitch_deg": values["final_abs_pitch_deg"] <= PITCH_DEG,
        "never_fell": ~r.fell,
    }
    every = np.logical_and.reduce(list(meets.values()))
    out: dict = {"genome": genome, "neighbours": neighbours, "spread": width, "seed": seed,
                 "itself_meets_all": bool(every[0]), "figures": {}}
    for name, ok in meets.items():
        row: dict = {"meets": int(ok[1:].sum())}
        if name in values:
            v = values[name]
            row.update(itself=float(v[0]), median=float(np.median(v[1:])),
                       min=float(v[1:].min()), max=float(v[1:].max()))
        out["figures"][name] = row
    out["meets_all"] = int(every[1:].sum())
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("genomes", nargs="+")
    p.add_argument("--neighbours", type=int, default=40)
    p.add_argument("--spread", type=float, default=0.003)
    p.add_argument("--seed", type=int, default=3)
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    if a.neighbours < 1 or not 0 < a.spread <= 1:
        p.error("--neighbours must be ≥ 1 and --spread in (0, 1]")
    for genome in a.genomes:
        s = spread(genome, a.neighbours, a.spread, a.seed)
        if a.json:
            print(json.dumps(s))
            continue
        print(f"{genome}: {s['neighbours']} neighbours within ±{s['spread']:g} × half "
              f"the gene bounds (seed {s['seed']}); it meets every figure: "
              f"{s['itself_meets_all']}")
        print("| figure | itself | neighbours' median | range | neighbours meeting it |")
        print("|---|---|---|---|---|")
        for name, row in s["figures"].items():
            if "median" in row:
                print(f"| {name} | {row['itself']:.4g} | {row['median']:.4g} | "
                      f"{row['min']:.4g} – {row['max']:.4g} | {row['meets']} |")
            else:
                print(f"| {name} | | | | {row['meets']} |")
        print(f"| all at once | | | | **{s['meets_all']} of {s['neighbours']}** |")


if __name__ == "__main__":
    main()
