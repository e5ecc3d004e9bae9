"""`trex.cpg`: one two-neuron Matsuoka oscillator at the 1/60 s tick, and its rhythm.

The tool for tuning oscillator ranges: T_r and T_a are the paper's rates (1/s), as in
(1/T_r) dx/dt + x = …; it oscillates when 1 + T_a/T_r < a < 1 + b.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass

from controller.atomic import atomic_path, check_writable
from controller.brain import CONTROL_DT
from controller.errors import ConfigError
from controller.oscillation import pair_trace, rhythm

# parameter -> (low, high], the documented ranges of `trex cpg`'s flags
RANGES = {"tr": (0.0, 1e4), "ta": (0.0, 1e4), "a": (0.0, 1e3), "b": (0.0, 1e3),
          "u": (-1e3, 1e3)}
SECONDS = (1.0, 3600.0)  # [low, high]: a rhythm needs a few cycles


@dataclass(frozen=True)
class CpgReport:
    """`to_dict()` is `trex cpg --json`'s object."""

    frequency_hz: float
    amplitude: float  # peak-to-peak y1 − y2 over the second half
    condition_met: bool  # 1 + Ta/Tr < a < 1 + b
    seconds: float

    def to_dict(self) -> dict:
        return asdict(self)


def cpg(tr: float = 5.0, ta: float = 2.5, a: float = 2.0, b: float = 2.5, u: float = 1.0,
        seconds: float = 20.0, plot: str | os.PathLike[str] | None = None) -> CpgReport:
    """Run the pair for `seconds` of simulated time; `plot` draws y1 − y2 to a PNG."""
    values = {"tr": tr, "ta": ta, "a": a, "b": b, "u": u}
    for name, (lo, hi) in RANGES.items():
        v = values[name]
        if not (math.isfinite(v) and lo < v <= hi):
            raise ConfigError(f"{name} must be in ({lo:g}, {hi:g}], got {v}")
    if not (math.isfinite(seconds) and SECONDS[0] <= seconds <= SECONDS[1]):
        raise ConfigError(f"seconds must be in [{SECONDS[0]:g}, {SECONDS[1]:g}] (a rhythm "
                          f"needs a few cycles), got {seconds}")
    if plot is not None:
        check_writable(plot, "plot", (".png",))
    trace = pair_trace(tr, ta, a, b, u, seconds, CONTROL_DT)
    r = rhythm(trace, CONTROL_DT)
    if plot is not None:
        _plot(trace, plot, f"Tr={tr} Ta={ta} a={a} b={b} u={u}")
    return CpgReport(r.frequency_hz, r.amplitude, 1 + ta / tr < a < 1 + b, seconds)


def _plot(trace, path: str | os.PathLike[str], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    t = np.arange(trace.size) * CONTROL_DT
    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(t, trace, lw=1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("y1 − y2")
    ax.set_title(title)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp)
    plt.close(fig)
