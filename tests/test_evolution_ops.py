"""GA operators and the optimisers, on their own (no physics)."""

from __future__ import annotations

import numpy as np
import pytest

from controller.evolution.cmaes import CmaEs
from controller.evolution.ga import GaConfig, GeneticAlgorithm
from controller.evolution.operators import (
    boundary_mutation,
    rex_children,
    roulette_probabilities,
    roulette_select,
)


def test_rex_children_keep_parents_mean_and_covariance():
    rng = np.random.default_rng(0)
    n = 5
    cov = np.array([[2.0, 0.6, 0, 0, 0], [0.6, 1.0, 0.3, 0, 0], [0, 0.3, 0.5, 0, 0],
                    [0, 0, 0, 1.5, -0.4], [0, 0, 0, -0.4, 0.8]])
    parents = rng.multivariate_normal([1, -2, 0.5, 3, 0], cov, size=n + 1)
    # All children from the same n + 1 parents: E[child] = centroid, Cov = parents' Cov.
    select = np.tile(np.arange(n + 1), (40000, 1))
    for dist in ("uniform", "normal"):
        kids = rex_children(parents, 40000, n + 1, rng, select, dist)
        centroid = parents.mean(axis=0)
        parent_cov = np.cov(parents.T, bias=True)
        np.testing.assert_allclose(kids.mean(axis=0), centroid, atol=0.03)
        np.testing.assert_allclose(np.cov(kids.T, bias=True), parent_cov, atol=0.05)


def test_boundary_mutation_only_bounds_at_the_stated_rate():
    rng = np.random.default_rng(1)
    lo, hi = np.full(10, -4.0), np.full(10, 4.0)
    g = rng.uniform(-1, 1, (20000, 10))
    per_gene = boundary_mutation(g, lo, hi, 0.1, rng, per="gene")
    changed = per_gene != g
    assert set(np.unique(per_gene[changed])) <= {-4.0, 4.0}
    assert changed.mean() == pytest.approx(0.1, abs=0.005)
    assert (per_gene[changed] == 4.0).mean() == pytest.approx(0.5, abs=0.02)
    per_ind = boundary_mutation(g, lo, hi, 0.1, rng, per="individual")
    rows = (per_ind != g).sum(axis=1)
    assert set(np.unique(rows)) == {0, 1}
    assert (rows == 1).mean() == pytest.approx(0.1, abs=0.006)


@pytest.mark.parametrize("transform", ["rank", "shift"])
def test_roulette_frequencies_match_probabilities(transform):
    rng = np.random.default_rng(2)
    fitness = np.array([-300.0, -120.0, -50.0, 10.0, 400.0, -1e5, 55.0, 0.0])
    p = roulette_probabilities(fitness, transform)
    assert np.all(p > 0) and p.sum() == pytest.approx(1.0)
    assert np.argmax(p) == 4 and np.argmin(p) == 5
    draws = roulette_select(fitness, (200_000,), rng, transform)
    counts = np.bincount(draws, minlength=fitness.size)
    expected = p * draws.size
    chi2 = float(((counts - expected) ** 2 / expected).sum())
    assert chi2 < 24.32, chi2  # chi-square, 7 degrees of freedom, p = 0.001


def test_roulette_handles_nan_equal_and_all_bad():
    p = roulette_probabilities(np.array([np.nan, 1.0, 2.0]))
    assert p[0] == 0 and p[2] > p[1]
    np.testing.assert_allclose(roulette_probabilities(np.full(4, -7.0), "shift"), 0.25)
    np.testing.assert_allclose(roulette_probabilities(np.full(3, np.nan)), 1 / 3)


def rastrigin(x: np.ndarray) -> np.ndarray:
    return -(10 * x.shape[1] + (x**2 - 10 * np.cos(2 * np.pi * x)).sum(axis=1))


def test_ga_solves_20d_rastrigin_within_budget():
    """Budget 300 generations × population 100 (27 000 evaluations): best ≥ −15 (optimum 0)."""
    lo, hi = np.full(20, -5.12), np.full(20, 5.12)
    ga = GeneticAlgorithm(GaConfig(population=100), lo, hi, seed=1)
    start = None
    for _ in range(300):
        x, rows = ga.ask()
        ga.tell(rows, rastrigin(x))
        start = ga.best()[1] if start is None else start
    assert ga.best()[1] >= -15.0, ga.best()[1]
    assert start < -150.0  # it really had to search


def test_ga_elites_survive_and_state_round_trips():
    lo, hi = np.full(6, -1.0), np.full(6, 1.0)
    ga = GeneticAlgorithm(GaConfig(population=20), lo, hi, seed=4)
    x, rows = ga.ask()
    ga.tell(rows, -np.abs(x).sum(axis=1))
    best, _ = ga.best()
    x2, rows2 = ga.ask()
    assert rows2.size == 18 and np.any(np.all(ga.population == best, axis=1))
    assert np.all((x2 >= lo) & (x2 <= hi))
    clone = GeneticAlgorithm(GaConfig(population=20), lo, hi, seed=999)
    clone.restore({k: np.array(v) for k, v in ga.state().items()})
    ga.tell(rows2, -np.abs(x2).sum(axis=1))
    clone.tell(rows2, -np.abs(x2).sum(axis=1))
    np.testing.assert_array_equal(ga.ask()[0], clone.ask()[0])


def test_cmaes_improves_and_replays_its_state():
    lo, hi = np.full(8, -5.0), np.full(8, 5.0)
    es = CmaEs(16, lo, hi, seed=3)
    for _ in range(40):
        x, rows = es.ask()
        es.tell(rows, rastrigin(x))
    assert es.best()[1] > -60  # from about -150 at the start
    state = es.state()
    following = es.ask()[0].copy()
    # cma draws from numpy's global generator, seeded when an optimiser is made: a resumed
    # process makes a fresh one and replays the history, so it asks exactly the same next.
    replayed = CmaEs(16, lo, hi, seed=3)
    replayed.restore(state)
    np.testing.assert_array_equal(replayed.ask()[0], following)


def test_a_seeded_population_starts_around_its_genome_and_rescores_elites_on_request():
    lo, hi = np.full(5, -4.0), np.full(5, 4.0)
    ga = GeneticAlgorithm(GaConfig(population=20), lo, hi, seed=2)
    g = np.array([3.9, -3.9, 0.0, 1.0, -1.0])
    ga.seed_from(g, 0.05)
    np.testing.assert_array_equal(ga.population[0], g)
    assert np.abs(ga.population - g).max() <= 0.05 * 4.0 + 1e-12
    assert ga.population.max() <= 4.0 and ga.population.min() >= -4.0
    genomes, rows = ga.ask()
    ga.tell(rows, -np.abs(genomes).sum(axis=1))
    _, kept = ga.ask()
    assert len(kept) < 20  # elites keep their scores by default
    ga.rescore_elites = True
    ga.tell(kept, np.zeros(len(kept)))
    _, again = ga.ask()
    assert len(again) == 20  # over fresh scenarios every individual is scored again
