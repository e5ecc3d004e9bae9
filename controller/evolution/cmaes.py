"""CMA-ES (the `cma` package) behind the same ask/tell interface as the GA.

Maximises fitness by telling cma the negated values. cma's own checkpoint format is a
pickle, which this project never loads, so a CMA-ES checkpoint stores the fitness of
every past generation instead and `restore` replays them into a freshly seeded optimiser:
ask() is deterministic for a seed, so the replayed state is the uninterrupted one.
"""

from __future__ import annotations

import json

import numpy as np

from controller.errors import ConfigError


class CmaEs:
    name = "cmaes"

    def __init__(self, population: int, lower: np.ndarray, upper: np.ndarray, seed: int,
                 sigma0_fraction: float = 0.15):
        try:
            import cma
        except ImportError:  # pragma: no cover - cma is a runtime dependency
            raise ConfigError("optimizer cmaes needs the cma package: pip install cma") from None
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.popsize, self.seed = int(population), int(seed)
        self.sigma0 = sigma0_fraction * float(np.max(self.upper - self.lower))
        self._cma = cma
        self._fresh()

    def _fresh(self) -> None:
        x0 = 0.5 * (self.lower + self.upper)
        opts = {"popsize": self.popsize, "seed": self.seed + 1,  # cma treats 0 as "random"
                "bounds": [self.lower.tolist(), self.upper.tolist()], "verbose": -9,
                "verb_log": 0, "verb_disp": 0, "maxiter": 10**9, "tolfun": 0, "tolx": 0,
                "tolfunhist": 0, "tolstagnation": 10**9}
        self.es = self._cma.CMAEvolutionStrategy(x0, self.sigma0, opts)
        self.history: list[np.ndarray] = []
        self._asked: np.ndarray | None = None
        self.population = np.tile(x0, (self.popsize, 1))
        self.fitness = np.full(self.popsize, np.nan)
        self.generation = 0

    def ask(self) -> tuple[np.ndarray, np.ndarray]:
        if self._asked is None:
            self._asked = np.array(self.es.ask())
            self.population = np.clip(self._asked, self.lower, self.upper)
            self.fitness = np.full(self.popsize, np.nan)
        return self.population, np.arange(self.popsize)

    def tell(self, rows: np.ndarray, fitness: np.ndarray) -> None:
        f = np.where(np.isnan(fitness), -np.inf, np.asarray(fitness, dtype=float))
        self.fitness[rows] = f
        finite = np.where(np.isfinite(self.fitness), self.fitness, -1e300)
        assert self._asked is not None, "tell() without ask()"
        self.es.tell(list(self._asked), list(-finite))
        self.history.append(self.fitness.copy())
        self._asked = None
        self.generation += 1

    def best(self) -> tuple[np.ndarray, float]:
        i = int(np.nanargmax(self.fitness))
        return self.population[i].copy(), float(self.fitness[i])

    def state(self) -> dict[str, np.ndarray]:
        return {"history": np.array(self.history).reshape(len(self.history), self.popsize),
                "generation": np.array(self.generation),
                "config": np.array(json.dumps({"popsize": self.popsize, "seed": self.seed,
                                               "sigma0": self.sigma0}))}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        self._fresh()
        for f in np.asarray(state["history"], dtype=float):
            self.ask()
            self.tell(np.arange(self.popsize), f)
