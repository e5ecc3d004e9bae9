"""Scenario sets: named ranges, a user's TOML file, and seeded draws (issue 15).

What one scenario fixes is sim/scenario.py's `Scenario`. The sets:
- `paper`: the paper's one scenario (15 m straight ahead, the nominal body, no noise);
- `goals`: the destination at a bearing of −45…45° and 10–20 m, everything else nominal;
- `robust`: goals, plus every other field drawn from `ROBUST` — tens of percent on masses,
  actuators, damping and friction, the sensor noise and delay of a real rig, a start off
  by up to 10° and a shove at a random moment (docs/scenarios.md says why each range).
A user's TOML file lists its own: `[[scenario]]` tables with any of the fields.

The same set, count, seed and purpose give the same scenarios on every machine. Purpose
`evaluate` (trex evaluate) and `evolve` (one draw per generation) use separate random
streams, so a held-out scenario is never one evolution saw, whatever seeds are chosen.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from controller.errors import ConfigError, FileFormatError
from controller.files import read_toml
from sim.scenario import MAX_DELAY_TICKS, Scenario, apply

__all__ = ["GOALS", "PURPOSES", "RANGES", "ROBUST", "SETS", "Scenario", "apply", "draw",
           "read_scenarios", "scenarios"]

# What a file may ask for: sane, not a recommendation.
RANGES: dict[str, tuple[float, float]] = {
    "bearing_deg": (-180.0, 180.0), "distance_m": (1.0, 100.0),
    "torso_mass_scale": (0.2, 5.0), "tail_mass_scale": (0.2, 5.0),
    "leg_mass_scale": (0.2, 5.0), "actuator_scale": (0.2, 5.0),
    "damping_scale": (0.0, 10.0), "joint_friction": (0.0, 0.5),
    "ground_friction": (0.05, 3.0), "ground_timeconst_scale": (0.5, 5.0),
    "eye_distance_noise": (0.0, 0.5), "eye_angle_noise_deg": (0.0, 30.0),
    "attitude_noise_deg": (0.0, 30.0), "joint_noise_deg": (0.0, 10.0),
    "delay_ticks": (0, MAX_DELAY_TICKS),
    "start_heading_deg": (-180.0, 180.0), "start_pose_noise_deg": (0.0, 10.0),
    "push_time_s": (0.0, 1e4), "push_speed_m_s": (0.0, 5.0),
    "push_direction_deg": (-180.0, 180.0), "seed": (0, 2**63 - 1)}
WHOLE = ("delay_ticks", "seed")

GOALS: dict[str, tuple[float, float]] = {"bearing_deg": (-45.0, 45.0),
                                         "distance_m": (10.0, 20.0)}
# The robust set's ranges (docs/scenarios.md): a rig's build and a model's guesses.
ROBUST: dict[str, tuple[float, float]] = {
    **GOALS,
    "torso_mass_scale": (0.8, 1.2), "tail_mass_scale": (0.7, 1.3),
    "leg_mass_scale": (0.8, 1.2), "actuator_scale": (0.8, 1.2),
    "damping_scale": (0.7, 1.3), "joint_friction": (0.0, 0.02),
    "ground_friction": (0.5, 1.2),
    "eye_distance_noise": (0.0, 0.05), "eye_angle_noise_deg": (0.0, 3.0),
    "attitude_noise_deg": (0.0, 2.0), "joint_noise_deg": (0.0, 0.5),
    "delay_ticks": (0, MAX_DELAY_TICKS),
    "start_heading_deg": (-10.0, 10.0), "start_pose_noise_deg": (0.0, 2.0),
    "push_time_s": (5.0, 40.0), "push_speed_m_s": (0.0, 0.3),
    "push_direction_deg": (-180.0, 180.0)}
SETS = ("paper", "goals", "robust")
PURPOSES = ("evaluate", "evolve")


def _check_count(count: int, what: str = "episodes") -> None:
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ConfigError(f"{what} must be a whole number ≥ 1, got {count!r}")


def draw(name: str, count: int, seed: int, purpose: str = "evaluate",
         generation: int = 0) -> list[Scenario]:
    """`count` scenarios of the named set (`paper` always gives the one). `purpose` and
    `generation` pick the random stream: evaluation's never meets evolution's."""
    _check_count(count)
    if name not in SETS:
        raise ConfigError(f"scenarios {name!r}: choose {', '.join(SETS)} or a TOML file")
    if purpose not in PURPOSES:
        raise ValueError(f"purpose must be one of {PURPOSES}, got {purpose!r}")
    if name == "paper":
        return [Scenario()] * count
    ranges = ROBUST if name == "robust" else GOALS
    rng = np.random.default_rng([seed, SETS.index(name), PURPOSES.index(purpose), generation])
    out = []
    for _ in range(count):
        values: dict = {}
        for key, (lo, hi) in ranges.items():  # dict order fixes the draw order
            values[key] = (int(rng.integers(int(lo), int(hi) + 1)) if key in WHOLE
                           else float(rng.uniform(lo, hi)))
        values["seed"] = int(rng.integers(0, 2**62))
        out.append(Scenario(**values))
    return out


def read_scenarios(path: str | os.PathLike[str]) -> list[Scenario]:
    raw = read_toml(path, "scenarios file")
    if set(raw) != {"scenario"} or not isinstance(raw["scenario"], list) or not raw["scenario"]:
        raise FileFormatError(f"{path}: expected one or more [[scenario]] tables and nothing "
                              f"else")
    out = []
    for i, table in enumerate(raw["scenario"]):
        at = f"{path}: scenario[{i}]"
        if not isinstance(table, dict):
            raise FileFormatError(f"{at} must be a table")
        for key, value in table.items():
            if key not in RANGES:
                raise FileFormatError(f"{at}: unknown field {key!r}; known: "
                                      f"{', '.join(RANGES)}")
            lo, hi = RANGES[key]
            whole = key in WHOLE
            kind = int if whole else int | float
            if isinstance(value, bool) or not isinstance(value, kind) or not (
                    math.isfinite(value) and lo <= value <= hi):
                what = "a whole number" if whole else "a number"
                raise FileFormatError(f"{at}.{key} must be {what} in [{lo:g}, {hi:g}], got "
                                      f"{value!r}")
        # Without a seed of its own, each scenario's noise and start pose get their own
        # stream (its place in the file), not one shared by all.
        fields: dict[str, Any] = {"seed": i, **{k: int(v) if k in WHOLE else float(v)
                                                for k, v in table.items()}}
        out.append(Scenario(**fields))
    return out


def scenarios(spec: str, count: int, seed: int, purpose: str = "evaluate",
              generation: int = 0) -> list[Scenario]:
    """A set's name or a TOML file's path → the scenarios. A file gives all of its own
    when drawn for evaluation; for evolution, `count` of them, cycling through the file
    from a place that moves each generation."""
    if spec in SETS:
        return draw(spec, count, seed, purpose, generation)
    if spec.endswith(".toml") or os.path.exists(spec):
        own = read_scenarios(spec)
        if purpose == "evaluate":
            return own
        _check_count(count, "scenarios per genome")
        return [own[(generation * count + i) % len(own)] for i in range(count)]
    raise ConfigError(f"scenarios {spec!r}: choose {', '.join(SETS)} or a TOML file")


def check_spec(spec: str) -> None:
    """Refuse an unknown set or a bad file before any work starts."""
    scenarios(spec, 1, 0, "evolve")

