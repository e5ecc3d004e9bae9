"""One evolution run: an optimiser against an evaluation, one generation at a time.

`evolve()` wires a model, an evaluator (local threads or Ray) and an optimiser into a run
in a folder (trex/run_folder.py: config, checkpoint, history, best genome, plot): what
`trex evolve` calls. The physics is deterministic and the optimiser's random state is in
the checkpoint, so a resumed run — after Ctrl-C, SIGTERM or a kill at any instant — ends
with exactly the history and result of an uninterrupted one.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from controller import genome as genome_io
from controller.atomic import atomic_path
from controller.errors import ConfigError, FileFormatError
from controller.evolution.cmaes import CmaEs
from controller.evolution.ga import GaConfig, GeneticAlgorithm
from trex.run_config import (
    PRESETS,
    QUICK,
    RunConfig,
    config_from_dict,
    differences,
    environment_workers,
    load_config,
    merge_settings,
    toml_safe,
)
from trex.run_folder import Checkpoint, RunFolder

if TYPE_CHECKING:
    from sim.scenario import Scenario

__all__ = ["PRESETS", "QUICK", "EvolutionInterrupted", "EvolutionRun", "EvolveSummary",
           "Progress", "RunConfig", "config_from_dict", "default_out", "environment_workers",
           "evolve", "generation_scenarios", "load_config", "merge_settings"]


def make_optimizer(cfg: RunConfig, lower: np.ndarray, upper: np.ndarray):
    if cfg.optimizer == "rex":
        return GeneticAlgorithm(GaConfig(**{**cfg.ga, "population": cfg.population}),
                                lower, upper, cfg.seed)
    if cfg.optimizer == "cmaes":
        return CmaEs(cfg.population, lower, upper, cfg.seed)
    raise ConfigError(f"unknown optimizer {cfg.optimizer!r}; choose rex or cmaes")


class EvolutionRun:
    """Drives an optimiser against an evaluation function, one generation at a time.

    The folder must be held (`RunFolder.acquire`) by the caller for the run's life.
    Fresh: the folder must hold no run yet. Resume: its config must be this run's, its
    checkpoint (if any: a run killed in generation 1 has none) is checked against it,
    leftovers are deleted and the derived files rewritten — all before a generation runs.
    """

    def __init__(self, out: Path | RunFolder, cfg: RunConfig, joint_names: tuple[str, ...],
                 evaluate: Callable[[np.ndarray, int], tuple[np.ndarray, int]], resume: bool):
        self.folder = out if isinstance(out, RunFolder) else RunFolder(out)
        self.out, self.cfg, self.joint_names = self.folder.path, cfg, joint_names
        self.evaluate = evaluate
        lower, upper = genome_io.bounds()
        self.opt = make_optimizer(cfg, lower, upper)
        # Scores on scenarios drawn afresh each generation compare only within one: the
        # elites are scored again each generation, and the best genome is the latest
        # generation's best, not the luckiest draw of the run (docs/scenarios.md).
        if cfg.over_scenarios and isinstance(self.opt, GeneticAlgorithm):
            self.opt.rescore_elites = True
        self.history: list[dict] = []
        self.best_genome: np.ndarray | None = None
        self.best_fitness = -math.inf
        self.evaluations = 0
        self.physics_steps = 0
        self.wall_before = 0.0
        self._t0: float | None = None  # set when run() starts
        if resume:
            self._load()
        else:
            self._start()

    # -- folder ---------------------------------------------------------------------
    def _start(self) -> None:
        if self.folder.path.is_dir() and self.folder.holds_files():
            raise ConfigError(f"{self.out} already holds files; continue it with resume "
                              f"(--resume) or choose another out folder")
        self.folder.mark_held()
        self.folder.write_config(toml_safe(asdict(self.cfg)))
        self._seed()

    def _seed(self) -> None:
        if self.cfg.init_genome is None:
            return
        from trex.genomes import read_genome

        # config_from_dict checked the file and its model
        self.opt.seed_from(read_genome(self.cfg.init_genome).vector, self.cfg.init_spread)

    def _load(self) -> None:
        if not self.folder.file("config.toml").is_file():
            raise FileFormatError(f"{self.out}: no run to resume (no config.toml); start the "
                                  f"run without resume (--resume)")
        saved = self.folder.read_config()
        try:
            before = config_from_dict(saved, str(self.folder.file("config.toml")))
        except ConfigError as e:
            raise FileFormatError(str(e)) from None
        diffs = differences(before.identity(), self.cfg.identity())
        if diffs:
            raise ConfigError(f"resume: {self.out} is a different run ({'; '.join(diffs)})")
        cp = self.folder.read_checkpoint(self.cfg.population, self.cfg.optimizer)
        if cp is not None:
            try:
                self.opt.restore(cp.optimizer)
            except (ValueError, KeyError, TypeError, IndexError) as e:
                raise FileFormatError(f"{self.folder.file('checkpoint.npz')}: the optimiser's "
                                      f"state does not load ({type(e).__name__}); it was not "
                                      f"used") from None
        self.folder.mark_held()
        self.folder.clean()
        # The folder reruns to what it holds: generations, workers … as this run has them.
        self.folder.write_config(toml_safe(asdict(self.cfg)))
        if cp is None:  # killed before its first generation: start from the beginning
            self._seed()
            return
        self.history = cp.history
        self.evaluations, self.physics_steps = cp.evaluations, cp.physics_steps
        self.wall_before = cp.wall_s
        self.best_fitness, self.best_genome = cp.best_fitness, cp.best_genome
        self.folder.derive(cp, self._best_meta())

    def _best_meta(self) -> genome_io.GenomeMeta:
        return genome_io.GenomeMeta(
            model=self.cfg.model, joint_names=list(self.joint_names),
            fitness=self.best_fitness, seed=self.cfg.seed,
            extra={"optimizer": self.cfg.optimizer, "generation": len(self.history),
                   "steps": self.cfg.steps, "scale": self.cfg.scale, "brain": self.cfg.brain,
                   # only when set: the files of runs on the model's own physics stay as they were
                   **({"physics": self.cfg.physics} if self.cfg.physics else {})})

    def _save(self) -> None:
        assert self.best_genome is not None, "saved before the first generation"
        cp = Checkpoint(self.history, self.evaluations, self.physics_steps, self.wall_s(),
                        self.best_fitness, self.best_genome, self.opt.state())
        self.folder.commit(cp, self._best_meta())

    # -- loop -----------------------------------------------------------------------
    def wall_s(self) -> float:
        running = time.perf_counter() - self._t0 if self._t0 is not None else 0.0
        return self.wall_before + running

    def run(self, progress: Callable[[dict], None] | None = None) -> dict:
        self._t0 = time.perf_counter()
        while len(self.history) < self.cfg.generations:
            genomes, rows = self.opt.ask()
            fitness, steps = self.evaluate(genomes, len(self.history))
            self.opt.tell(rows, fitness)
            self._record(len(rows), steps)
            self._save()
            if progress:
                progress(self.history[-1])
        self.plot()
        return self.summary()

    def _record(self, evaluated: int, steps: int) -> None:
        f = self.opt.fitness
        genome, best = self.opt.best()
        if best > self.best_fitness or self.best_genome is None or self.cfg.over_scenarios:
            self.best_fitness, self.best_genome = best, genome
        self.evaluations += evaluated
        self.physics_steps += steps
        finite = f[np.isfinite(f)]
        self.history.append({
            "generation": len(self.history) + 1, "best": best,
            "mean": float(finite.mean()) if finite.size else float("nan"),
            "std": float(finite.std()) if finite.size else float("nan"),
            "best_so_far": self.best_fitness, "evaluations": self.evaluations,
            "physics_steps": self.physics_steps, "wall_s": round(self.wall_s(), 3)})

    def summary(self) -> dict:
        return {"out": str(self.out), "model": self.cfg.model, "optimizer": self.cfg.optimizer,
                "generations": len(self.history), "evaluations": self.evaluations,
                "physics_steps": self.physics_steps, "wall_s": round(self.wall_s(), 3),
                "best_fitness": self.best_fitness, "best_genome": str(self.out / "best.npz")}

    def plot(self) -> None:
        if not self.history:
            return
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        g = [h["generation"] for h in self.history]
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(g, [h["best"] for h in self.history], label="best")
        ax.plot(g, [h["mean"] for h in self.history], label="mean", alpha=0.7)
        ax.set_xlabel("generation")
        ax.set_ylabel("fitness E, eq. (5)")
        ax.set_title(f"{self.cfg.model} · {self.cfg.optimizer} · seed {self.cfg.seed}")
        ax.legend()
        fig.tight_layout()
        with atomic_path(self.out / "fitness.png", suffix=".png") as tmp:
            fig.savefig(tmp, dpi=100)
        plt.close(fig)


class Progress:
    """One status line per generation: best, mean, physics steps/s and ETA."""

    def __init__(self, total: int, stream=None):
        self.total, self.stream = total, stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last: tuple[float, int] | None = None

    def __call__(self, h: dict) -> None:
        now = time.perf_counter()
        if self._last is None:  # first report (of a fresh or a resumed run): the run's mean
            rate = h["physics_steps"] / max(h["wall_s"], 1e-9)
        else:
            t0, steps0 = self._last
            rate = (h["physics_steps"] - steps0) / max(now - t0, 1e-9)
        self._last = (now, h["physics_steps"])
        per_gen = h["wall_s"] / max(1, h["generation"])
        eta = per_gen * (self.total - h["generation"])
        line = (f"gen {h['generation']}/{self.total}  best {h['best']:.1f}  mean {h['mean']:.1f}"
                f"  {rate / 1e3:.0f}k steps/s  ETA {_hms(eta)}")
        if self.tty:
            end = "\n" if h["generation"] == self.total else ""
            self.stream.write("\r" + line.ljust(78) + end)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def _hms(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def default_out(model: str) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"evolve-{model}-{stamp}"
    path, i = base, 1
    while path.exists():
        i += 1
        path = Path(f"{base}-{i}")
    return path


# -- the run --------------------------------------------------------------------------------
@dataclass(frozen=True)
class EvolveSummary:
    """What a finished run reports; `to_dict()` is `trex evolve --json`'s object."""

    out: str
    model: str
    optimizer: str
    generations: int
    evaluations: int
    physics_steps: int
    wall_s: float
    best_fitness: float
    best_genome: str

    def to_dict(self) -> dict:
        return asdict(self)


Evaluation = Callable[[np.ndarray, int], tuple[np.ndarray, int]]


def generation_scenarios(cfg: RunConfig, generation: int) -> list[Scenario]:
    """Generation g's K scenarios, drawn from the run's seed and g (trex/scenarios.py,
    purpose "evolve"): the same for every genome of g, new each g. With
    scenarios_include_paper the first is the paper's and the other K − 1 are drawn."""
    from trex.scenarios import Scenario, scenarios

    if cfg.scenarios_include_paper:
        return [Scenario(), *scenarios(cfg.scenarios, cfg.scenarios_per_genome - 1,
                                       cfg.seed, "evolve", generation)]
    return scenarios(cfg.scenarios, cfg.scenarios_per_genome, cfg.seed, "evolve", generation)


def make_evaluation(cfg: RunConfig, address: str | None = None
                    ) -> tuple[Evaluation, Callable[[], None]]:
    """(genomes, generation → (selection scores, physics steps), close) on the configured
    backend; with scenarios, generation g's are `generation_scenarios(cfg, g)`."""
    from sim.objective import step_checked

    over_scenarios = cfg.over_scenarios

    Scorer = Callable[[np.ndarray, int], tuple[np.ndarray, int]]
    first: Scorer
    half: Scorer | None
    if cfg.backend == "ray":
        from sim.ray_backend import RayEvaluation

        remote = RayEvaluation(cfg.model, cfg.scale, cfg.brain, cfg.steps, cfg.early_stop,
                               fall_rule=cfg.fall_rule, objective=cfg.objective,
                               address=address, aggregate=cfg.scenario_aggregate,
                               shortfall_weights=cfg.objective_weights, physics=cfg.physics,
                               figures_on=cfg.figures_on)

        def on_ray(genomes: np.ndarray, generation: int, factor: int = 1
                   ) -> tuple[np.ndarray, int]:
            chosen = ([s.to_dict() for s in generation_scenarios(cfg, generation)]
                      if over_scenarios else None)
            return remote(genomes, substeps_factor=factor, scenarios=chosen)

        first, closers = on_ray, [remote.close]
        half = (lambda g, gen: on_ray(g, gen, 2)) if cfg.step_check else None
    else:
        from sim.evaluator import EpisodeSpec, PopulationEvaluator
        from sim.objective import half_step, scores
        from sim.scenario import build_worlds
        from sim.variants import build_variant

        if cfg.servo_params is not None:
            from trex.servos import rig_model

            built = rig_model(cfg.servo_params)
        else:
            built = build_variant(cfg.model, scale=cfg.scale, physics=cfg.physics)
        episode = EpisodeSpec(steps=cfg.steps, early_stop=cfg.early_stop,
                              fall_rule=cfg.fall_rule)
        evs = [PopulationEvaluator(b, cfg.brain_config(), episode, workers=cfg.workers)
               for b in ([built, half_step(built)] if cfg.step_check else [built])]
        closers = [ev.close for ev in evs]

        def local(which: int, genomes: np.ndarray, generation: int
                  ) -> tuple[np.ndarray, int]:
            worlds = build_worlds(built.morphology, generation_scenarios(cfg, generation),
                                  built.scale, built.spec.modelname, cfg.steps,
                                  substeps_factor=1 + which) if over_scenarios else None
            return scores(evs[which], genomes, cfg.objective, worlds, cfg.scenario_aggregate,
                          cfg.objective_weights, cfg.figures_on)

        def first(genomes: np.ndarray, generation: int) -> tuple[np.ndarray, int]:
            return local(0, genomes, generation)

        half = (lambda g, gen: local(1, g, gen)) if cfg.step_check else None

    def evaluate(genomes: np.ndarray, generation: int) -> tuple[np.ndarray, int]:
        score, steps = first(genomes, generation)
        if half is None:
            return score, steps
        checked, more = step_checked(score, np.asarray(genomes, dtype=float),
                                     lambda g: half(g, generation))
        return checked, steps + more

    def close() -> None:
        for c in closers:
            c()

    return evaluate, close


def evolve(config: RunConfig | dict | str | os.PathLike[str] | None = None,
           out: str | os.PathLike[str] | None = None, resume: bool = False,
           address: str | None = None,
           progress: Callable[[dict], None] | None = None,
           started: Callable[[Path], None] | None = None) -> EvolveSummary:
    """Evolve a gait: `config` is a RunConfig, a dict of its fields, or a TOML file (a run
    folder's config.toml reruns that run); `out` the run folder (default: a new one
    under runs/); `resume` continues the run in `out`.

    Interrupted (KeyboardInterrupt), the checkpoint of the last whole generation stays in
    `out` and `resume=True` continues it to the same result. `started(out)` is called
    once the folder is checked and taken, before the first generation.
    """
    from sim.variants import build_variant

    if config is None and resume and out is not None and (Path(out) / "config.toml").is_file():
        cfg = config_from_dict(load_config(Path(out) / "config.toml"))  # the run as it was
    elif config is None:
        cfg = config_from_dict(dict(QUICK))
    elif isinstance(config, RunConfig):
        cfg = config_from_dict(toml_safe(asdict(config)))
    elif isinstance(config, dict):
        cfg = config_from_dict(config)
    else:
        cfg = config_from_dict(load_config(config), str(config))
    if resume and out is None:
        raise ConfigError("resume needs out, the folder of the run to continue")
    folder = Path(out) if out is not None else default_out(cfg.model)
    built = build_variant(cfg.model, scale=cfg.scale, physics=cfg.physics)
    evaluation, close = make_evaluation(cfg, address)
    try:
        with RunFolder(folder).held(create=not resume) as held:
            run = EvolutionRun(held, cfg, built.joint_names, evaluation, resume=resume)
            if started is not None:
                started(folder)
            try:
                summary = run.run(progress)
            except KeyboardInterrupt:
                raise EvolutionInterrupted(len(run.history), folder, cfg.generations) from None
    finally:
        close()
    return EvolveSummary(**summary)


class EvolutionInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM during a run: the checkpoint of `generation` is in `out`."""

    def __init__(self, generation: int, out: Path, generations: int):
        super().__init__(f"interrupted after generation {generation}")
        self.generation, self.out, self.generations = generation, out, generations
