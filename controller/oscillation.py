"""Measure an oscillator's rhythm: frequency and peak-to-peak amplitude of a trace."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controller.cpg import CpgInputs, MatsuokaCpg, two_neuron_network


class Rhythm(NamedTuple):
    frequency_hz: float  # 0.0 when the trace does not oscillate
    amplitude: float  # peak-to-peak


def rhythm(trace: np.ndarray, dt: float, min_amplitude: float = 1e-6) -> Rhythm:
    """Frequency and amplitude over the second half of `trace` (the first is transient).

    Frequency comes from upward mean crossings, linearly interpolated between samples,
    so it is resolved far finer than one sample per period.
    """
    half = np.asarray(trace, dtype=float)[len(trace) // 2:]
    amplitude = float(half.max() - half.min()) if half.size else 0.0
    if amplitude < min_amplitude:
        return Rhythm(0.0, amplitude)
    c = half - 0.5 * (half.max() + half.min())
    up = np.flatnonzero((c[:-1] < 0) & (c[1:] >= 0))
    if up.size < 3:
        return Rhythm(0.0, amplitude)
    t = up + (-c[up]) / (c[up + 1] - c[up])
    return Rhythm(float((up.size - 1) / ((t[-1] - t[0]) * dt)), amplitude)


def pair_trace(t_r: float, t_a: float, a: float, b: float, u: float, seconds: float,
               dt: float) -> np.ndarray:
    """y1 − y2 of a two-neuron mutual-inhibition oscillator ticked every dt."""
    cpg = MatsuokaCpg(two_neuron_network(a), t_r, t_a, b, dt)
    cpg.reset(np.array([0.1, 0.0]))
    tonic = np.full((1, 2), float(u))
    inputs = CpgInputs(tonic=tonic)
    out = np.empty(round(seconds / dt))
    for i in range(out.size):
        cpg.step(inputs)
        y = cpg.output()[0]
        out[i] = y[0] - y[1]
    return out
