"""Genome files as the rest of the system uses them: vector, brain, model, scale, episode.

`controller.genome` reads and checks the file's vector and metadata; this adds what the
metadata's `extra` table means to a replay, a deploy or a parity run, each field checked
(a genome is a user's file, not trusted code), so every command reads it one way.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from controller import genome as genome_io
from controller.brain import BrainConfig, brain_from_dict
from controller.errors import GenomeError, TrexError

DEFAULT_STEPS = 3000  # Table 1's episode, for genomes that do not record theirs
MAX_STEPS = 10_000_000
MAX_RECORDED_STEPS = 216_000  # an hour of ticks: a recording holds every tick's state


@dataclass(frozen=True)
class GenomeFile:
    """One genome file, read and checked."""

    path: str
    vector: np.ndarray  # (81,)
    meta: genome_io.GenomeMeta
    brain: BrainConfig
    model: str  # the model it was evolved for
    scale: float  # the length scale it was evolved at (1 = full size)
    steps: int  # its evolution's episode length, ticks

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.meta.joint_names)

    def require_joints(self, names: tuple[str, ...] | list[str]) -> None:
        """Refuse a body whose joints are not the ones this genome drives."""
        if list(names) != list(self.meta.joint_names):
            raise GenomeError(f"{self.path}: genome drives joints {self.meta.joint_names}, "
                              f"the body has {list(names)}")


def read_genome(path: str | os.PathLike[str], model: str | None = None,
                joint_names: tuple[str, ...] | list[str] | None = None) -> GenomeFile:
    """Read a genome file; refuse one that is malformed or meant for another body."""
    where = str(path)
    vec, meta = genome_io.load(path, model=model, joint_names=joint_names)
    from sim.variants import VARIANTS

    if meta.model not in VARIANTS:
        raise GenomeError(f"{where}: metadata model {meta.model!r} is not one of "
                          f"{', '.join(sorted(VARIANTS))}")
    extra = meta.extra
    scale = extra.get("scale", 1.0)
    own = VARIANTS[meta.model].default_scale
    if isinstance(scale, bool) or not isinstance(scale, int | float) or \
            not math.isfinite(scale) or not math.isclose(scale, own):
        # Physics is tuned per variant at its own size (trex/run_config.py says why).
        raise GenomeError(f"{where}: metadata extra.scale must be model {meta.model}'s own "
                          f"scale, {own:g}, got {scale!r}")
    steps = extra.get("steps", DEFAULT_STEPS)
    if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= MAX_STEPS:
        raise GenomeError(f"{where}: metadata extra.steps must be a whole number in "
                          f"[1, {MAX_STEPS}], got {steps!r}")
    try:
        brain = brain_from_dict(extra.get("brain", {}), "extra.brain")
    except TrexError as e:
        raise GenomeError(f"{where}: metadata {e}") from None
    return GenomeFile(where, vec, meta, brain, meta.model, float(scale), steps)
