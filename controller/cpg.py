"""Matsuoka's oscillator in Taga's form, eq. (1)–(3), batched over a population.

    (1/T_r) dx_i/dt + x_i = −Σ_j a_ij y_j − b z_i + u_i + s_i
    (1/T_a) dz_i/dt + z_i = y_i
    y_i = max(0, x_i)

T_r and T_a are rates (1/s), as the paper writes them. The state of N neurons is one
``(P, 2N)`` array ``[x_1..x_N, z_1..z_N]``. The integrator is Heun's method (explicit
trapezoid) on substeps small enough that T·h ≤ `MAX_RATE_STEP`; that keeps the frequency
within 0.3 % and the amplitude within 0.5 % of a fine-step reference over every rate the
genome can produce (tests/test_cpg.py), at two derivative evaluations per substep, so a
whole tick costs a few dozen numpy operations however large the population is.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

MAX_RATE_STEP = 0.17  # largest T·h per substep; accuracy measured in tests/test_cpg.py


def two_neuron_network(a: float) -> np.ndarray:
    """Inhibition matrix of one mutually inhibiting pair."""
    return np.array([[0.0, a], [a, 0.0]])


def two_leg_network(a: float, c: float) -> np.ndarray:
    """Neurons (left extensor, left flexor, right extensor, right flexor).

    Within a leg the pair inhibits with weight `a`; across legs each extensor inhibits
    the other extensor and each flexor the other flexor with weight `c`, which locks
    the legs in anti-phase.
    """
    A = np.zeros((4, 4))
    A[0, 1] = A[1, 0] = A[2, 3] = A[3, 2] = a
    A[0, 2] = A[2, 0] = A[1, 3] = A[3, 1] = c
    return A


def substeps_for(max_rate: float, dt: float) -> int:
    """Substeps per tick so that the fastest rate keeps T·h ≤ MAX_RATE_STEP."""
    return max(1, math.ceil(max_rate * dt / MAX_RATE_STEP - 1e-12))


class CpgInputs(NamedTuple):
    """Per-tick inputs; each broadcasts against the population axis."""

    tonic: np.ndarray  # u_i, (P, N)
    feedback: np.ndarray | float = 0.0  # s_i, (P, N) or 0
    rate_scale: np.ndarray | float = 1.0  # k, (P, 1) or scalar: T_r and T_a both × k
    fatigue: np.ndarray | None = None  # b per row (P, 1); None: the network's shared b


class MatsuokaCpg:
    """P copies of a network of N Matsuoka neurons, with their state.

    The network (inhibition weights, base rates T_r and T_a, fatigue gain b) is shared;
    the per-tick inputs (tonic input, feedback, a rate scale, optionally a per-row b)
    are per row. The state lives in a preallocated buffer ``[x, z, y]`` so that one
    matmul gives the bracket of eq. (1)–(2) for all neurons without copying.
    """

    def __init__(self, inhibition: np.ndarray, t_r: float, t_a: float, b: float, dt: float,
                 population: int = 1, max_rate_scale: float = 1.0):
        A = np.asarray(inhibition, dtype=float)
        n = A.shape[0]
        if A.shape != (n, n) or np.any(np.diag(A) != 0):
            raise ValueError("inhibition must be square with a zero diagonal")
        self.n, self.population = n, int(population)
        self.t_r, self.t_a, self.b, self.dt = float(t_r), float(t_a), float(b), float(dt)
        self.substeps = substeps_for(max(t_r, t_a) * max_rate_scale, dt)
        self.h = dt / self.substeps
        h_rates = self.h * np.concatenate((np.full(n, t_r), np.full(n, t_a)))
        # Rows: dx, dz (already × h·T); columns: x, z, y = max(0, x), drive u + s. One
        # matmul with the buffer [x; z; y; u + s] gives h·dS/dt for every neuron. The
        # buffer is neuron-major, (4N, P), so every block is a contiguous slab however
        # large P is (a population-first layout makes each block a strided view, which
        # costs numpy about twice as much per operation at P = 200).
        M = np.zeros((2 * n, 4 * n))
        M[:n, :n] = -np.eye(n)  # dx <- −x
        M[:n, n:2 * n] = -self.b * np.eye(n)  # dx <- −b z
        M[n:, n:2 * n] = -np.eye(n)  # dz <- −z
        M[:n, 2 * n:3 * n] = -A  # dx <- −Σ a_ij y_j
        M[n:, 2 * n:3 * n] = np.eye(n)  # dz <- +y
        M[:n, 3 * n:] = np.eye(n)  # dx <- +u + s
        self._M = M * h_rates[:, None]
        self._M_no_b = self._M.copy()
        self._M_no_b[:n, n:2 * n] = 0.0
        self._h_rate_x = h_rates[:n, None]
        self._buf = np.zeros((4 * n, self.population))  # [x; z; y; u + s]
        self._trial = np.zeros((4 * n, self.population))  # the same for Heun's predictor

    @property
    def state(self) -> np.ndarray:
        """[x_1..x_N, z_1..z_N] of every row, shape (P, 2N) (a view)."""
        return self._buf[: 2 * self.n].T

    @property
    def x_block(self) -> np.ndarray:
        """x of every neuron, neuron-major (N, P) (a view, for callers that stay so)."""
        return self._buf[: self.n]

    def reset(self, kick: np.ndarray | None = None) -> None:
        """Rest state plus a small asymmetric kick on x that picks the starting phase."""
        if kick is None:
            kick = np.zeros(self.n)
            kick[0] = 0.1
        self.restart(slice(None), kick)

    def restart(self, rows: np.ndarray | slice, kick: np.ndarray) -> None:
        """The rows `rows` (a (P,) mask, or a slice) back to rest plus `kick`, the others
        untouched: a network stilled for long has decayed to a symmetric state it cannot
        oscillate out of."""
        i = rows if isinstance(rows, slice) else np.flatnonzero(rows)
        self._buf[:, i] = 0.0
        self._buf[: self.n, i] = np.asarray(kick, dtype=float)[:, None]

    def output(self) -> np.ndarray:
        """y = max(0, x), shape (P, N)."""
        return np.maximum(self._buf[: self.n], 0.0).T

    def step(self, inputs: CpgInputs) -> None:
        """Advance one control tick (Heun's method on `substeps` substeps).

        Inputs are population-first like everything else; passing transposed views of
        neuron-major arrays (as the controller does) makes every copy here contiguous.
        """
        n, buf, trial = self.n, self._buf, self._trial
        s, trial_s = buf[: 2 * n], trial[: 2 * n]
        np.add(np.asarray(inputs.tonic).T, np.asarray(inputs.feedback).T, out=buf[3 * n :])
        trial[3 * n :] = buf[3 * n :]
        b, k = inputs.fatigue, inputs.rate_scale
        per_row_rate = not (isinstance(k, float) and k == 1.0)
        if per_row_rate:
            k = np.ascontiguousarray(np.asarray(k).T)  # (1, P)
        half_k = 0.5 * k
        if b is not None:
            b = np.asarray(b).T * self._h_rate_x  # (N, P): h·T_r·b
        M = self._M if b is None else self._M_no_b
        for _ in range(self.substeps):
            f1 = self._bracket(buf, M, b)  # h·dS/dt = k·f
            np.multiply(f1, k, out=trial_s) if per_row_rate else np.copyto(trial_s, f1)
            trial_s += s
            f1 += self._bracket(trial, M, b)
            f1 *= half_k
            s += f1

    def _bracket(self, buf: np.ndarray, M: np.ndarray, hb: np.ndarray | None) -> np.ndarray:
        """h·T·(right-hand side) at the state in buf (fills buf's y block)."""
        n = self.n
        np.maximum(buf[:n], 0.0, out=buf[2 * n : 3 * n])
        g = M @ buf
        if hb is not None:
            g[:n] -= hb * buf[n : 2 * n]
        return g
