"""`trex evolve`: evolve a gait in simulation (the project's main job)."""

from __future__ import annotations

import argparse
import json
import signal
import sys

# A bare `trex evolve` is a quick demonstration that finishes in about a minute on 2 cores.
QUICK = {"model": "tail", "population": 60, "generations": 25, "steps": 1200}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evolve", help="evolve a gait in MuJoCo (quick default without flags)")
    p.add_argument("--model", help="tail, biped (or rig); default tail")
    p.add_argument("--population", type=int, help="individuals per generation (Table 1: 200)")
    p.add_argument("--generations", type=int, help="generations in total (Table 1: 600)")
    p.add_argument("--steps", type=int, help="1/60 s steps per episode (Table 1: 3000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, help="threads stepping MuJoCo (default: all cores)")
    p.add_argument("--out", help="run folder (default: a fresh folder under runs/)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--optimizer", choices=("rex", "cmaes"), default="rex")
    p.add_argument("--early-stop", action="store_true",
                   help="stop simulating fallen individuals (changes E; docs/evolution.md)")
    p.add_argument("--mutation-rate", type=float, help="boundary mutation rate (Table 1: 0.1)")
    p.add_argument("--selection-rate", type=float, help="elite fraction (Table 1: 0.1)")
    p.add_argument("--mutation-per", choices=("individual", "gene"))
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", help="Ray cluster address (with --backend ray)")
    p.add_argument("--json", action="store_true", help="last line: one JSON summary")
    p.set_defaults(run=run)


def _config(args: argparse.Namespace):
    from dataclasses import asdict

    from controller.errors import ConfigError
    from controller.evolution.ga import GaConfig
    from sim.evolve import RunConfig, environment_workers

    quick = not any(getattr(args, k) is not None for k in QUICK)
    base = QUICK if quick else {"model": "tail", "population": 200, "generations": 600,
                                "steps": 3000}
    pick = {k: getattr(args, k) if getattr(args, k) is not None else base[k] for k in base}
    for name, lo, hi in (("population", 4, 100_000), ("generations", 1, 1_000_000),
                         ("steps", 1, 10_000_000)):
        if not lo <= pick[name] <= hi:
            raise ConfigError(f"--{name} must be between {lo} and {hi}, got {pick[name]}")
    workers = args.workers if args.workers is not None else environment_workers()
    if not 1 <= workers <= 1024:
        raise ConfigError(f"--workers must be between 1 and 1024, got {workers}")
    if args.seed < 0:
        raise ConfigError(f"--seed must be 0 or more, got {args.seed}")
    ga = asdict(GaConfig(population=pick["population"]))
    for flag, key in (("mutation_rate", "mutation_rate"), ("selection_rate", "selection_rate"),
                      ("mutation_per", "mutation_per")):
        if getattr(args, flag) is not None:
            ga[key] = getattr(args, flag)
    GaConfig(**ga)  # validates the rates
    ga.pop("population")
    from sim.variants import morphology

    scale = morphology(pick["model"]).default_scale  # the rig evolves at its own 1:20
    return quick, RunConfig(model=pick["model"], scale=scale, population=pick["population"],
                            generations=pick["generations"], steps=pick["steps"], seed=args.seed,
                            workers=workers, optimizer=args.optimizer,
                            early_stop=args.early_stop, backend=args.backend, ga=ga)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sim.evaluator import EpisodeSpec, PopulationEvaluator
    from sim.evolve import EvolutionRun, Progress, default_out
    from sim.variants import build_variant

    quick, cfg = _config(args)
    built = build_variant(cfg.model, scale=cfg.scale)
    if args.resume and not args.out:
        from controller.errors import ConfigError

        raise ConfigError("--resume needs --out DIR, the folder of the run to continue")
    out = Path(args.out) if args.out else default_out(cfg.model)
    if cfg.backend == "ray":
        from sim.ray_backend import RayEvaluation

        evaluation = RayEvaluation(cfg.model, cfg.scale, cfg.brain, cfg.steps, cfg.early_stop,
                                   address=args.address)
        close = evaluation.close
    else:
        ev = PopulationEvaluator(built, cfg.brain_config(),
                                 EpisodeSpec(steps=cfg.steps, early_stop=cfg.early_stop),
                                 workers=cfg.workers)

        def evaluation(genomes):
            r = ev.evaluate(genomes)
            return r.fitness, r.physics_steps

        close = ev.close
    run_ = EvolutionRun(out, cfg, built.joint_names, evaluation, resume=args.resume)
    if quick and not args.resume:
        print(f"trex evolve: quick default ({cfg.model}, population {cfg.population}, "
              f"{cfg.generations} generations, {cfg.steps} steps); Table 1's full run is "
              f"--population 200 --generations 600 --steps 3000", file=sys.stderr)
    print(f"trex evolve: writing {out}", file=sys.stderr)
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        summary = run_.run(Progress(cfg.generations, run_.physics_steps))
    except KeyboardInterrupt:
        done = len(run_.history)
        print(f"\ntrex evolve: interrupted after generation {done}; checkpoint in {out}; "
              f"continue with: trex evolve --out {out} --resume --generations "
              f"{cfg.generations} (same flags)", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        close()
    print(f"best fitness {summary['best_fitness']:.2f} after {summary['evaluations']} "
          f"evaluations ({summary['physics_steps']} physics steps, {summary['wall_s']:.1f} s); "
          f"best genome {summary['best_genome']}")
    if args.json:
        print(json.dumps(summary))
    return 0


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt
