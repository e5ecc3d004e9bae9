"""One evolution run in a folder: config, history, checkpoint, best genome, plot.

Also the run's configuration (`RunConfig`, read back from a folder's `config.toml` or a
preset) and `evolve()`, which wires a model, an evaluator (local threads or Ray) and an
optimiser into a run: what `trex evolve` calls.

The folder holds ``config.toml`` (what the run is), ``history.csv`` (one row per
generation), ``checkpoint.npz`` (written atomically after every generation),
``best.npz`` (the best genome so far, a normal genome file) and ``fitness.png``.
`--resume` reloads the checkpoint and continues; the physics is deterministic and the
optimiser's random state is in the checkpoint, so a resumed run ends with exactly the
history and result of an uninterrupted one.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sys
import time
import zipfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from controller import genome as genome_io
from controller.atomic import atomic_path, write_text_atomic
from controller.brain import BrainConfig, brain_from_dict, brain_to_dict
from controller.errors import ConfigError, FileFormatError, TrexError
from controller.evolution.cmaes import CmaEs
from controller.evolution.ga import GaConfig, GeneticAlgorithm

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

HISTORY_COLUMNS = ("generation", "best", "mean", "std", "best_so_far", "evaluations",
                   "physics_steps", "wall_s")
CHECKPOINT = "checkpoint.npz"
# Settings that define the run; the rest (workers, backend, generations) may change on resume.
IDENTITY = ("model", "scale", "optimizer", "population", "steps", "seed", "early_stop",
            "ga", "brain")


@dataclass
class RunConfig:
    model: str = "tail"
    scale: float = 1.0
    optimizer: str = "rex"
    population: int = 200
    generations: int = 600
    steps: int = 3000
    seed: int = 0
    workers: int = 2
    early_stop: bool = False
    backend: str = "local"
    ga: dict = field(default_factory=lambda: asdict(GaConfig()))
    brain: dict = field(default_factory=lambda: brain_to_dict(BrainConfig()))

    def identity(self) -> dict:
        d = asdict(self)
        return {k: d[k] for k in IDENTITY}

    def brain_config(self) -> BrainConfig:
        return brain_from_dict(self.brain)


def make_optimizer(cfg: RunConfig, lower: np.ndarray, upper: np.ndarray):
    if cfg.optimizer == "rex":
        return GeneticAlgorithm(GaConfig(**{**cfg.ga, "population": cfg.population}),
                                lower, upper, cfg.seed)
    if cfg.optimizer == "cmaes":
        return CmaEs(cfg.population, lower, upper, cfg.seed)
    raise ConfigError(f"unknown optimizer {cfg.optimizer!r}; choose rex or cmaes")


def _differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k}: run has {va!r}, now {vb!r}")
    return out


class EvolutionRun:
    """Drives an optimiser against an evaluation function, one generation at a time."""

    def __init__(self, out: Path, cfg: RunConfig, joint_names: tuple[str, ...],
                 evaluate: Callable[[np.ndarray], tuple[np.ndarray, int]], resume: bool):
        self.out, self.cfg, self.joint_names, self.evaluate = Path(out), cfg, joint_names, evaluate
        lower, upper = genome_io.bounds()
        self.opt = make_optimizer(cfg, lower, upper)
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
        if self.out.exists() and any(self.out.iterdir()):
            raise ConfigError(f"{self.out} already holds files; continue it with resume "
                              f"(--resume) or choose another out folder")
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"cannot create {self.out}: {e.strerror}") from None
        import tomli_w

        write_text_atomic(self.out / "config.toml", tomli_w.dumps(_toml_safe(asdict(self.cfg))))

    def _load(self) -> None:
        path = self.out / CHECKPOINT
        if not path.is_file():
            raise FileFormatError(f"{path}: no checkpoint to resume from; start the run "
                                  f"without resume (--resume)")
        try:
            saved = tomllib.loads((self.out / "config.toml").read_text())
        except (OSError, tomllib.TOMLDecodeError) as e:
            raise FileFormatError(f"{self.out / 'config.toml'}: unreadable ({e})") from None
        diffs = _differences(RunConfig(**{**asdict(RunConfig()), **saved}).identity(),
                             self.cfg.identity())
        if diffs:
            raise ConfigError(f"resume: {self.out} is a different run ({'; '.join(diffs)})")
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
            meta = json.loads(str(data.pop("meta")))
            opt_state = {k[4:]: v for k, v in data.items() if k.startswith("opt_")}
            self.opt.restore(opt_state)
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError,
                EOFError) as e:
            raise FileFormatError(f"{path}: corrupt or truncated checkpoint ({e}); it was not "
                                  f"used. Restore it or start afresh in another folder") from None
        self.history = meta["history"]
        self.evaluations, self.physics_steps = meta["evaluations"], meta["physics_steps"]
        self.wall_before = meta["wall_s"]
        self.best_fitness = meta["best_fitness"]
        self.best_genome = np.asarray(data["best_genome"], dtype=float)

    def _save(self) -> None:
        assert self.best_genome is not None, "saved before the first generation"
        meta = {"history": self.history, "evaluations": self.evaluations,
                "physics_steps": self.physics_steps, "wall_s": self.wall_s(),
                "best_fitness": self.best_fitness, "generation": len(self.history)}
        arrays = {f"opt_{k}": v for k, v in self.opt.state().items()}
        with atomic_path(self.out / CHECKPOINT, suffix=".npz") as tmp, open(tmp, "wb") as f:
            np.savez(f, meta=np.array(json.dumps(meta)), best_genome=self.best_genome,
                     **arrays)
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=HISTORY_COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(self.history)
        write_text_atomic(self.out / "history.csv", buf.getvalue())
        genome_io.save(self.out / "best.npz", self.best_genome, genome_io.GenomeMeta(
            model=self.cfg.model, joint_names=list(self.joint_names),
            fitness=self.best_fitness, seed=self.cfg.seed,
            extra={"optimizer": self.cfg.optimizer, "generation": len(self.history),
                   "steps": self.cfg.steps, "scale": self.cfg.scale, "brain": self.cfg.brain}))

    # -- loop -----------------------------------------------------------------------
    def wall_s(self) -> float:
        running = time.perf_counter() - self._t0 if self._t0 is not None else 0.0
        return self.wall_before + running

    def run(self, progress: Callable[[dict], None] | None = None) -> dict:
        self._t0 = time.perf_counter()
        while len(self.history) < self.cfg.generations:
            genomes, rows = self.opt.ask()
            fitness, steps = self.evaluate(genomes)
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
        if best > self.best_fitness or self.best_genome is None:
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


def _toml_safe(d: dict) -> dict:
    """TOML has no null: drop None values (their defaults are restored on load)."""
    return {k: _toml_safe(v) if isinstance(v, dict) else v for k, v in d.items() if v is not None}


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


def environment_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else os.cpu_count() or 1)


# -- configurations -----------------------------------------------------------------------
# A bare `trex evolve` is a quick demonstration that finishes in about a minute on 2 cores.
QUICK = {"model": "tail", "population": 60, "generations": 25, "steps": 1200}
# Table 1 of the paper, exactly (docs/evolution.md explains the reading of its rates).
PRESETS: dict[str, dict] = {
    "quick": dict(QUICK),
    "paper": {"model": "tail", "population": 200, "generations": 600, "steps": 3000,
              "ga": {"mutation_rate": 0.1, "selection_rate": 0.1}},
}
# (parameter, low, high) for the whole numbers of a configuration.
LIMITS = (("population", 4, 100_000), ("generations", 1, 1_000_000),
          ("steps", 1, 10_000_000), ("seed", 0, 2**63 - 1), ("workers", 1, 1024))


def _field_types() -> dict[str, type]:
    return {"model": str, "scale": float, "optimizer": str, "population": int,
            "generations": int, "steps": int, "seed": int, "workers": int,
            "early_stop": bool, "backend": str, "ga": dict, "brain": dict}


def config_from_dict(raw: object, where: str | None = None) -> RunConfig:
    """A RunConfig from plain data (a config.toml, a preset, a notebook's dict), checked
    key by key: an unknown key or a bad value is refused with the key's name."""
    from sim.variants import morphology

    at = f"{where}: " if where else ""
    if not isinstance(raw, dict):
        raise ConfigError(f"{at}expected a table of settings")
    types = _field_types()
    for key, value in raw.items():
        if key not in types:
            raise ConfigError(f"{at}unknown key {key!r}; known: {', '.join(types)}")
        want = types[key]
        ok = (isinstance(value, bool) if want is bool else
              isinstance(value, int | float) and not isinstance(value, bool) if want is float
              else isinstance(value, int) and not isinstance(value, bool) if want is int
              else isinstance(value, want))
        if not ok:
            raise ConfigError(f"{at}{key} must be a {want.__name__}, got {value!r}")
    d = {**asdict(RunConfig()), **raw}
    if "scale" not in raw:
        d["scale"] = morphology(d["model"]).default_scale  # the rig evolves at its own 1:20
    morphology(d["model"])
    for key, lo, hi in LIMITS:
        if not lo <= d[key] <= hi:
            raise ConfigError(f"{at}{key} must be between {lo} and {hi}, got {d[key]}")
    if not (math.isfinite(d["scale"]) and 0.001 <= d["scale"] <= 10):
        raise ConfigError(f"{at}scale must be in [0.001, 10], got {d['scale']}")
    if d["optimizer"] not in ("rex", "cmaes"):
        raise ConfigError(f"{at}optimizer must be rex or cmaes, got {d['optimizer']!r}")
    if d["backend"] not in ("local", "ray"):
        raise ConfigError(f"{at}backend must be local or ray, got {d['backend']!r}")
    ga = {**asdict(GaConfig()), **raw.get("ga", {})}
    known_ga = set(asdict(GaConfig()))
    for key in ga:
        if key not in known_ga:
            raise ConfigError(f"{at}unknown key ga.{key}; known: {', '.join(known_ga)}")
    ga.pop("population")
    try:
        GaConfig(**ga, population=d["population"])
        brain_from_dict(d["brain"], "brain")
    except TypeError as e:
        raise ConfigError(f"{at}ga: {e}") from None
    except TrexError as e:
        raise ConfigError(f"{at}{e}") from None
    d["ga"] = ga
    return RunConfig(**d)


def load_config(path: str | os.PathLike[str]) -> dict:
    """The settings a TOML file holds (a run folder's config.toml, or a user's own)."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise FileFormatError(f"{path}: no such configuration file") from None
    except IsADirectoryError:
        raise FileFormatError(f"{path}: is a folder; give its config.toml") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise FileFormatError(f"{path}: not a TOML configuration ({e})") from None


def merge_settings(*layers: dict) -> dict:
    """Later layers override earlier ones; the `ga` and `brain` tables merge key by key."""
    out: dict = {}
    for layer in layers:
        for k, v in layer.items():
            if k in ("ga", "brain") and isinstance(v, dict) and isinstance(out.get(k), dict):
                out[k] = {**out[k], **v}
            else:
                out[k] = v
    return out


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


def make_evaluation(cfg: RunConfig, address: str | None = None
                    ) -> tuple[Callable[[np.ndarray], tuple[np.ndarray, int]],
                               Callable[[], None]]:
    """(genomes → (fitness, physics steps), close) on the configured backend."""
    if cfg.backend == "ray":
        from sim.ray_backend import RayEvaluation

        remote = RayEvaluation(cfg.model, cfg.scale, cfg.brain, cfg.steps, cfg.early_stop,
                               address=address)
        return remote, remote.close
    from sim.evaluator import EpisodeSpec, PopulationEvaluator
    from sim.variants import build_variant

    ev = PopulationEvaluator(build_variant(cfg.model, scale=cfg.scale), cfg.brain_config(),
                             EpisodeSpec(steps=cfg.steps, early_stop=cfg.early_stop),
                             workers=cfg.workers)

    def evaluate(genomes: np.ndarray) -> tuple[np.ndarray, int]:
        r = ev.evaluate(genomes)
        return r.fitness, r.physics_steps

    return evaluate, ev.close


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

    if config is None:
        cfg = config_from_dict(dict(QUICK))
    elif isinstance(config, RunConfig):
        cfg = config_from_dict(_toml_safe(asdict(config)))
    elif isinstance(config, dict):
        cfg = config_from_dict(config)
    else:
        cfg = config_from_dict(load_config(config), str(config))
    if resume and out is None:
        raise ConfigError("resume needs out, the folder of the run to continue")
    folder = Path(out) if out is not None else default_out(cfg.model)
    built = build_variant(cfg.model, scale=cfg.scale)
    evaluation, close = make_evaluation(cfg, address)
    try:
        run = EvolutionRun(folder, cfg, built.joint_names, evaluation, resume=resume)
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
