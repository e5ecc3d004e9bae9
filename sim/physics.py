"""A run's own physics: the few Morphology fields a run or a genome file may set apart from
its model's defaults (`[physics]` in a run's config, `extra.physics` in the genome it writes).

A gait belongs to the physics it was evolved under (docs/model.md, "Slip and peak against
the step"), so a genome that was evolved on a finer step or another contact setting says so
in its file, and every command that rebuilds its world from the file rebuilds that physics.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from controller.errors import ConfigError
from controller.toml_value import parse_toml_value

if TYPE_CHECKING:
    from sim.morphology import Morphology

# field → (type, low, high); both bounds inclusive: what a user may ask for, not what is
# worth evolving on. 4 substeps (1/240 s) is the coarsest step any committed gait ran on
# (the first results'); below it the paper tail gait falls within 600 ticks.
PHYSICS_FIELDS: dict[str, tuple[type, float, float]] = {
    "physics_substeps": (int, 4, 64),  # physics steps per 1/60 s tick
    "impratio": (float, 1.0, 100.0),  # friction's constraint impedance ÷ the normal's
    "target_timeconst_s": (float, 0.0, 0.1),  # the position targets' filter (0: steps)
    "elliptic_cone": (bool, 0, 1),
    "actuator_stiffness_scale": (float, 0.2, 2.0),  # × the position actuators' kp
    # A body-plan switch, not physics, carried in this table because this table is what
    # every genome carries to rebuild its world (sim/morphology.py, hip_yaw).
    "hip_yaw": (bool, 0, 1),
}
# The ground contact's (time constant s, damping ratio): MuJoCo's solref, a pair.
SOLREF_LIMITS = ((0.002, 0.2), (0.1, 10.0))


def check_physics(raw: object, where: str = "physics") -> dict[str, object]:
    """`raw` checked field by field (one line naming the field on a bad one); a copy."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where} must be a table of physics settings, got "
                          f"{type(raw).__name__}")
    out: dict[str, object] = {}
    for key, value in raw.items():
        if key == "contact_solref":
            out[key] = _solref(value, f"{where}.{key}")
            continue
        if key not in PHYSICS_FIELDS:
            raise ConfigError(f"{where}: unknown setting {_short(key)}; known: "
                              f"{', '.join([*PHYSICS_FIELDS, 'contact_solref'])}")
        kind, lo, hi = PHYSICS_FIELDS[key]
        if kind is bool:
            if not isinstance(value, bool):
                raise ConfigError(f"{where}.{key} must be true or false, got {_short(value)}")
            out[key] = value
            continue
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if kind is int and not (isinstance(value, int) and not isinstance(value, bool)):
            raise ConfigError(f"{where}.{key} must be a whole number, got {_short(value)}")
        # the range first: a 400-digit whole number is no float, and isfinite would overflow
        if not number or not lo <= value <= hi or not math.isfinite(value):
            raise ConfigError(f"{where}.{key} must be a number in [{lo:g}, {hi:g}], "
                              f"got {_short(value)}")
        out[key] = kind(value)
    return out


def _short(value: object, limit: int = 40) -> str:
    """A user's value for a message: a file may hold a huge one, a message stays a line."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}… ({type(value).__name__})"


def _solref(value: object, where: str) -> list[float]:
    (t_lo, t_hi), (d_lo, d_hi) = SOLREF_LIMITS
    pair = list(value) if isinstance(value, list | tuple) else []
    ok = len(pair) == 2 and all(isinstance(v, int | float) and not isinstance(v, bool)
                                for v in pair)
    if not ok or not (t_lo <= pair[0] <= t_hi and d_lo <= pair[1] <= d_hi):
        raise ConfigError(f"{where} must be [time constant in [{t_lo:g}, {t_hi:g}] s, "
                          f"damping ratio in [{d_lo:g}, {d_hi:g}]], got {_short(value)}")
    return [float(pair[0]), float(pair[1])]  # a list: TOML and JSON both write it


def apply_physics(m: Morphology, physics: dict[str, object], where: str = "physics"
                  ) -> Morphology:
    """`m` with a checked physics table set (the solref pair as the tuple the body holds)."""
    changes = dict(physics)
    if "contact_solref" in changes:
        changes["contact_solref"] = tuple(changes["contact_solref"])  # type: ignore[arg-type]
    out = m.with_changes(**changes)
    if out.hip_yaw and out.servo is not None:
        raise ConfigError(f"{where}.hip_yaw adds a yaw joint to each hip; model {m.name!r} "
                          f"has six servos, one per leg joint, and none for it (drop it)")
    if out.servo is not None and out.target_timeconst_s != m.target_timeconst_s:
        raise ConfigError(f"{where}.target_timeconst_s filters the position actuators' "
                          f"targets; model {m.name!r}'s servos follow their goal with "
                          f"their own loop (drop it)")
    if out.servo is not None and out.actuator_stiffness_scale != m.actuator_stiffness_scale:
        raise ConfigError(f"{where}.actuator_stiffness_scale scales the animal's position "
                          f"actuators; model {m.name!r}'s servos take their gains from "
                          f"--servo-params (drop it)")
    # MuJoCo quietly raises a contact time constant under two timesteps to two: refuse it
    # rather than run a ground other than the one asked for.
    if out.contact_solref[0] < 2 * out.timestep:
        raise ConfigError(f"{where}.contact_solref: a time constant of "
                          f"{out.contact_solref[0]:g} s is under two physics steps "
                          f"({2 * out.timestep:.4g} s at {out.physics_substeps} substeps); "
                          f"raise it or the substeps")
    return out


def apart_from_own(m: Morphology, physics: dict[str, object]) -> dict[str, object]:
    """`physics` without the fields at `m`'s own value: they change nothing, and a run or a
    genome without them reads as the model's own physics."""
    return {k: v for k, v in physics.items()
            if (tuple(v) if isinstance(v, list) else v) != getattr(m, k)}


def parse_setting(arg: str, flag: str = "--physics") -> tuple[str, object]:
    """'impratio=10' -> ('impratio', 10): the value is one TOML value (10, 0.5, true,
    [0.03, 1]); checked by check_physics, with the rest of the table."""
    name, eq, value = arg.partition("=")
    ok, parsed = parse_toml_value(value) if eq and name.strip() else (False, None)
    if not ok:
        raise ConfigError(f"{flag} {_short(arg)}: give FIELD=VALUE, e.g. impratio=10 or "
                          f"physics_substeps=16")
    return name.strip(), parsed
