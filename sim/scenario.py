"""One scenario: everything an episode can vary, and the `World` the evaluator runs it in.

A `Scenario` fixes the destination, the body (mass per part, actuator strength and
damping, joint friction), the ground's friction and softness, the controller's world
(noise on what it sees, a control delay), the start (heading and pose) and a push.
`apply` turns its body, ground and destination into a morphology; `World.of` adds what
happens around the model: the start state, the noise the controller's senses carry tick
by tick, the delay and the push. Sets of scenarios, their ranges and files are
trex/scenarios.py's.

Units are the full-size animal's: distances and push speeds are scaled by the model's size
when applied (length × s, speed × √s by Froude similarity), so one scenario means the same
for the 12 m T. rex and its 1:20 rig. Everything else is a ratio or an angle.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from controller.brain import CONTROL_DT
from sim.builder import STAND_KEY, BuiltModel, build_spec
from sim.contacts import body_weight_n
from sim.morphology import Morphology

MAX_DELAY_TICKS = 2


@dataclass(frozen=True)
class Scenario:
    bearing_deg: float = 0.0  # the destination's bearing from the start, + to the left
    distance_m: float = 15.0
    torso_mass_scale: float = 1.0
    tail_mass_scale: float = 1.0
    leg_mass_scale: float = 1.0
    actuator_scale: float = 1.0  # torque limits and stiffness together
    damping_scale: float = 1.0  # the actuators' and joints' damping
    joint_friction: float = 0.0  # dry friction of each leg joint, × its torque limit
    ground_friction: float = 1.0
    # × the ground contact's time constant (solref[0]): 2 is a ground four times softer.
    # The contact model is a guess at a foot pad (docs/model.md), so a gait's figures
    # should hold over a band of it, not at one setting (docs/scenarios.md).
    ground_timeconst_scale: float = 1.0
    eye_distance_noise: float = 0.0  # s.d. of each eye's distance reading, × the distance
    eye_angle_noise_deg: float = 0.0  # s.d. of each eye's bearing reading
    attitude_noise_deg: float = 0.0  # s.d. of the pitch and roll the controller is given
    joint_noise_deg: float = 0.0  # s.d. of each joint-angle reading
    delay_ticks: int = 0  # targets reach the actuators this many 1/60 s ticks late
    start_heading_deg: float = 0.0  # the body's facing at the start, + to the left
    start_pose_noise_deg: float = 0.0  # s.d. of each leg joint's start angle
    push_time_s: float = 0.0  # when the push comes (0: no push)
    push_speed_m_s: float = 0.0  # the whole body's horizontal speed change
    push_direction_deg: float = 0.0  # 0 from behind (forward), 90 from the right (leftward)
    seed: int = 0  # the noise's and the start pose's random stream

    def to_dict(self) -> dict[str, float | int]:
        return dataclasses.asdict(self)

    @property
    def has_push(self) -> bool:
        return self.push_time_s > 0.0 and self.push_speed_m_s != 0.0


def apply(morph: Morphology, s: Scenario) -> Morphology:
    """The morphology with the scenario's body, ground and destination."""
    joints = tuple(dataclasses.replace(
        j, torque_limit_nm=j.torque_limit_nm * s.actuator_scale,
        kp_nm_per_rad=j.kp_nm_per_rad * s.actuator_scale,
        damping_nms_per_rad=j.damping_nms_per_rad * s.damping_scale) for j in morph.joints)
    servo = morph.servo
    if servo is not None:  # the rig: its servos' strength, damping and friction
        servo = dataclasses.replace(
            servo, kp=servo.kp * s.actuator_scale, force_limit=servo.force_limit
            * s.actuator_scale, kv=servo.kv * s.damping_scale,
            damping=servo.damping * s.damping_scale)
    return morph.with_changes(
        servo=servo, torso_mass=morph.torso_mass * s.torso_mass_scale,
        tail_mass=morph.tail_mass * s.tail_mass_scale,
        thigh_mass=morph.thigh_mass * s.leg_mass_scale,
        shin_mass=morph.shin_mass * s.leg_mass_scale,
        foot_mass=morph.foot_mass * s.leg_mass_scale,
        metatarsus_mass=morph.metatarsus_mass * s.leg_mass_scale,
        joints=joints, ground_friction=s.ground_friction,
        contact_solref=(morph.contact_solref[0] * s.ground_timeconst_scale,
                        morph.contact_solref[1]),
        joint_friction=s.joint_friction,
        destination_distance_m=s.distance_m, destination_bearing_deg=s.bearing_deg)


