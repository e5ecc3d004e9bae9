"""`trex evaluate`: a genome's success on scenarios it never saw (trex.evaluate)."""

from __future__ import annotations

import argparse
import json

FLAGS = {"episodes": "--episodes", "seed": "--seed", "workers": "--workers",
         "scenarios": "--scenarios", "model": "--model", "servo_params": "--servo-params",
         "plot": "--plot", "steps": "--steps", "model_file": "--model-file"}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="success rate of a genome on held-out scenarios")
    p.add_argument("genome", help="a genome file (.npz)")
    p.add_argument("--model", help="variant (default: the genome's own)")
    p.add_argument("--model-file", metavar="FILE.xml",
                   help="evaluate on this MJCF (as 'trex model --export' writes it), each "
                        "scenario applied to the file's own masses, actuators, ground and "
                        "destination")
    p.add_argument("--scenarios", default="paper",
                   help="paper (default), goals, robust, or a TOML file of [[scenario]] tables")
    p.add_argument("--episodes", type=int, default=100,
                   help="scenarios to draw from a set (default 100); a file runs all its own")
    p.add_argument("--seed", type=int, default=1_000_003,
                   help="the scenarios' seed (default 1000003; keep it apart from evolution's)")
    p.add_argument("--workers", type=int, default=2, help="scenarios at a time (default 2)")
    p.add_argument("--servo-params", metavar="FILE.json",
                   help="a rig genome: the rig's servos from this parameter file")
    p.add_argument("--plot", metavar="FILE.png",
                   help="the first 20 episodes' paths seen from above (steering at a glance)")
    p.add_argument("--steps", type=int, metavar="TICKS",
                   help="each episode's length in 1/60 s ticks (default: the genome's own)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from trex.evaluating import evaluate

    r = evaluate(args.genome, model=args.model, scenarios_spec=args.scenarios,
                 episodes=args.episodes, seed=args.seed, workers=args.workers,
                 servo_params=args.servo_params, plot=args.plot, steps=args.steps,
                 model_file=args.model_file)
    if args.json:
        print(json.dumps(r.to_dict()))
        return 0
    lo, hi = r.success_interval_95
    arrival = "—" if r.median_arrival_s is None else f"{r.median_arrival_s:.1f} s"
    print(f"{r.model} on {r.episodes} {r.scenarios} scenarios (seed {r.seed}, {r.steps} "
          f"ticks each): "
          f"{r.successes} succeeded, {100 * r.success_rate:.0f} % (95 % interval "
          f"{100 * lo:.0f}–{100 * hi:.0f} %); median arrival {arrival}")
    sides = r.by_side()
    print("by the goal's side at the start: " + ", ".join(
        f"{side} {v['successes']} of {v['episodes']} ({v['fell']} fell)"
        for side, v in sides.items() if v["episodes"]))
    return 0
