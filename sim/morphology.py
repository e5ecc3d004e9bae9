"""Body plans of the two T. rex variants, as plain data.

The paper does not publish part sizes or densities, so these are ours (see
docs/model.md). Every length is in metres, mass in kilograms and torque in N·m at full
size; the builder applies the `scale` argument by dynamic similarity (Froude), so one
`Morphology` describes both the 12 m animal and the scaled servo rig.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from controller.brain import CONTROL_DT  # the one control period (1/60 s, Table 1)
from sim.servo_actuator import XL430_W250, ServoActuator


@dataclass(frozen=True)
class LegJoint:
    """One actuated leg hinge: range and actuator at full size."""

    name: str
    range_rad: tuple[float, float]
    torque_limit_nm: float
    kp_nm_per_rad: float
    damping_nms_per_rad: float


@dataclass(frozen=True)
class Morphology:
    """Sizes, masses and the standing pose of one T. rex variant at full size."""

    name: str
    description: str
    height_band_m: tuple[float, float]
    fitness_weights: tuple[float, float, float]  # alpha, beta, gamma of eq. (5)
    # Torso: a capsule along the body axis.
    torso_half_length: float = 1.7
    torso_radius: float = 0.75
    torso_mass: float = 4200.0
    # Neck and head are rigid on the torso (the paper actuates only the legs).
    neck_length: float = 1.3
    neck_radius: float = 0.35
    neck_mass: float = 450.0
    neck_pitch_deg: float = 20.0  # neck rises towards the head
    head_length: float = 1.5
    head_radius: float = 0.4
    head_mass: float = 550.0
    eye_yaw_deg: float = 15.0  # each eye looks this far outward of straight ahead
    # Tail: a chain of segments on stiff passive hinges.
    tail_length: float = 5.5
    tail_segments: int = 2
    tail_radius_root: float = 0.45
    tail_radius_tip: float = 0.18
    tail_mass: float = 1000.0
    tail_pitch_deg: float | None = None  # None: slope so the tip touches the ground
    tail_stiffness_nm_per_rad: float = 4.0e5
    tail_damping_nms_per_rad: float = 4.0e4
    # Declared on the tail's geoms, but the ground's priority makes its friction every
    # contact's: the tail drags on the ground friction (docs/model.md, Physics).
    tail_friction: float = 0.5
    # Legs.
    hip_width: float = 0.55  # half distance between the hips
    # The leg's fixed inward tilt in the front view: thigh and shin swing in a plane rolled
    # this far towards the midline, the foot body rolled back so the sole stays flat. It
    # puts the feet under the body (a narrow-gauge trackway) with sagittal joints only.
    leg_adduction_deg: float = 0.0
    hip_drop: float = 0.35  # hip joint below the torso axis
    hip_ahead_of_com: float = 0.0  # hips placed this far ahead of the upper body's COM
    thigh_length: float = 2.2
    shin_length: float = 2.2
    thigh_radius: float = 0.28
    shin_radius: float = 0.2
    thigh_mass: float = 450.0
    shin_mass: float = 200.0
    foot_length: float = 1.4
    foot_width: float = 0.55
    foot_thickness: float = 0.16
    foot_ahead: float = 0.35  # foot-box centre ahead of the ankle
    foot_mass: float = 100.0
    foot_friction: float = 1.0
    # Digitigrade (anatomical model): a metatarsus from the ankle down and forward at this
    # angle from vertical in the standing pose, the toes (the foot box, geom `*_toe`) at its
    # end. 0 = the paper variants' flat box foot under the ankle.
    metatarsus_length: float = 0.0
    metatarsus_radius: float = 0.12
    metatarsus_mass: float = 0.0
    metatarsus_angle_deg: float = 30.0
    stance_flex_deg: float = 20.0  # hip −φ, knee +2φ, ankle −φ in the standing pose
    joints: tuple[LegJoint, ...] = (
        LegJoint("hip", (-1.2, 1.0), 1.5e5, 2.5e6, 1.5e5),
        LegJoint("knee", (-0.2, 2.0), 1.5e5, 2.5e6, 1.5e5),
        LegJoint("ankle", (-1.4, 1.0), 8.0e4, 8.0e5, 5.0e4),
    )
    physics_substeps: int = 8  # physics steps per 1/60 s control tick (docs/model.md)
    # Contact and actuator physics (docs/model.md, "Physics"): 0 = no target
    # filter; else the position actuators follow the tick's target through a first-order
    # filter of this time constant, so a new target is a ramp, not a step, within a tick.
    target_timeconst_s: float = CONTROL_DT
    elliptic_cone: bool = True
    impratio: float = 1.0
    # × every position actuator's stiffness (kp), torque limits and damping kept. Stiff
    # servos make the biped's fast walk hop: brief flights, one-footed landings that skid
    # (docs/model.md, "Actuator stiffness").
    actuator_stiffness_scale: float = 1.0
    contact_solref: tuple[float, float] = (0.02, 1.0)  # ground contact (time const, damping)
    # A yaw hinge at each hip, about the vertical, before the hip's own (docs/controller.md,
    # "The hip yaw"): what a walk whose feet grip turns with. Not a leg joint of the joint
    # interface (the rig has six servos): the controller drives it with its hip yaw reflex.
    hip_yaw: bool = False
    # The scaled rig: every leg joint driven by this servo model (unscaled numbers).
    servo: ServoActuator | None = None
    default_scale: float = 1.0
    ground_friction: float = 1.0
    joint_friction: float = 0.0  # dry friction of each leg joint, × its torque limit
    tail_may_touch: bool = False  # the tail-support model stands on its tail (a tripod)
    # Where the destination is, at full size: the paper's 15 m straight ahead by default
    # (a scenario moves it: trex/scenarios.py).
    destination_distance_m: float = 15.0
    destination_bearing_deg: float = 0.0

    def with_changes(self, **changes: object) -> Morphology:
        """A copy with some fields changed (the knob for tuning part sizes)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    @property
    def timestep(self) -> float:
        return CONTROL_DT / self.physics_substeps

    @property
    def stance_pose(self) -> dict[str, float]:
        phi = math.radians(self.stance_flex_deg)
        return {"hip": -phi, "knee": 2.0 * phi, "ankle": -phi}

    @property
    def digitigrade(self) -> bool:
        return self.metatarsus_length > 0

    @property
    def total_mass(self) -> float:
        legs = 2 * (self.thigh_mass + self.shin_mass + self.foot_mass + self.metatarsus_mass)
        return self.torso_mass + self.neck_mass + self.head_mass + self.tail_mass + legs


