"""One parameterised MjSpec builder for every T. rex variant (full size or scaled rig).

Frame convention: x forward (the facing direction at reset), y to the animal's left,
z up. The leg hinges turn about +y (about the leg's own y when `leg_adduction_deg` rolls
it towards the midline), so a positive hip angle swings the leg backwards
(extension) and a positive knee angle folds the shin back, as in a bird's leg. Joint
zero is the straight, vertical leg; the standing pose is the keyframe ``stand``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import mujoco
import numpy as np

from controller.errors import ConfigError
from controller.interfaces import JointLimits
from sim.morphology import LegJoint, Morphology

SIDES = ("left", "right")
STAND_KEY = "stand"
TORSO_BODY = "torso"
TORSO_SITE = "torso_centre"
EYE_SITES = ("eye_left", "eye_right")
DESTINATION_SITE = "destination"
GROUND_GEOM = "ground"
# contact sensor -> (what it matches on the body side, name): a subtree (XBODY) or one body.
CONTACT_SENSORS: dict[str, tuple[mujoco.mjtObj, str]] = {
    "contact_left_foot": (mujoco.mjtObj.mjOBJ_XBODY, "left_foot"),
    "contact_right_foot": (mujoco.mjtObj.mjOBJ_XBODY, "right_foot"),
    "contact_tail": (mujoco.mjtObj.mjOBJ_XBODY, "tail_1"),
    "contact_torso": (mujoco.mjtObj.mjOBJ_BODY, "torso"),  # the torso's and the neck's geoms
    "contact_head": (mujoco.mjtObj.mjOBJ_XBODY, "head"),
    "contact_left_thigh": (mujoco.mjtObj.mjOBJ_BODY, "left_thigh"),
    "contact_left_shin": (mujoco.mjtObj.mjOBJ_BODY, "left_shin"),
    "contact_right_thigh": (mujoco.mjtObj.mjOBJ_BODY, "right_thigh"),
    "contact_right_shin": (mujoco.mjtObj.mjOBJ_BODY, "right_shin"),
}
FOOT_CONTACT_SENSORS = ("contact_left_foot", "contact_right_foot")  # in SIDES order


class BuiltModel(NamedTuple):
    """A compiled variant with the facts the rest of the code needs about it."""

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    morphology: Morphology
    scale: float
    joint_names: tuple[str, ...]
    destination: np.ndarray  # world position, shape (3,)
    height_band_m: tuple[float, float]  # torso-centre band, scaled


def joint_limits(model: mujoco.MjModel, names: tuple[str, ...]) -> JointLimits:
    """The joints' ranges (rad) in `names`' order: the one place limits are read."""
    ids = [model.joint(n).id for n in names]
    return JointLimits(model.jnt_range[ids, 0].copy(), model.jnt_range[ids, 1].copy())


def joint_names(morph: Morphology) -> tuple[str, ...]:
    """Actuated joints in the fixed order used everywhere (left leg first)."""
    return tuple(f"{side}_{j.name}" for side in SIDES for j in morph.joints)


def _quat_about_y(angle: float) -> list[float]:
    return [math.cos(angle / 2), 0.0, math.sin(angle / 2), 0.0]


def _quat_about_x(angle: float) -> list[float]:
    return [math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0]


def _quat_about_z(angle: float) -> list[float]:
    return [math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)]


def _capsule(body: mujoco.MjsBody, name: str, a, b, radius: float, mass: float, **kw):
    return body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[*a, *b],
        size=[radius, 0, 0],
        mass=mass,
        contype=1,
        conaffinity=0,
        **kw,
    )


class _Scaled:
    """Froude scaling of the full-size numbers: L·s, M·s³, torque·s⁴, time·√s."""

    def __init__(self, s: float):
        self.s = s

    def length(self, x: float) -> float:
        return x * self.s

    def mass(self, m: float) -> float:
        return m * self.s**3

    def torque(self, t: float) -> float:  # also N·m/rad stiffness
        return t * self.s**4

    def damping(self, d: float) -> float:  # N·m·s/rad
        return d * self.s**4.5

    def inertia(self, i: float) -> float:
        return i * self.s**5

    def time(self, t: float) -> float:
        return t * math.sqrt(self.s)


def _upper_body_com_x(m: Morphology, tail_pitch: float) -> float:
    """Centre of mass (x, torso frame) of torso, neck, head and tail at full size."""
    p = math.radians(m.neck_pitch_deg)
    neck_start = m.torso_half_length
    neck_com = neck_start + 0.5 * m.neck_length * math.cos(p)
    head_com = neck_start + m.neck_length * math.cos(p) + 0.5 * m.head_length
    tail_com = -m.torso_half_length - 0.45 * m.tail_length * math.cos(tail_pitch)
    moments = m.neck_mass * neck_com + m.head_mass * head_com + m.tail_mass * tail_com
    return moments / (m.torso_mass + m.neck_mass + m.head_mass + m.tail_mass)


def _stand_heights(m: Morphology) -> tuple[float, float]:
    """Full-size (torso-centre height, hip height) of the standing pose."""
    phi = math.radians(m.stance_flex_deg)
    tilt = math.cos(math.radians(m.leg_adduction_deg))
    hip_z = m.foot_thickness + (m.thigh_length + m.shin_length) * math.cos(phi) * tilt + 0.01
    if m.digitigrade:
        hip_z += m.metatarsus_length * math.cos(math.radians(m.metatarsus_angle_deg))
    return hip_z + m.hip_drop, hip_z


def _tail_segment_radius(m: Morphology, i: int) -> float:
    """Capsule radius of tail segment i (full size): the mean of its two end radii."""
    taper = m.tail_radius_tip - m.tail_radius_root
    return m.tail_radius_root + taper * (i + 0.5) / m.tail_segments


def _tail_pitch(m: Morphology, torso_z: float) -> float:
    """Downward slope of the tail (rad); by default so that its tip rests on the ground."""
    if m.tail_pitch_deg is not None:
        return math.radians(-m.tail_pitch_deg)
    tip_r = _tail_segment_radius(m, m.tail_segments - 1)
    return math.asin(min(1.0, (torso_z - tip_r) / m.tail_length))


def _add_head_and_neck(torso: mujoco.MjsBody, m: Morphology, k: _Scaled) -> None:
    p = math.radians(m.neck_pitch_deg)
    start = (k.length(m.torso_half_length), 0.0, 0.0)
    end = (
        start[0] + k.length(m.neck_length * math.cos(p)),
        0.0,
        k.length(m.neck_length * math.sin(p)),
    )
    _capsule(torso, "neck", start, end, k.length(m.neck_radius), k.mass(m.neck_mass))
    head = torso.add_body(name="head", pos=list(end))
    hl, hr = k.length(m.head_length), k.length(m.head_radius)
    _capsule(head, "skull", (0, 0, 0), (hl, 0, 0), hr, k.mass(m.head_mass))
    yaw = math.radians(m.eye_yaw_deg)
    for side, sign in zip(SIDES, (1.0, -1.0), strict=True):
        head.add_site(
            name=f"eye_{side}",
            pos=[0.55 * hl, sign * 0.8 * hr, 0.35 * hr],
            quat=_quat_about_z(sign * yaw),
            size=[0.12 * hr, 0, 0],
            rgba=[0.9, 0.8, 0.1, 1],
        )


def _add_tail(torso: mujoco.MjsBody, m: Morphology, k: _Scaled, pitch: float) -> None:
    n = m.tail_segments
    seg_len = k.length(m.tail_length / n)
    parent = torso.add_body(
        name="tail_1", pos=[k.length(-m.torso_half_length), 0, 0], quat=_quat_about_y(-pitch)
    )
    for i in range(n):
        if i > 0:
            parent = parent.add_body(name=f"tail_{i + 1}", pos=[-seg_len, 0, 0])
        parent.add_joint(
            name=f"tail_{i + 1}_pitch",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 1, 0],
            range=[-0.5, 0.5],
            stiffness=k.torque(m.tail_stiffness_nm_per_rad),
            damping=k.damping(m.tail_damping_nms_per_rad),
            armature=k.inertia(5.0),
        )
        _capsule(
            parent,
            f"tail_{i + 1}",
            (0, 0, 0),
            (-seg_len, 0, 0),
            k.length(_tail_segment_radius(m, i)),
            k.mass(m.tail_mass / n),
            friction=[m.tail_friction, 0.005, 0.0001],
        )
    parent.add_site(name="tail_tip", pos=[-seg_len, 0, 0], size=[k.length(0.1), 0, 0])


def _add_leg(torso: mujoco.MjsBody, m: Morphology, k: _Scaled, side: str, hip_x: float):
    sign = 1.0 if side == "left" else -1.0
    hip_pos = [k.length(hip_x), sign * k.length(m.hip_width), k.length(-m.hip_drop)]
    segments = (
        ("thigh", m.thigh_length, m.thigh_radius, m.thigh_mass),
        ("shin", m.shin_length, m.shin_radius, m.shin_mass),
    )
    # Adduction rolls the left leg's plane by −α about x (its foot moves towards y = 0)
    # and the right's by +α (no rotation at all when α = 0: the paper's variants).
    roll = -sign * math.radians(m.leg_adduction_deg)
    tilt = {"quat": _quat_about_x(roll)} if roll else {}
    body, pos = torso, hip_pos
    for (seg, length, radius, mass), joint in zip(segments, m.joints[:2], strict=True):
        body = body.add_body(name=f"{side}_{seg}", pos=pos, **(tilt if seg == "thigh" else {}))
        if seg == "thigh" and m.hip_yaw:
            _add_hip_yaw(body, side, m, k, roll)
        _add_leg_joint(body, side, joint, k, m.servo, m.joint_friction)
        # The capsule stops one radius short of the next joint so the shin's rounded
        # end never reaches the ground below the ankle (the foot carries the contact).
        _capsule(body, f"{side}_{seg}", (0, 0, 0), (0, 0, -k.length(length - radius)),
                 k.length(radius), k.mass(mass))
        pos = [0, 0, -k.length(length)]
    foot = body.add_body(name=f"{side}_foot", pos=pos, **_level_foot(roll))
    _add_leg_joint(foot, side, m.joints[2], k, m.servo, m.joint_friction,
                   axis=_shin_y_in_foot(roll))
    # Where the foot box sits in the foot body: under the ankle (the paper's variants), or
    # at the lower end of the metatarsus (digitigrade: the animal stands on its toes).
    toe_x, toe_z, part = k.length(m.foot_ahead), 0.0, "foot"
    if m.digitigrade:
        a = math.radians(m.metatarsus_angle_deg)
        end = (k.length(m.metatarsus_length * math.sin(a)), 0.0,
               -k.length(m.metatarsus_length * math.cos(a)))
        r = k.length(m.metatarsus_radius)
        shorter = 1.0 - r / k.length(m.metatarsus_length)  # stop one radius short (no touch)
        _capsule(foot, f"{side}_metatarsus", (0, 0, 0), tuple(c * shorter for c in end), r,
                 k.mass(m.metatarsus_mass))
        toe_x, toe_z, part = end[0] + k.length(m.foot_ahead), end[2], "toe"
    foot.add_geom(
        name=f"{side}_{part}",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=[toe_x, 0, toe_z - k.length(m.foot_thickness / 2)],
        size=[k.length(m.foot_length / 2), k.length(m.foot_width / 2),
              k.length(m.foot_thickness / 2)],
        mass=k.mass(m.foot_mass),
        friction=[m.foot_friction, 0.005, 0.0001],
        contype=1,
        conaffinity=0,
        rgba=[0.45, 0.35, 0.25, 1],
    )
    # The sole's centre: where the evaluator reads the foot's motion (slip, sim/contacts.py).
    foot.add_site(name=f"{side}_sole", pos=[toe_x, 0, toe_z - k.length(m.foot_thickness)],
                  size=[k.length(0.05), 0, 0])


def _level_foot(roll: float) -> dict[str, list[float]]:
    """The foot body's rotation in the shin: the leg's roll undone, Rx(−roll).

    With the ankle's axis parallel to the knee's (`_shin_y_in_foot`), the foot's attitude
    in the torso is Rx(roll)·Ry(hip + knee + ankle)·Rx(−roll): whenever the three angles
    sum to zero, as in the standing pose and in the target map's foot-parallel rule, the
    sole is level and points straight ahead.
    """
    return {"quat": _quat_about_x(-roll)} if roll else {}


def _shin_y_in_foot(roll: float) -> list[float]:
    """The ankle's axis: the knee's (the shin's y), in the foot body's frame, Rx(roll)·y.

    All three hinges of a leg stay parallel. With the ankle about the torso's y instead,
    the two legs' hinges form a closed loop through the ground that is not parallel, and
    the standing model rocks at 1/480 s (215 mm of creep in 10 s, a foot's load 0–0.87 BW,
    measured with the sole levelled that way).
    """
    return [0.0, math.cos(roll), math.sin(roll)]


YAW_RANGE_RAD = 0.6  # ±34°, inside the hip rotation a bird's or a human's hip allows
YAW_SUFFIX = "hip_yaw"


YAW_NAMES = tuple(f"{side}_{YAW_SUFFIX}" for side in SIDES)  # joints and actuators


def yaw_actuators(model: mujoco.MjModel) -> np.ndarray:
    """The hip yaw actuators' ids, left then right (empty for a body without them)."""
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in YAW_NAMES]
    return np.array([i for i in ids if i >= 0], dtype=int)


