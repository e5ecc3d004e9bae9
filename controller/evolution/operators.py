"""The GA's three operators: REX crossover, boundary mutation, roulette selection.

All are vectorised over the children of one generation and draw from a caller-owned
``numpy.random.Generator``, so a run is reproducible from its seed.
"""

from __future__ import annotations

import numpy as np


def rex_children(parents: np.ndarray, n_children: int, n_parents: int,
                 rng: np.random.Generator, select: np.ndarray | None = None,
                 distribution: str = "uniform") -> np.ndarray:
    """REX (Kobayashi): child = G + Σ_i ξ_i (p_i − G) over n_parents parents.

    G is the parents' centroid and ξ_i has mean 0 and variance 1/n_parents (uniform on
    ±√(3/n_parents), or normal), which keeps the parents' mean and covariance in the
    children. `select` is an (n_children, n_parents) array of row indices into
    `parents` (e.g. from roulette selection); without it, parents are drawn uniformly
    without replacement.
    """
    pool = parents.shape[0]
    if select is None:
        if n_parents > pool:
            raise ValueError(f"REX needs {n_parents} parents, the pool has {pool}")
        select = np.argsort(rng.random((n_children, pool)), axis=1)[:, :n_parents]
    chosen = parents[select]  # (C, n_p, n)
    centroid = chosen.mean(axis=1, keepdims=True)
    if distribution == "uniform":
        half = np.sqrt(3.0 / n_parents)
        xi = rng.uniform(-half, half, (n_children, n_parents))
    elif distribution == "normal":
        xi = rng.normal(0.0, np.sqrt(1.0 / n_parents), (n_children, n_parents))
    else:
        raise ValueError(f"unknown REX distribution {distribution!r}; use uniform or normal")
    return centroid[:, 0, :] + np.einsum("cp,cpn->cn", xi, chosen - centroid)


def boundary_mutation(genomes: np.ndarray, lower: np.ndarray, upper: np.ndarray, rate: float,
                      rng: np.random.Generator, per: str = "individual") -> np.ndarray:
    """Set genes to their lower or upper bound (50/50); returns a new array.

    per="individual": each genome, with probability `rate`, gets one random gene set to a
    bound. per="gene": every gene independently, with probability `rate`.
    """
    out = genomes.copy()
    c, n = out.shape
    if per == "individual":
        mask = np.zeros((c, n), dtype=bool)
        hit = rng.random(c) < rate
        mask[np.flatnonzero(hit), rng.integers(0, n, c)[hit]] = True
    elif per == "gene":
        mask = rng.random((c, n)) < rate
    else:
        raise ValueError(f"unknown mutation mode {per!r}; use individual or gene")
    to_upper = rng.random((c, n)) < 0.5
    bound = np.where(to_upper, np.broadcast_to(upper, (c, n)), np.broadcast_to(lower, (c, n)))
    out[mask] = bound[mask]
    return out


def roulette_probabilities(fitness: np.ndarray, transform: str = "rank",
                           rank_scale: float = 0.2) -> np.ndarray:
    """Roulette-wheel probabilities from fitness of any sign (NaN counts as the worst).

    eq. (5) is often negative (the height penalty is −100 a step), so the raw value
    cannot be a roulette weight. Two transforms:

    - ``rank`` (default): weight exp(−rank / (rank_scale·P)), rank 0 the best. Invariant
      to the scale and sign of fitness; with rank_scale 0.2 the best fifth of the
      population holds 63 % of the wheel. On 20-D Rastrigin this converges where the
      shift below stalls (tests/test_evolution.py).
    - ``shift``: weight f − min f + 1 % of the spread: proportional to fitness, which
      gives little selection pressure when the spread is small against the values.
    """
    f = np.where(np.isnan(fitness), -np.inf, np.asarray(fitness, dtype=float))
    if transform == "rank":
        rank = np.empty(f.size)
        rank[np.argsort(-f, kind="stable")] = np.arange(f.size)
        w = np.exp(-rank / (rank_scale * f.size))
        w[~np.isfinite(f)] = 0.0
    elif transform == "shift":
        finite = np.isfinite(f)
        if not finite.any():
            return np.full(f.size, 1.0 / f.size)
        lo, hi = f[finite].min(), f[finite].max()
        w = np.where(finite, f - lo + 0.01 * (hi - lo), 0.0) if hi > lo else finite * 1.0
    else:
        raise ValueError(f"unknown roulette transform {transform!r}; use rank or shift")
    if w.sum() <= 0:
        return np.full(f.size, 1.0 / f.size)
    return w / w.sum()


def roulette_select(fitness: np.ndarray, shape: tuple[int, ...], rng: np.random.Generator,
                    transform: str = "rank", rank_scale: float = 0.2) -> np.ndarray:
    """Indices drawn with replacement by roulette, of the given shape."""
    p = roulette_probabilities(np.asarray(fitness, dtype=float), transform, rank_scale)
    return rng.choice(p.size, size=shape, p=p)