# The physics the first committed results were evolved under (1/240 s, step targets,
# pyramidal cones): `m.with_changes(**FIRST_PHYSICS)` replays them bit for bit.
FIRST_PHYSICS: dict[str, object] = {"physics_substeps": 4, "target_timeconst_s": 0.0,
                                    "elliptic_cone": False}

TAIL_SUPPORT = Morphology(
    name="tail",
    description="tail-support: stands on two legs with the tail on the ground (tripod)",
    height_band_m=(4.5, 5.0),
    fitness_weights=(1.0, 1.0, 2.0),
    hip_ahead_of_com=0.5,
    tail_may_touch=True,
)

FULL_BIPED = Morphology(
    name="biped",
    description="full biped: stands on two legs, tail clear of the ground",
    height_band_m=(2.2, 3.5),
    fitness_weights=(10.0, 8.0, 9.0),
    thigh_length=1.45,
    shin_length=1.45,
    stance_flex_deg=30.0,
    tail_pitch_deg=-4.0,
    hip_ahead_of_com=-0.25,
    foot_length=1.6,
    foot_width=0.7,
    tail_stiffness_nm_per_rad=1.2e6,
    tail_damping_nms_per_rad=1.0e5,
)

RIG = TAIL_SUPPORT.with_changes(
    name="rig",
    description="the tail-support T. rex at 1:20, each leg joint an XL430-W250 servo",
    servo=XL430_W250,
    default_scale=1.0 / 20.0,
    physics_substeps=10,  # 1/600 s: small bodies and stiff servos need the finer step
    target_timeconst_s=0.0,  # the servo's own loop follows a goal; no MuJoCo-side filter
    elliptic_cone=False,
)

ANATOMICAL = Morphology(
    name="anatomical",
    description="built from published anatomy: digitigrade legs, centre of mass ahead of "
                "the hips, tail clear of the ground (docs/model.md cites each figure)",
    height_band_m=(2.8, 4.2),  # the standing torso centre (3.48 m) ± 20 %
    fitness_weights=(10.0, 8.0, 9.0),  # the full biped's: the same upright-biped goals
    # Axial body 6 030 kg (Henderson 2018, Table 2); its split is ours (docs/model.md).
    torso_half_length=1.8,
    torso_radius=0.8,
    torso_mass=3900.0,
    neck_length=1.2,
    neck_radius=0.35,
    neck_mass=400.0,
    head_length=1.4,
    head_radius=0.4,
    head_mass=500.0,
    tail_length=5.0,
    tail_mass=1230.0,
    tail_radius_root=0.5,
    tail_radius_tip=0.12,
    tail_pitch_deg=-4.0,
    tail_stiffness_nm_per_rad=1.5e6,
    tail_damping_nms_per_rad=1.2e5,
    hip_width=0.45,
    # Narrow-gauge theropod trackways (pace angulation 160–170°, Day et al. 2002): at a
    # 3.5 m stride the feet land about 0.12 m either side of the midline (docs/model.md).
    leg_adduction_deg=7.9,
    hip_ahead_of_com=-0.75,  # whole-body centre of mass ≈ 0.6 m ahead of the hips
    # Sue (FMNH PR 2081, Brochu 2003): femur 1.308 m, tibia + tarsus 1.245 m, MT III 0.671 m.
    thigh_length=1.308,
    shin_length=1.245,
    metatarsus_length=0.671,
    metatarsus_angle_deg=30.0,
    thigh_radius=0.3,
    shin_radius=0.2,
    metatarsus_radius=0.1,
    # One leg 1 430 kg (Henderson 2018), split thigh/shank/metatarsus/toes by us.
    thigh_mass=890.0,
    shin_mass=360.0,
    metatarsus_mass=120.0,
    foot_mass=60.0,
    # The toes' footprint, Tyrannosauripus (Lockley & Hunt 1994): about 0.83 × 0.71 m.
    foot_length=0.83,
    foot_width=0.71,
    foot_thickness=0.16,
    foot_ahead=0.2,
    stance_flex_deg=20.0,
    # 1/720 s: standing on both flat feet, the two adducted legs close a loop through the
    # ground whose hinges are not parallel, and at 1/480 s that stiff loop rocks the body
    # (75 mm of creep in 10 s, a foot's load 0–0.77 BW); at 1/720 s it stands still.
    physics_substeps=12,
    joints=(
        LegJoint("hip", (-1.2, 1.0), 2.0e5, 3.2e6, 1.9e5),
        LegJoint("knee", (-0.2, 2.0), 2.0e5, 3.2e6, 1.9e5),
        LegJoint("ankle", (-1.4, 1.0), 1.2e5, 2.5e6, 1.5e5),
    ),
)
