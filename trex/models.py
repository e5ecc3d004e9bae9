"""The models as a user sees them: a description, an MJCF export, a matching calibration."""

from __future__ import annotations

import math
import os
from typing import Any

from calibration.record import DEFAULT_RIG_SCALE, Calibration, calibration_for_joints
from controller.atomic import write_text_atomic
from controller.errors import ConfigError
from sim.builder import TORSO_BODY, BuiltModel
from sim.variants import build_variant

MIN_SCALE, MAX_SCALE = 0.001, 10.0  # a 12 mm to 120 m animal; MuJoCo stays well-conditioned


def check_scale(scale: float | None, parameter: str = "scale") -> None:
    if scale is not None and not (math.isfinite(scale) and MIN_SCALE <= scale <= MAX_SCALE):
        raise ConfigError(f"{parameter} must be in [{MIN_SCALE:g}, {MAX_SCALE:g}], got {scale}")


def describe(built: BuiltModel) -> dict[str, Any]:
    """Mass, torso height and band, timestep, joints and destination of a built model."""
    import mujoco

    from sim.body import SimWorld

    world = SimWorld(built)
    m = world.model
    torso = world.layout.body_state(world.data.sensordata)
    joints = []
    for name in built.joint_names:
        j = m.joint(name)
        a = m.actuator(name)
        joints.append({
            "name": name,
            "range": [float(j.range[0]), float(j.range[1])],
            "stand": float(world.data.qpos[j.qposadr[0]]),
            "torque_limit_nm": float(a.forcerange[1]),
            "kp": float(a.gainprm[0]),
        })
    return {
        "model": built.morphology.name,
        "description": built.morphology.description,
        "scale": built.scale,
        "mass_kg": float(m.body_subtreemass[0]),
        "torso_body": TORSO_BODY,
        "torso_height_m": float(torso.torso_height),
        "height_band_m": list(built.height_band_m),
        "fitness_weights": list(built.morphology.fitness_weights),
        "timestep_s": float(m.opt.timestep),
        "physics_substeps": world.substeps,
        "joints": joints,
        "destination": [float(v) for v in built.destination],
        "nbody": int(m.nbody),
        "njnt": int(m.njnt),
        "nu": int(m.nu),
        "mujoco_version": mujoco.__version__,
    }


def describe_model(model: str, scale: float | None = None,
                   export: str | os.PathLike[str] | None = None,
                   physics: dict[str, object] | None = None) -> dict[str, Any]:
    """`trex model`: describe a variant, with `physics` (sim/physics.py: a run's own
    settings, the hip yaw) set apart from its own; with `export`, also write it as MJCF
    (atomically), the file `trex replay --model-file` reads."""
    check_scale(scale)
    if export is not None and os.path.splitext(str(export))[1].lower() != ".xml":
        raise ConfigError(f"export {str(export)!r}: the MJCF file name must end in .xml")
    built = build_variant(model, scale=scale, physics=physics)
    if export is not None:
        write_text_atomic(export, built.spec.to_xml())
    return describe(built)


def calibration_for_model(model: str, servo_model: str = "xl430",
                          rig_scale: float = DEFAULT_RIG_SCALE) -> Calibration:
    """One servo per actuated joint of `model` (IDs 1..n), zero at 2048, right leg mirrored:
    what `trex emulate --model` builds its servos from and writes as the calibration."""
    built = build_variant("tail" if model == "rig" else model)
    ranges = {n: (float(built.model.joint(n).range[0]), float(built.model.joint(n).range[1]))
              for n in built.joint_names}
    return calibration_for_joints(ranges, servo_model, rig_scale)
