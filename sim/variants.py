"""The named model variants and the one entry point that builds them."""

from __future__ import annotations

from controller.errors import ConfigError
from sim.builder import BuiltModel, build_spec
from sim.morphology import FULL_BIPED, TAIL_SUPPORT, Morphology

VARIANTS: dict[str, Morphology] = {"tail": TAIL_SUPPORT, "biped": FULL_BIPED}


def morphology(name: str) -> Morphology:
    try:
        return VARIANTS[name]
    except KeyError:
        choices = ", ".join(sorted(VARIANTS))
        raise ConfigError(f"unknown model {name!r}; choose one of: {choices}") from None


def build_variant(name: str, scale: float = 1.0) -> BuiltModel:
    """Build the named variant at `scale` (1.0 is the full-size animal)."""
    return build_spec(morphology(name), scale=scale, name=name)
