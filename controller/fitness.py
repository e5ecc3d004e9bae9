"""Fitness, eq. (5), accumulated per step and reported term by term.

    E = Σ_t ( α (cos θ1/D1 + cos θ2/D2) + β cos μ + γ cos ω − P )

with P = `penalty` in a step whose torso-centre height is outside the model's band.
Each term's running sum is kept apart (like Gymnasium's ``info``), so a run can say how
much of E came from heading, from posture and from the height penalty.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controller.interfaces import BodyState
from controller.observation import EyeGeometry

PENALTY = 100.0
TERMS = ("heading", "pitch", "roll", "penalty")


class FitnessSpec(NamedTuple):
    weights: tuple[float, float, float]  # α, β, γ
    height_band_m: tuple[float, float]
    penalty: float = PENALTY


def step_terms(spec: FitnessSpec, geometry: EyeGeometry, body: BodyState) -> np.ndarray:
    """The four terms of one step, shape (4, ...): heading, pitch, roll, −penalty."""
    alpha, beta, gamma = spec.weights
    lo, hi = spec.height_band_m
    h = np.asarray(body.torso_height)
    out = np.empty((4, *h.shape))
    np.multiply(alpha, (np.cos(geometry.angle) / geometry.distance).sum(axis=-1), out=out[0, ...])
    np.multiply(beta, np.cos(body.pitch), out=out[1, ...])
    np.multiply(gamma, np.cos(body.roll), out=out[2, ...])
    in_band = (h >= lo) & (h <= hi)  # NaN height counts as out of band
    np.multiply(-spec.penalty, ~in_band, out=out[3, ...])
    return out


class FitnessAccumulator:
    """Running sums of the eq. (5) terms for P individuals (kept term-major, (4, P))."""

    def __init__(self, spec: FitnessSpec, population: int):
        self.spec = spec
        self.sums = np.zeros((len(TERMS), population))
        self.in_band_steps = np.zeros(population, dtype=np.int64)
        self.active_steps = np.zeros(population, dtype=np.int64)
        self.steps = 0

    def add(self, geometry: EyeGeometry, body: BodyState, active: np.ndarray | None = None):
        """Add one step; rows where `active` is False (stopped early) add nothing."""
        terms = step_terms(self.spec, geometry, body).reshape(self.sums.shape)
        in_band = terms[3] == 0.0
        if active is not None:
            terms *= active
            in_band &= active
            self.active_steps += active
        else:
            self.active_steps += 1
        self.sums += terms
        self.in_band_steps += in_band
        self.steps += 1

    @property
    def total(self) -> np.ndarray:
        return self.sums.sum(axis=0)

    def terms(self) -> dict[str, np.ndarray]:
        return {name: self.sums[i] for i, name in enumerate(TERMS)}