def require_yaw_joints(built: BuiltModel, yaw_gain: float) -> None:
    """Refuse a brain whose hip yaw reflex is on (`yaw_gain`) for a body without the
    joints (ConfigError, one line)."""
    if not yaw_gain or yaw_actuators(built.model).size:
        return
    fix = ("it has one servo per leg joint and none for a yaw" if built.morphology.servo
           else "add physics hip_yaw = true, or set yaw_gain = 0")
    raise ConfigError(f"brain.yaw_gain turns hip yaw joints; model {built.spec.modelname!r} "
                      f"has none ({fix})")


def _yaw_joint(m: Morphology) -> LegJoint:
    """The hip yaw as a leg joint: the hip's actuator numbers, its own range."""
    return dataclasses.replace(m.joints[0], name=YAW_SUFFIX,
                               range_rad=(-YAW_RANGE_RAD, YAW_RANGE_RAD))


def _add_hip_yaw(thigh: mujoco.MjsBody, side: str, m: Morphology, k: _Scaled,
                 roll: float) -> None:
    # First in the thigh's joint list, so it turns the whole leg about the vertical; the
    # hip's own hinge then swings the leg in the turned plane. The axis is the world's
    # vertical in the thigh's frame, which an adducted leg rolls by `roll` about x.
    _add_leg_joint(thigh, side, _yaw_joint(m), k, friction=m.joint_friction,
                   axis=[0.0, math.sin(roll), math.cos(roll)])


