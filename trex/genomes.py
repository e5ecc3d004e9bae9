"""Genome files as the rest of the system uses them: vector, brain, model, scale, episode.

`controller.genome` reads and checks the file's vector and metadata; this adds what the
metadata's `extra` table means to a replay, a deploy or a parity run, each field checked
(a genome is a user's file, not trusted code), so every command reads it one way.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from controller import genome as genome_io
from controller.brain import BrainConfig, brain_from_dict
from controller.errors import GenomeError, TrexError

if TYPE_CHECKING:
    from sim.builder import BuiltModel
    from sim.morphology import Morphology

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
    # The physics it was evolved under, apart from its model's own (sim/physics.py);
    # {} for a run on the model's own physics.
    physics: dict = field(default_factory=dict)

    def morphology(self, model: str | None = None) -> Morphology:
        """Its model's (or `model`'s) body, on the physics the genome was evolved under."""
        from sim.physics import apply_physics
        from sim.variants import morphology

        return apply_physics(morphology(model or self.model), self.physics)

    def build(self, model: str | None = None) -> BuiltModel:
        """Its model's (or `model`'s) world at its scale, on its physics."""
        from sim.builder import build_spec

        return build_spec(self.morphology(model), scale=self.scale, name=model or self.model)

    def require_own_physics(self, parameter: str) -> None:
        """Refuse `parameter`, whose world is built on the model's own physics, for a genome
        evolved on another (it would run on a physics it never saw, silently)."""
        if self.physics:
            raise GenomeError(f"{self.path}: evolved on its own physics ({self.physics}); "
                              f"{parameter} builds the rig on the rig's own, so the two "
                              f"cannot be combined")

    def require_no_hip_yaw(self, command: str) -> None:
        """Refuse a genome that turns hip yaw joints (brain.yaw_gain, physics hip_yaw) in
        `command`, which runs it on the rig: one servo per hip, knee and ankle, none for a
        yaw."""
        if self.brain.yaw_gain or self.physics.get("hip_yaw"):
            raise GenomeError(f"{self.path} turns hip yaw joints (brain.yaw_gain, physics "
                              f"hip_yaw); {command} runs on the rig, which has one servo per "
                              f"hip, knee and ankle and none for a yaw (a gait evolved "
                              f"without hip_yaw runs on it)")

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
    from sim.physics import apply_physics, check_physics

    try:
        brain = brain_from_dict(extra.get("brain", {}), "extra.brain")
        physics = check_physics(extra.get("physics", {}), "extra.physics")
        apply_physics(VARIANTS[meta.model], physics, "extra.physics")
    except TrexError as e:
        raise GenomeError(f"{where}: metadata {e}") from None
    return GenomeFile(where, vec, meta, brain, meta.model, float(scale), steps, physics)


def describe_genome(path: str | os.PathLike[str]) -> dict:
    """What a genome file holds beside its genes, as plain data (`trex genome`): the model,
    scale and episode it was evolved for, its brain (every field, and the ones it sets
    apart from the defaults), the physics it was evolved under where that is not its
    model's own, and the rest of its metadata."""
    from controller.brain import brain_to_dict

    g = read_genome(path)
    brain = brain_to_dict(g.brain)
    default = brain_to_dict(BrainConfig())
    return {"path": g.path, "model": g.model, "scale": g.scale, "steps": g.steps,
            "fitness": g.meta.fitness, "seed": g.meta.seed,
            "joint_names": list(g.meta.joint_names), "brain": brain,
            "brain_set": {k: v for k, v in brain.items() if v != default[k]},
            "physics": g.physics,
            "extra": {k: v for k, v in g.meta.extra.items() if k not in ("brain", "physics")}}


def merge_brain_fields(base: dict, changes: dict) -> dict:
    """`base` with `changes` set, as a new dict; a table (`ranges`) merges into base's, so
    one range can be set and the others kept."""
    out = dict(base)
    for key, value in changes.items():
        before = out.get(key)
        out[key] = {**before, **value} if isinstance(before, dict) and isinstance(
            value, dict) else value
    return out


def edit_genome(path: str | os.PathLike[str], brain: dict[str, object],
                out: str | os.PathLike[str],
                physics: dict[str, object] | None = None) -> GenomeFile:
    """A copy of genome `path` at `out` (written atomically) with the brain fields in
    `brain` set — `{"mirror_right_turns": True}`, `{"ranges": {"rate_scale": [1, 2]}}` (a
    table merges into the brain's: this sets one range and keeps the others) — and its
    genes untouched; every field is checked as a genome file's brain is. `physics`: fields
    of its recorded physics set as `trex evolve --physics` sets a run's (sim/physics.py;
    one at its model's own value drops it from the record), so the same genes can be
    replayed on another physics. The change is recorded in the copy's metadata
    (`extra.edits`, with the evolution's score, which the copy no longer claims: its
    `fitness` is null)."""
    from controller.atomic import check_writable
    from sim.physics import apart_from_own, apply_physics, check_physics
    from sim.variants import VARIANTS

    g = read_genome(path)
    check_writable(out, "out", (".npz",))
    if os.path.exists(out) and os.path.samefile(out, path):
        raise GenomeError(f"out {out}: is the genome itself; write the copy to a new file "
                          f"(the original keeps the brain its score was earned with)")
    edits = g.meta.extra.get("edits", [])
    if not isinstance(edits, list):
        raise GenomeError(f"{g.path}: metadata extra.edits must be a list of edits, got "
                          f"{type(edits).__name__}")
    fields = merge_brain_fields(g.meta.extra.get("brain", {}), brain)
    brain_from_dict(fields, "brain")  # one line naming the field, before anything is written
    body = VARIANTS[g.model]
    own = apart_from_own(body, check_physics({**g.physics, **(physics or {})}))
    apply_physics(body, own)
    # The score was earned with the old brain and physics: it moves into the edit's record.
    record: dict[str, object] = {"from": g.path, "brain": brain}
    if physics:
        record["physics"] = physics
    extra = {k: v for k, v in g.meta.extra.items() if k != "physics"}
    extra |= {"brain": fields, "edits": [*edits, {**record, "fitness_before": g.meta.fitness}]}
    if own:
        extra["physics"] = own
    meta = genome_io.GenomeMeta(g.meta.model, list(g.meta.joint_names),
                                g.meta.layout_version, None, g.meta.seed, extra)
    genome_io.save(out, g.vector, meta)
    return read_genome(out)
