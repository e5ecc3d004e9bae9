"""Dynamixel servos as MuJoCo actuators, for the scaled rig model.

Numbers for the XM430-W350 are MuJoCo Menagerie's system-identified values for the
ROBOTIS OP3 (robotis_op3/op3.xml, whose joints are XM430-W350 servos): position
actuator kp 21.1 N·m/rad, joint damping 1.084 N·m·s/rad, armature 0.045 kg·m²,
frictionloss 0.03 N·m, force range ±5 N·m. For the XL430-W250 (gear ratio 258.5:1 against
353.5:1) the rotor's reflected inertia and the motor's back-EMF damping scale with the
gear ratio squared (× 0.535), the force limit is its 1.5 N·m stall torque, and kp and
frictionloss are kept (kp is set by the same firmware gain; friction is the gearbox's).
The derived XL430 numbers are an estimate, not an identification (docs/rig.md).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ServoActuator:
    name: str
    kp: float  # N·m/rad
    damping: float  # N·m·s/rad, joint
    armature: float  # kg·m², joint
    frictionloss: float  # N·m, joint
    force_limit: float  # N·m


XM430_W350 = ServoActuator("xm430", kp=21.1, damping=1.084, armature=0.045,
                           frictionloss=0.03, force_limit=5.0)
_RATIO2 = (258.5 / 353.5) ** 2
XL430_W250 = ServoActuator("xl430", kp=21.1, damping=1.084 * _RATIO2,
                           armature=0.045 * _RATIO2, frictionloss=0.03, force_limit=1.5)
SERVOS = {s.name: s for s in (XL430_W250, XM430_W350)}