def _add_leg_joint(body: mujoco.MjsBody, side: str, joint, k: _Scaled, servo=None,
                   friction: float = 0.0, axis: list[float] | None = None) -> None:
    # friction: a scenario's dry joint friction, a fraction of the joint's torque limit
    limit = servo.force_limit if servo else k.torque(joint.torque_limit_nm)
    body.add_joint(
        name=f"{side}_{joint.name}",
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=axis or [0, 1, 0],
        range=list(joint.range_rad),
        armature=servo.armature if servo else k.inertia(2.0),
        damping=servo.damping if servo else 0.0,
        frictionloss=(servo.frictionloss if servo else 0.0) + friction * limit,
    )


def _add_position_actuator(spec: mujoco.MjSpec, name: str, j: LegJoint, m: Morphology,
                           k: _Scaled) -> None:
    act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    if m.servo:  # a real servo's numbers, not the animal's scaled ones
        act.set_to_position(kp=m.servo.kp, kv=m.servo.kv)
        limit = m.servo.force_limit
    else:
        act.set_to_position(kp=k.torque(j.kp_nm_per_rad * m.actuator_stiffness_scale),
                            kv=k.damping(j.damping_nms_per_rad),
                            timeconst=k.time(m.target_timeconst_s))
        limit = k.torque(j.torque_limit_nm)
    act.ctrlrange = list(j.range_rad)
    act.ctrllimited = 1
    act.forcerange = [-limit, limit]
    act.forcelimited = 1


