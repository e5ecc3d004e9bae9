"""A scenario on a user's MJCF file: its changes applied to the file's own numbers.

On a built-in model a scenario rebuilds the body from changed anatomy (sim/scenario.py,
`apply`). A user's file has no anatomy to rebuild, so the same fields scale what the file
says, part by part, before it is compiled:
- masses: each geom whose name holds `torso` (× torso_mass_scale), `tail` (× tail) or
  `thigh`, `shin`, `metatarsus`, `foot`, `toe` (× leg_mass_scale) — its mass, or its
  density where the file gives none; head, skull and neck stay as they are, as they do on
  a built-in model;
- the leg actuators: stiffness and torque limit × actuator_scale, their damping and the leg
  joints' × damping_scale; each leg joint's dry friction gains joint_friction × its
  (scaled) torque limit;
- the ground's sliding friction × ground_friction ÷ the model's nominal, and its contact
  time constant (solref[0], where positive) × ground_timeconst_scale;
- the destination: the file's own, turned by the bearing about the start (the stand
  keyframe's root over the origin, as the export writes it; a file that moves it is
  refused) and moved along its line to distance_m ÷ the nominal 15 m of it. The `paper`
  scenario is the file as it is.
Noise, delay, start and pushes act around the model (sim/scenario.py, `World.of`).
"""

from __future__ import annotations

import cmath
import math
import os

import mujoco
import numpy as np

from controller.errors import ConfigError
from sim.builder import DESTINATION_SITE, STAND_KEY, YAW_NAMES, BuiltModel, joint_names
from sim.model_file import load_model_file
from sim.morphology import Morphology
from sim.scenario import Scenario, World

LEG_PARTS = ("thigh", "shin", "metatarsus", "foot", "toe")
MARKER = "destination_marker"  # the builder's disc under the destination


def mass_scale(geom_name: str, s: Scenario) -> float:
    """The scenario's mass factor for a geom, by the part its name says it is."""
    if "tail" in geom_name:
        return s.tail_mass_scale
    if "torso" in geom_name:
        return s.torso_mass_scale
    if any(part in geom_name for part in LEG_PARTS):
        return s.leg_mass_scale
    return 1.0


def apply_to_spec(spec: mujoco.MjSpec, s: Scenario, morph: Morphology) -> None:
    """Scenario `s` on a parsed MJCF file (in place), before it is compiled."""
    for g in spec.geoms:
        k = mass_scale(g.name, s)
        if k != 1.0:
            if math.isnan(g.mass):
                g.density *= k
            else:
                g.mass *= k
        if g.name == "ground":
            g.friction[0] *= s.ground_friction / morph.ground_friction
            if g.solref[0] > 0:  # a time constant (negative: stiffness and damping)
                g.solref[0] *= s.ground_timeconst_scale
    # the hip yaws too, where the file has them: the built-in body scales them as the hips
    legs = {*joint_names(morph), *YAW_NAMES}
    limit = {}
    for a in spec.actuators:
        if a.name not in legs:
            continue
        a.gainprm[0] *= s.actuator_scale
        a.biasprm[1] *= s.actuator_scale
        a.biasprm[2] *= s.damping_scale
        a.forcerange = [x * s.actuator_scale for x in a.forcerange]
        limit[a.name] = max(abs(x) for x in a.forcerange)
    for j in spec.joints:
        if j.name in legs:
            j.damping = np.asarray(j.damping) * s.damping_scale
            j.frictionloss += s.joint_friction * limit.get(j.name, 0.0)
    turn = cmath.rect(s.distance_m / morph.destination_distance_m, math.radians(s.bearing_deg))
    for thing in (*spec.sites, *spec.geoms):
        if thing.name in (DESTINATION_SITE, MARKER):
            z = complex(thing.pos[0], thing.pos[1]) * turn
            thing.pos = [z.real, z.imag, thing.pos[2]]


def file_worlds(path: str | os.PathLike[str], base: BuiltModel, scenarios: list[Scenario],
                steps: int) -> list[World]:
    """Each scenario's world on the file `path`, which `base` is (load_model_file).
    The start must be where the export puts it, the stand keyframe's root over the origin:
    the bearing turns the destination about it, and the start heading and the goal's side
    are judged from there."""
    x, y = base.model.key(STAND_KEY).qpos[:2]
    if math.hypot(x, y) > 1e-6 * base.scale:
        raise ConfigError(f"{path}: its {STAND_KEY} keyframe starts the animal at x {x:g}, "
                          f"y {y:g}; scenarios turn the destination about the origin: "
                          f"keep the start at 0 0 and move the destination site instead")
    morph = base.morphology
    return [World.of(load_model_file(path, morph, base.scale,
                                     edit=lambda spec, s=s: apply_to_spec(spec, s, morph)),
                     s, steps)
            for s in scenarios]
