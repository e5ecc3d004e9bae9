"""Pick a robust run's committed genome on validation scenarios, never on the held-out ones.

    python bench/pick_validated.py RUN_FOLDER OUT.npz [--top 6] [--episodes 50]
        [--scenarios robust] [--seed 2000003] [--brain FIELD=VALUE ...]

Over scenarios, `best.npz` is the best of the last generation on its K draws: with K = 4
that choice is noisy (a lucky draw wins). This replays `best.npz` and the final
population's `--top` by selection score on `--episodes` scenarios of a validation seed
(2000003: not the held-out seed 1000003 that the README's figures use, and not an
evolution draw) and writes the one with the most successes (ties: the higher score) to
OUT.npz with the run's metadata. Only a candidate whose gait is physically honest on the
paper scenario may be picked (issue 14): the head, neck and torso never touch the ground,
and the tail is never what pushes the body along (net forward tail impulse ≤ 0). Prints
every candidate's validation figures. `--brain` sets brain fields (TOML values) on every
candidate and on the written genome, e.g. `--brain stop_hold_m=2`: a reflex added after the
run is judged with the run's genomes on the same scenarios.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from controller import genome as genome_io
from controller.brain import brain_from_dict
from controller.toml_value import parse_toml_value
from sim.contacts import BODY, TAIL
from sim.replay import replay
from trex.evaluating import episodes_on, summarise
from trex.genomes import merge_brain_fields, read_genome
from trex.scenarios import scenarios


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("out")
    ap.add_argument("--top", type=int, default=6)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--scenarios", default="robust")
    ap.add_argument("--seed", type=int, default=2_000_003)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--brain", action="append", default=[], metavar="FIELD=VALUE")
    args = ap.parse_args()
    best = read_genome(os.path.join(args.run, "best.npz"))
    changes = {}
    for item in args.brain:
        name, _, value = item.partition("=")
        ok, changes[name] = parse_toml_value(value)
        if not ok:
            sys.exit(f"--brain {item}: VALUE must be one TOML value (2.0, true, [1, 2])")
    fields = merge_brain_fields(best.meta.extra.get("brain", {}), changes)
    brain = brain_from_dict(fields) if changes else best.brain
    cp = np.load(os.path.join(args.run, "checkpoint.npz"), allow_pickle=False)
    pop, fit = cp["opt_population"], cp["opt_fitness"]
    order = np.argsort(-np.nan_to_num(fit, nan=-np.inf))
    # best.npz is usually in the population too: each genome once
    order = [i for i in order if not np.array_equal(pop[i], best.vector)][: args.top]
    candidates = np.vstack([best.vector[None], pop[order]])
    scores = np.r_[best.meta.fitness, fit[order]]
    built = best.build()
    chosen = scenarios(args.scenarios, args.episodes, args.seed, "evaluate")
    rows = []
    for i, vector in enumerate(candidates):
        _, episode_rows = episodes_on(built, vector, brain, best.steps, chosen,
                                      args.workers)
        s = summarise(f"candidate {i}", best.model, args.scenarios, args.seed, episode_rows)
        paper, _ = replay(built, vector, brain, best.steps)
        c = paper.contacts
        tail_push = float(c.forward_impulse_n_s[0, TAIL])
        honest = tail_push <= 0.0 and float(c.vertical_impulse_n_s[0, BODY]) == 0.0
        rows.append({"candidate": i, "score": float(scores[i]), "successes": s.successes,
                     "fell": sum(r["fell"] for r in episode_rows),
                     "tail_push_n_s": tail_push, "honest": honest})
        print(json.dumps(rows[-1]), flush=True)
    allowed = [r for r in rows if r["honest"]]
    if not allowed:
        sys.exit("no candidate walks without its tail or body pushing it (paper scenario)")
    pick = max(allowed, key=lambda r: (r["successes"], r["score"]))
    meta = best.meta
    note = (f"the most successes of best.npz and the final population's top {args.top} on "
            f"{args.episodes} {args.scenarios} scenarios, validation seed {args.seed}, among "
            f"those neither tail nor body pushes on the paper scenario "
            f"(bench/pick_validated.py)")
    if changes:
        note += f", with brain {changes}"
    extra = {**meta.extra, "picked": note}
    if changes:
        extra["brain"] = fields
    meta = genome_io.GenomeMeta(meta.model, list(meta.joint_names), fitness=pick["score"],
                                seed=meta.seed, extra=extra)
    genome_io.save(args.out, candidates[pick["candidate"]], meta)
    print("picked", json.dumps(pick))


if __name__ == "__main__":
    main()