def _add_actuators_and_sensors(spec: mujoco.MjSpec, m: Morphology, k: _Scaled) -> None:
    for side in SIDES:
        for j in m.joints:
            _add_position_actuator(spec, f"{side}_{j.name}", j, m, k)
    if m.hip_yaw:  # after the six, so the leg actuators keep ids 0–5 in joint order
        for name in YAW_NAMES:
            _add_position_actuator(spec, name, _yaw_joint(m), m, k)
    site = mujoco.mjtObj.mjOBJ_SITE
    for eye in EYE_SITES:
        spec.add_sensor(name=f"{eye}_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                        objtype=site, objname=eye)
    for eye in EYE_SITES:
        spec.add_sensor(name=f"{eye}_dir", type=mujoco.mjtSensor.mjSENS_FRAMEXAXIS,
                        objtype=site, objname=eye)
    spec.add_sensor(name="torso_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                    objtype=site, objname=TORSO_SITE)
    spec.add_sensor(name="torso_quat", type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
                    objtype=site, objname=TORSO_SITE)
    for kind, sensor in (("qpos", mujoco.mjtSensor.mjSENS_JOINTPOS),
                         ("qvel", mujoco.mjtSensor.mjSENS_JOINTVEL)):
        for name in joint_names(m):
            spec.add_sensor(name=f"{name}_{kind}", type=sensor,
                            objtype=mujoco.mjtObj.mjOBJ_JOINT, objname=name)
    for name in joint_names(m):
        spec.add_sensor(name=f"{name}_force", type=mujoco.mjtSensor.mjSENS_ACTUATORFRC,
                        objtype=mujoco.mjtObj.mjOBJ_ACTUATOR, objname=name)
    # The ground's net force on each body part (world frame) and whether it touches: the
    # evaluator reads contacts from sensordata, batched, with no per-contact Python.
    found_and_force = (1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND)) | \
        (1 << int(mujoco.mjtConDataField.mjCONDATA_FORCE))
    # The feet add the force-weighted centroid of their contacts (pos): with the sole's
    # velocity it gives the speed of the material under the load, i.e. slip.
    foot_fields = found_and_force | (1 << int(mujoco.mjtConDataField.mjCONDATA_POS))
    netforce = 3  # the contact sensor's reduce="netforce"
    for sensor, (objtype, body) in CONTACT_SENSORS.items():
        fields = foot_fields if sensor in FOOT_CONTACT_SENSORS else found_and_force
        spec.add_sensor(name=sensor, type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=GROUND_GEOM,
                        reftype=objtype, refname=body,
                        intprm=[fields, netforce, 1])
    for side in SIDES:
        for kind, sensor in (("pos", mujoco.mjtSensor.mjSENS_FRAMEPOS),
                             ("linvel", mujoco.mjtSensor.mjSENS_FRAMELINVEL),
                             ("angvel", mujoco.mjtSensor.mjSENS_FRAMEANGVEL)):
            spec.add_sensor(name=f"{side}_sole_{kind}", type=sensor, objtype=site,
                            objname=f"{side}_sole")
    # The deepest penetration of any body part into the ground (the contacts' min distance).
    spec.add_sensor(name="ground_mindist", type=mujoco.mjtSensor.mjSENS_CONTACT,
                    objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=GROUND_GEOM,
                    intprm=[(1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND))
                            | (1 << int(mujoco.mjtConDataField.mjCONDATA_DIST)), 1, 1])


