"""The paper's GA as an ask/tell optimiser: elitism, roulette, REX, boundary mutation.

Reading of Table 1 (docs/evolution.md): "selection rate 0.1" = the best 10 % of each
generation survive unchanged (elites; their fitness is kept, the physics being
deterministic); the other 90 % are REX children of roulette-selected parents (an
exponential-rank wheel, see operators.roulette_probabilities), clipped to the bounds,
then boundary-mutated at "mutation rate 0.1" per individual (configurable to per gene).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass

import numpy as np

from controller.errors import ConfigError
from controller.evolution.operators import boundary_mutation, rex_children, roulette_select

MAX_REX_PARENTS = 1000  # REX draws (children × parents) weights: bounded memory


@dataclass(frozen=True)
class GaConfig:
    population: int = 200
    selection_rate: float = 0.1
    mutation_rate: float = 0.1
    mutation_per: str = "individual"  # or "gene"
    rex_parents: int | None = None  # None: n + 1 (Kobayashi's default)
    rex_distribution: str = "uniform"  # or "normal"
    init_scale: float = 0.5  # initial genes uniform on ±init_scale × bound
    roulette: str = "rank"  # fitness → wheel transform: rank or shift (operators.py)
    rank_scale: float = 0.2

    def __post_init__(self) -> None:
        for name, kind in (("population", int), ("selection_rate", float),
                           ("mutation_rate", float), ("mutation_per", str),
                           ("rex_distribution", str), ("init_scale", float), ("roulette", str),
                           ("rank_scale", float)):
            v = getattr(self, name)
            ok = (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                  if kind is float else isinstance(v, kind) and not isinstance(v, bool))
            if not ok:
                what = "number" if kind is float else kind.__name__
                raise ConfigError(f"ga.{name} must be a {what}, got {v!r}")
        if self.rex_parents is not None and (isinstance(self.rex_parents, bool) or not isinstance(
                self.rex_parents, int) or not 2 <= self.rex_parents <= MAX_REX_PARENTS):
            raise ConfigError(f"ga.rex_parents must be a whole number from 2 to "
                              f"{MAX_REX_PARENTS} (or absent: n + 1), got {self.rex_parents!r}")
        if not 0 < self.init_scale <= 1:
            raise ConfigError(f"ga.init_scale must be in (0, 1] (a fraction of the gene "
                              f"bound), got {self.init_scale}")
        if not 0 < self.rank_scale <= 10:
            raise ConfigError(f"ga.rank_scale must be in (0, 10], got {self.rank_scale}")
        if self.population < 4:
            raise ConfigError(f"population must be at least 4, got {self.population}")
        if not 0 < self.selection_rate < 1:
            raise ConfigError(f"selection rate must be in (0, 1), got {self.selection_rate}")
        if not 0 <= self.mutation_rate <= 1:
            raise ConfigError(f"mutation rate must be in [0, 1], got {self.mutation_rate}")
        if self.mutation_per not in ("individual", "gene"):
            raise ConfigError(f"mutation_per must be individual or gene, got "
                              f"{self.mutation_per!r}")
        if self.roulette not in ("rank", "shift"):
            raise ConfigError(f"roulette must be rank or shift, got {self.roulette!r}")
        if self.rex_distribution not in ("uniform", "normal"):
            raise ConfigError(f"rex_distribution must be uniform or normal, got "
                              f"{self.rex_distribution!r}")

    def elites(self) -> int:
        return max(1, math.ceil(self.selection_rate * self.population))


class GeneticAlgorithm:
    """ask() a population, tell() its fitness (higher is better); repeat."""

    name = "rex"

    def __init__(self, config: GaConfig, lower: np.ndarray, upper: np.ndarray, seed: int):
        self.config = config
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.n = self.lower.size
        self.n_parents = config.rex_parents or self.n + 1
        self.rng = np.random.default_rng(seed)
        mid, half = 0.5 * (self.upper + self.lower), 0.5 * (self.upper - self.lower)
        self.population = mid + config.init_scale * half * self.rng.uniform(
            -1, 1, (config.population, self.n))
        self.fitness = np.full(config.population, np.nan)  # NaN: not yet evaluated
        self.generation = 0
        # Over scenarios drawn afresh each generation, an elite's score belongs to the
        # scenarios it met: it is scored again with everyone else, never carried over.
        self.rescore_elites = False

    def seed_from(self, genome: np.ndarray, spread: float) -> None:
        """Start around a known genome instead (a curriculum: from a paper gait to a robust
        one): the genome itself, and the rest of the population within ±spread × the gene
        bound of it, uniformly, clipped to the bounds."""
        g = np.clip(np.asarray(genome, dtype=float), self.lower, self.upper)
        half = 0.5 * (self.upper - self.lower)
        self.population = np.clip(g + spread * half * self.rng.uniform(
            -1, 1, self.population.shape), self.lower, self.upper)
        self.population[0] = g

    def ask(self) -> tuple[np.ndarray, np.ndarray]:
        """(genomes to evaluate, their row indices); elites already have a fitness.

        Once every individual of the current generation has its fitness, this first
        breeds the next generation.
        """
        if not np.isnan(self.fitness).any():
            self._breed()
        todo = np.flatnonzero(np.isnan(self.fitness))
        return self.population[todo], todo

    def tell(self, rows: np.ndarray, fitness: np.ndarray) -> None:
        """Record the fitness of the asked rows (NaN fitness counts as the worst)."""
        f = np.asarray(fitness, dtype=float)
        self.fitness[rows] = np.where(np.isnan(f), -np.inf, f)

    def best(self) -> tuple[np.ndarray, float]:
        i = int(np.nanargmax(self.fitness))
        return self.population[i].copy(), float(self.fitness[i])

    def _breed(self) -> None:
        cfg, rng = self.config, self.rng
        order = np.argsort(-self.fitness, kind="stable")
        elite = order[: cfg.elites()]
        n_children = cfg.population - elite.size
        select = roulette_select(self.fitness, (n_children, self.n_parents), rng,
                                 cfg.roulette, cfg.rank_scale)
        children = rex_children(self.population, n_children, self.n_parents, rng, select,
                                cfg.rex_distribution)
        children = np.clip(children, self.lower, self.upper)
        children = boundary_mutation(children, self.lower, self.upper, cfg.mutation_rate, rng,
                                     cfg.mutation_per)
        self.population = np.concatenate((self.population[elite], children))
        self.fitness = np.concatenate((self.fitness[elite], np.full(n_children, np.nan)))
        if self.rescore_elites:
            self.fitness[:] = np.nan
        self.generation += 1

    # Checkpointing: plain arrays and a JSON string, never pickle.
    def state(self) -> dict[str, np.ndarray]:
        return {
            "population": self.population,
            "fitness": self.fitness,
            "generation": np.array(self.generation),
            "rng": np.array(json.dumps(self.rng.bit_generator.state)),
            "config": np.array(json.dumps(asdict(self.config))),
        }

    def restore(self, state: dict[str, np.ndarray]) -> None:
        self.population = np.array(state["population"], dtype=float)
        self.fitness = np.array(state["fitness"], dtype=float)
        self.generation = int(state["generation"])
        self.rng.bit_generator.state = json.loads(str(state["rng"]))
