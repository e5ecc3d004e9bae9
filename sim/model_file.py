"""A user's MJCF file (as `trex model --export` writes it, then edited) as a BuiltModel.

The controller needs what the builder always adds: the six leg joints with position
actuators of the same names, the eye and torso sites' sensors, a `destination` site, the
`stand` keyframe, and a timestep that divides the 1/60 s tick. Whatever else the user
changed (masses, contact, geometry) is theirs. A file that lacks a piece is refused with
one message naming everything missing.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import mujoco
import numpy as np

from controller.brain import CONTROL_DT
from controller.errors import ConfigError, FileFormatError
from sim.builder import (
    DESTINATION_SITE,
    EYE_SITES,
    STAND_KEY,
    YAW_NAMES,
    BuiltModel,
    joint_names,
)
from sim.morphology import Morphology

SENSOR_KINDS = ("qpos", "qvel", "force")


def expected_sensors(names: tuple[str, ...]) -> dict[str, tuple[mujoco.mjtSensor, int]]:
    """Each sensor the controller reads: its type and number of values."""
    t = mujoco.mjtSensor
    out = {f"{e}_pos": (t.mjSENS_FRAMEPOS, 3) for e in EYE_SITES}
    out |= {f"{e}_dir": (t.mjSENS_FRAMEXAXIS, 3) for e in EYE_SITES}
    out |= {"torso_pos": (t.mjSENS_FRAMEPOS, 3), "torso_quat": (t.mjSENS_FRAMEQUAT, 4)}
    for kind, sensor in (("qpos", t.mjSENS_JOINTPOS), ("qvel", t.mjSENS_JOINTVEL),
                         ("force", t.mjSENS_ACTUATORFRC)):
        out |= {f"{n}_{kind}": (sensor, 1) for n in names}
    return out


def required_sensors(names: tuple[str, ...]) -> list[str]:
    return list(expected_sensors(names))


def load_model_file(path: str | os.PathLike[str], morphology: Morphology, scale: float,
                    edit: Callable[[mujoco.MjSpec], None] | None = None) -> BuiltModel:
    """Compile `path`; the band and fitness weights come from `morphology` at `scale`.
    `edit` changes the parsed file before it is compiled (a scenario: sim/file_scenario.py)."""
    where = str(path)
    if not where:
        raise FileFormatError("model_file '': give an MJCF file name")
    if os.path.isdir(path):
        raise FileFormatError(f"{where}: is a folder, not an MJCF file")
    if not os.path.exists(path):
        raise FileFormatError(f"{where}: no such MJCF file")
    if not os.path.isfile(path):
        raise FileFormatError(f"{where}: not a regular file")
    try:
        spec = mujoco.MjSpec.from_file(where)
        if edit is not None:
            edit(spec)
        model = spec.compile()
    except (ValueError, RuntimeError, OSError, UnicodeDecodeError) as e:
        first = " ".join(str(e).split())[:200]
        raise FileFormatError(f"{where}: not a MuJoCo model MuJoCo can compile ({first})"
                              ) from None
    names = joint_names(morphology)
    missing = []

    def has(kind: mujoco.mjtObj, name: str) -> bool:
        return mujoco.mj_name2id(model, kind, name) >= 0

    missing += [f"joint {n}" for n in names if not has(mujoco.mjtObj.mjOBJ_JOINT, n)]
    missing += [f"actuator {n}" for n in names if not has(mujoco.mjtObj.mjOBJ_ACTUATOR, n)]
    missing += [f"site {s}" for s in (*EYE_SITES, DESTINATION_SITE)
                if not has(mujoco.mjtObj.mjOBJ_SITE, s)]
    missing += [f"sensor {s}" for s in required_sensors(names)
                if not has(mujoco.mjtObj.mjOBJ_SENSOR, s)]
    if not has(mujoco.mjtObj.mjOBJ_BODY, "torso"):
        missing.append("body torso")
    if not has(mujoco.mjtObj.mjOBJ_KEY, STAND_KEY):
        missing.append(f"keyframe {STAND_KEY}")
    if missing:
        raise ConfigError(f"{where}: lacks what the controller needs: {', '.join(missing)} "
                          f"(start from 'trex model --model {morphology.name} --export "
                          f"FILE.xml')")
    wrong = [f"joint {n} is not a hinge" for n in names
             if model.joint(n).type != mujoco.mjtJoint.mjJNT_HINGE]
    # The controller writes ctrl in the leg joints' order, then the hip yaws' if the body
    # has them (sim/builder.py, hip_yaw), and nothing else.
    actuators = [model.actuator(i).name for i in range(model.nu)]
    if actuators not in (list(names), [*names, *YAW_NAMES]):
        wrong.append(f"its actuators are {', '.join(actuators)}; the controller drives "
                     f"exactly {', '.join(names)}, in that order (then "
                     f"{', '.join(YAW_NAMES)}, for a body with hip yaws)")
    for sensor, (kind, dim) in expected_sensors(names).items():
        s = model.sensor(sensor)
        if s.type != kind or s.dim != dim:
            wrong.append(f"sensor {sensor} is not a {kind.name[7:].lower()} sensor of "
                         f"{dim} value(s)")
    key = model.key(STAND_KEY)
    if not (np.all(np.isfinite(key.qpos)) and np.all(np.isfinite(key.ctrl))):
        wrong.append(f"keyframe {STAND_KEY} holds a non-finite value")
    if wrong:
        raise ConfigError(f"{where}: {'; '.join(wrong)} (start from 'trex model --model "
                          f"{morphology.name} --export FILE.xml')")
    # MJCF files hold 6 significant digits (MuJoCo's writer): 1/240 s reads 0.00416667.
    # The physics substeps per tick are the nearest whole number, and the timestep is set
    # to divide the tick exactly.
    substeps = CONTROL_DT / model.opt.timestep if model.opt.timestep > 0 else 0.0
    n = round(substeps)
    if n < 1 or abs(substeps - n) > 1e-4 * n:
        raise ConfigError(f"{where}: timestep {model.opt.timestep:g} s does not divide the "
                          f"1/60 s control tick; use 1/(60·n) s")
    model.opt.timestep = CONTROL_DT / n
    destination = np.array(model.site(DESTINATION_SITE).pos, dtype=float)
    lo, hi = morphology.height_band_m
    return BuiltModel(spec, model, morphology, scale, names, destination,
                      (lo * scale, hi * scale))