def _add_world(spec: mujoco.MjSpec, m: Morphology, k: _Scaled, destination: np.ndarray) -> None:
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                     rgb1=[0.32, 0.36, 0.30], rgb2=[0.25, 0.28, 0.24])
    mat = spec.add_material(name="ground")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    mat.texrepeat = [1.0 / k.length(2.0), 1.0 / k.length(2.0)]
    mat.texuniform = True
    wb = spec.worldbody
    wb.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE,
                size=[k.length(60.0), k.length(30.0), k.length(0.1)],
                pos=[k.length(10.0), 0, 0], material="ground",
                friction=[m.ground_friction, 0.005, 0.0001], contype=0, conaffinity=1,
                solref=list(m.contact_solref), priority=1)  # its solref rules its contacts
    wb.add_light(name="sun", pos=[0, 0, k.length(30.0)], dir=[0.3, 0.2, -1.0],
                 diffuse=[0.8, 0.8, 0.8])
    wb.add_site(name=DESTINATION_SITE, pos=list(destination), size=[k.length(0.3), 0, 0],
                rgba=[0.9, 0.1, 0.1, 1])
    wb.add_geom(name="destination_marker", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                pos=[destination[0], destination[1], k.length(0.01)],
                size=[k.length(0.75), k.length(0.01), 0], rgba=[0.9, 0.1, 0.1, 0.6],
                contype=0, conaffinity=0, group=1)


def build_spec(morph: Morphology, scale: float = 1.0, name: str | None = None) -> BuiltModel:
    """Build and compile one variant; `scale` shrinks it by dynamic similarity."""
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive number, got {scale!r}")
    if morph.hip_yaw and morph.servo is not None:
        raise ValueError("hip_yaw adds a joint per leg; a servo body has one servo per leg "
                         "joint and none for it")
    k = _Scaled(scale)
    torso_z_full, _ = _stand_heights(morph)
    pitch = _tail_pitch(morph, torso_z_full)
    hip_x = _upper_body_com_x(morph, pitch) + morph.hip_ahead_of_com

    spec = mujoco.MjSpec()
    spec.modelname = name or morph.name
    spec.option.timestep = morph.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if morph.elliptic_cone:
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = morph.impratio
    spec.compiler.degree = False
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    bearing = math.radians(morph.destination_bearing_deg)  # + to the animal's left
    ahead = k.length(morph.destination_distance_m)
    destination = np.array([ahead * math.cos(bearing), ahead * math.sin(bearing), 0.0])
    _add_world(spec, morph, k, destination)

    torso = spec.worldbody.add_body(name=TORSO_BODY, pos=[0, 0, k.length(torso_z_full)])
    torso.add_freejoint(name="root")
    _capsule(torso, "torso", (k.length(-morph.torso_half_length), 0, 0),
             (k.length(morph.torso_half_length), 0, 0), k.length(morph.torso_radius),
             k.mass(morph.torso_mass), rgba=[0.35, 0.45, 0.3, 1])
    torso.add_site(name=TORSO_SITE, pos=[0, 0, 0], size=[k.length(0.1), 0, 0])
    torso.add_camera(name="track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                     pos=[k.length(2.0), k.length(-20.0), k.length(2.0)],
                     xyaxes=[1, 0, 0, 0, 0.15, 1])
    _add_head_and_neck(torso, morph, k)
    _add_tail(torso, morph, k, pitch)
    for side in SIDES:
        _add_leg(torso, morph, k, side, hip_x)
    _add_actuators_and_sensors(spec, morph, k)

    model = spec.compile()
    stance = morph.stance_pose
    qpos = model.qpos0.copy()
    ctrl = np.zeros(model.nu)
    for side in SIDES:
        for j in morph.joints:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_{j.name}")
            qpos[model.jnt_qposadr[jid]] = stance[j.name]
            aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{side}_{j.name}")
            ctrl[aid] = stance[j.name]
    # Filtered actuators start at their target: act = ctrl (else they would start from 0,
    # the straight leg, and jolt the body at every reset).
    act = ctrl[model.actuator_actadr[model.actuator_actadr >= 0]] if model.na else []
    spec.add_key(name=STAND_KEY, qpos=qpos.tolist(), ctrl=ctrl.tolist(),
                 act=list(np.asarray(act, dtype=float)))
    model = spec.compile()
    lo, hi = morph.height_band_m
    return BuiltModel(spec, model, morph, scale, joint_names(morph), destination,
                      (lo * scale, hi * scale))