class Senses(NamedTuple):
    """Per-tick noise on what the controller reads, (ticks, channels) each, in SI units."""

    eye_distance: np.ndarray  # (T, 2) relative
    eye_angle: np.ndarray  # (T, 2) rad
    attitude: np.ndarray  # (T, 2) rad: pitch, roll
    joints: np.ndarray  # (T, 6) rad


@dataclass(frozen=True)
class World:
    """One scenario ready to run: its model, start state and what happens around it."""

    scenario: Scenario
    built: BuiltModel
    state0: np.ndarray  # FULLPHYSICS start state
    sensor0: np.ndarray  # its sensordata
    senses: Senses | None  # None: the controller reads the truth
    delay_ticks: int
    push_tick: int  # -1: no push
    push_velocity: np.ndarray  # (2,) m/s, world frame, at the model's size

    @property
    def weight_n(self) -> float:
        return body_weight_n(self.built.model)

    @classmethod
    def of(cls, built: BuiltModel, s: Scenario, steps: int,
           state_spec: int = mujoco.mjtState.mjSTATE_FULLPHYSICS) -> World:
        """`built` must be `apply(morph, s)` built; `steps` the episode's ticks."""
        m = built.model
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.key(STAND_KEY).id)
        rng = np.random.default_rng([s.seed, 0x5CE])
        if s.start_heading_deg:
            half = math.radians(s.start_heading_deg) / 2
            yaw = np.array([math.cos(half), 0.0, 0.0, math.sin(half)])
            quat = d.qpos[3:7].copy()
            mujoco.mju_mulQuat(d.qpos[3:7], yaw, quat)
        legs = [m.jnt_qposadr[m.joint(n).id] for n in built.joint_names]
        pose = rng.standard_normal(len(legs)) * math.radians(s.start_pose_noise_deg)
        if s.start_pose_noise_deg:
            lo, hi = m.jnt_range[[m.joint(n).id for n in built.joint_names]].T
            d.qpos[legs] = np.clip(d.qpos[legs] + pose, lo, hi)
        mujoco.mj_forward(m, d)
        state0 = np.empty(mujoco.mj_stateSize(m, state_spec))
        mujoco.mj_getState(m, d, state0, state_spec)
        senses = None
        noise = (s.eye_distance_noise, s.eye_angle_noise_deg, s.attitude_noise_deg,
                 s.joint_noise_deg)
        if any(noise):
            z = rng.standard_normal((steps, 12))
            r = math.radians
            senses = Senses(z[:, 0:2] * s.eye_distance_noise, z[:, 2:4] * r(s.eye_angle_noise_deg),
                            z[:, 4:6] * r(s.attitude_noise_deg), z[:, 6:12] * r(s.joint_noise_deg))
        push_tick = round(s.push_time_s / CONTROL_DT) if s.has_push else -1
        a = math.radians(s.push_direction_deg)
        speed = s.push_speed_m_s * math.sqrt(built.scale)
        push = np.array([speed * math.cos(a), speed * math.sin(a)])
        if s.delay_ticks not in range(MAX_DELAY_TICKS + 1):
            raise ValueError(f"delay_ticks must be 0..{MAX_DELAY_TICKS}, got {s.delay_ticks}")
        return cls(s, built, state0, d.sensordata.copy(), senses, int(s.delay_ticks),
                   push_tick if push_tick < steps else -1, push)


def build_worlds(morph: Morphology, scenarios: list[Scenario], scale: float, name: str,
                 steps: int, substeps_factor: int = 1) -> list[World]:
    """Each scenario's world for an episode of `steps` ticks (`substeps_factor` 2: at half
    the physics step, for the step check)."""
    if substeps_factor != 1:
        morph = morph.with_changes(physics_substeps=substeps_factor * morph.physics_substeps)
    return [World.of(build_spec(apply(morph, s), scale=scale, name=name), s, steps)
            for s in scenarios]
