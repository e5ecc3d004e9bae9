"""`trex evolve`: evolve a gait in simulation (the project's main job; trex.evolve)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from trex.run_config import OBJECTIVES

FLAGS = {"population": "--population", "generations": "--generations", "steps": "--steps",
         "optimizer": "--optimizer", "backend": "--backend", "selection_rate": "--selection-rate",
         "mutation_rate": "--mutation-rate",
         "seed": "--seed", "workers": "--workers", "out": "--out", "resume": "--resume",
         "model": "--model", "config": "--config", "fall_rule": "--fall-rule",
         "objective": "--objective", "step_check": "--step-check",
         "servo_params": "--servo-params", "scenarios": "--scenarios",
         "scenarios_per_genome": "--scenarios-per-genome",
         "scenario_aggregate": "--scenario-aggregate",
         "scenarios_include_paper": "--scenarios-include-paper", "figures_on": "--figures-on",
         "init_genome": "--init",
         "init_spread": "--init-spread", "objective_weights": "--objective-weight",
         "physics": "--physics"}
OVERRIDES = ("model", "population", "generations", "steps", "seed", "workers", "optimizer",
             "early_stop", "fall_rule", "objective", "step_check", "servo_params", "backend",
             "scenarios", "scenarios_per_genome", "scenario_aggregate",
             "scenarios_include_paper", "figures_on", "init_genome", "init_spread")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evolve", help="evolve a gait in MuJoCo (quick default without flags)")
    p.add_argument("--config", metavar="FILE.toml",
                   help="run this configuration (a run folder's config.toml reruns that run); "
                        "flags override it")
    p.add_argument("--preset", choices=("quick", "paper"),
                   help="quick: the one-minute default; paper: Table 1 exactly (population "
                        "200, 600 generations, 3000 steps, mutation 0.1, selection 0.1)")
    p.add_argument("--model", help="tail, biped, anatomical (or rig); default tail")
    p.add_argument("--population", type=int, help="individuals per generation, 4–100000")
    p.add_argument("--generations", type=int, help="generations in total, 1–1000000")
    p.add_argument("--steps", type=int, help="1/60 s steps per episode, 1–10000000")
    p.add_argument("--seed", type=int, help="random seed, 0 or more (default 0)")
    p.add_argument("--workers", type=int, help="threads stepping MuJoCo, 1–1024 (default: all "
                                               "cores)")
    p.add_argument("--out", help="run folder (default: a fresh folder under runs/)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--optimizer", choices=("rex", "cmaes"))
    p.add_argument("--early-stop", action="store_true", default=None,
                   help="stop simulating fallen individuals (changes E; docs/evolution.md)")
    p.add_argument("--fall-rule", choices=("height", "contact"),
                   help="contact (default): any ground contact of head, neck or torso (and "
                        "of the tail, for models whose tail may not touch), or the torso "
                        "centre below 60 %% of its band; height: the band rule alone (the "
                        "paper's reading, the first results')")
    p.add_argument("--objective", choices=OBJECTIVES,
                   help="paper: select on eq. (5) (default); gait: eq. (5) minus how far "
                        "the gait misses slip, load, speed and support figures; walk: gait "
                        "and a walk's duty factor (≥ 0.55 a foot), always a foot down, "
                        "while walking (docs/evolution.md)")
    p.add_argument("--objective-weight", action="append", metavar="NAME=W",
                   help="with gait or walk: weigh one shortfall (slip, peak, speed, legs, "
                        "tail_share, tail_push, duty, feet_off) by W instead of its default; "
                        "repeatable (docs/evolution.md, 'What is selected')")
    p.add_argument("--physics", action="append", metavar="FIELD=VALUE",
                   help="the model's physics, one field set apart from its own "
                        "(physics_substeps, impratio, target_timeconst_s, elliptic_cone, "
                        "contact_solref=[T, D], and the body-plan switch hip_yaw=true); "
                        "recorded in the genome; repeatable (docs/model.md, 'A run's own "
                        "physics')")
    p.add_argument("--step-check", action="store_true", default=None,
                   help="score the best 20 %% again at half the physics timestep and keep "
                        "the lower score (outcomes that belong to the step lose)")
    p.add_argument("--servo-params", metavar="FILE.json",
                   help="with --model rig: its servos from this parameter file (trex identify)")
    p.add_argument("--scenarios", metavar="NAME|FILE.toml",
                   help="evolve over scenarios: paper (default: the one), goals, robust, or a "
                        "TOML file of [[scenario]] tables (docs/scenarios.md)")
    p.add_argument("--scenarios-per-genome", type=int, metavar="K",
                   help="scenarios each genome faces per generation, the same K for all, "
                        "drawn afresh each generation (default 1)")
    p.add_argument("--scenario-aggregate", choices=("mean", "mean-std", "worst"),
                   help="a genome's score over its K scenarios (default mean)")
    p.add_argument("--scenarios-include-paper", action="store_true", default=None,
                   help="the first of the K is the paper's scenario every generation, the "
                        "other K − 1 drawn (the figures a result is held to are selected)")
    p.add_argument("--figures-on", choices=("every", "paper"),
                   help="gait/walk with --scenarios-include-paper: paper holds the paper's "
                        "scenario alone to the slip, peak and speed figures; the walk's "
                        "other rules count in every scenario (default every)")
    p.add_argument("--init", dest="init_genome", metavar="GENOME.npz",
                   help="start the population around this genome (rex), e.g. a paper gait "
                        "to make robust")
    p.add_argument("--init-spread", type=float, metavar="F",
                   help="with --init: the others within ±F × the gene bound (default 0.1)")
    p.add_argument("--mutation-rate", type=float, help="boundary mutation rate, [0, 1]")
    p.add_argument("--selection-rate", type=float, help="elite fraction, (0, 1)")
    p.add_argument("--mutation-per", choices=("individual", "gene"))
    p.add_argument("--backend", choices=("local", "ray"))
    p.add_argument("--address", help="Ray cluster address (with --backend ray)")
    p.add_argument("--json", action="store_true", help="last line: one JSON summary")
    p.set_defaults(run=run)


def settings(args: argparse.Namespace) -> tuple[bool, dict]:
    """(quick?, the run's settings): preset or config file, then the flags over it."""
    from controller.errors import ConfigError
    from trex.evolution import PRESETS, QUICK, config_from_dict, load_config, merge_settings
    from trex.evolution import environment_workers as workers

    flags = {k: getattr(args, k) for k in OVERRIDES if getattr(args, k) is not None}
    ga = {k: getattr(args, k) for k in ("mutation_rate", "selection_rate", "mutation_per")
          if getattr(args, k) is not None}
    if args.config is not None and args.preset:
        raise ConfigError("give --config or --preset, not both")
    if args.out == "":
        raise ConfigError("--out '': give a folder name")
    base: dict
    folder_config = Path(args.out) / "config.toml" if args.out else None
    if args.config is not None:
        base = load_config(args.config)
        config_from_dict(base, args.config)  # a bad file is named, whatever the flags say
        quick = False
    elif args.resume and folder_config is not None and folder_config.is_file() \
            and not args.preset:
        base, quick = load_config(folder_config), False  # continue the run as it was
        config_from_dict(base, str(folder_config))
    elif args.preset:
        base, quick = PRESETS[args.preset], args.preset == "quick"
    else:
        quick = not any(k in flags for k in QUICK)
        # Without a preset, the flags not given take Table 1's values (docs/evolution.md).
        base = dict(QUICK) if quick else {k: v for k, v in PRESETS["paper"].items()
                                          if k != "ga"}
    layers = [base, {"workers": workers()} if "workers" not in base else {}, flags]
    if ga:
        layers.append({"ga": ga})
    if args.objective_weight:
        layers.append({"objective_weights": dict(_weight(a) for a in args.objective_weight)})
    if args.physics:
        from sim.physics import parse_setting

        layers.append({"physics": dict(parse_setting(a) for a in args.physics)})
    return quick, merge_settings(*layers)


def _weight(arg: str) -> tuple[str, float]:
    from controller.errors import ConfigError

    name, eq, value = arg.partition("=")
    try:
        if not eq:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise ConfigError(f"--objective-weight {arg!r}: give NAME=NUMBER, e.g. slip=10"
                          ) from None


def run(args: argparse.Namespace) -> int:
    from controller.errors import ConfigError
    from trex.evolution import (
        EvolutionInterrupted,
        Progress,
        config_from_dict,
        default_out,
        evolve,
    )

    quick, raw = settings(args)
    cfg = config_from_dict(raw, args.config)
    if args.address is not None and cfg.backend != "ray":
        raise ConfigError("--address is the Ray cluster's; it needs --backend ray")
    if args.resume and not args.out:
        raise ConfigError("--resume needs --out DIR, the folder of the run to continue")
    out = Path(args.out) if args.out else default_out(cfg.model)
    if quick and not args.resume:
        print(f"trex evolve: quick default ({cfg.model}, population {cfg.population}, "
              f"{cfg.generations} generations, {cfg.steps} steps); Table 1's full run is "
              f"--preset paper", file=sys.stderr)
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        summary = evolve(cfg, out=out, resume=args.resume, address=args.address,
                         progress=Progress(cfg.generations),
                         started=lambda folder: print(f"trex evolve: writing {folder}",
                                                      file=sys.stderr))
    except EvolutionInterrupted as e:
        print(f"\ntrex evolve: interrupted after generation {e.generation}; checkpoint in "
              f"{e.out}; continue with: trex evolve --out {e.out} --resume", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(f"best fitness {summary.best_fitness:.2f} after {summary.evaluations} "
          f"evaluations ({summary.physics_steps} physics steps, {summary.wall_s:.1f} s); "
          f"best genome {summary.best_genome}")
    if args.json:
        print(json.dumps(summary.to_dict()))
    return 0


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt
