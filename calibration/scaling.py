"""Dynamic similarity (Froude) between the full-size T. rex and the scaled rig.

Keeping the Froude number v²/(g·L) equal between two geometrically similar bodies under
the same gravity gives, for a length scale s: lengths × s, masses × s³ (same density),
times × √s, velocities × √s, accelerations × 1, forces × s³, torques × s⁴, powers × s³·⁵;
joint angles are unchanged. A gait keeps its shape on the rig when its CPG runs √(1/s)
times faster: every rate T of eq. (1)–(2) is multiplied by 1/√s (docs/calibration.md).
"""

from __future__ import annotations

import dataclasses
import math

from controller.brain import BrainConfig
from controller.observation import DISTANCE_NORM_M


def time_factor(from_scale: float, to_scale: float) -> float:
    """How much faster time runs on the `to_scale` body: √(from / to)."""
    return math.sqrt(from_scale / to_scale)


def adapt_brain(brain: BrainConfig, from_scale: float, to_scale: float) -> BrainConfig:
    """The same gait on a body of another scale: CPG rates × √(from/to), the reflexes'
    times ÷ √(from/to), distances × to.

    The reflexes' times are the knee lead's gain (the fold per unit of the hip's swing
    rate) and its unfold time constant, the balance reflex's rate gain (hip per unit of
    pitch rate) and its filter: on a body whose gait runs k times faster every rate is k
    times larger, so each is ÷ k for the same fold, the same hip change and the same
    phase lag. The start ramp stays a safety blend in wall-clock seconds."""
    k = time_factor(from_scale, to_scale)
    return dataclasses.replace(brain, t_r=brain.t_r * k, t_a=brain.t_a * k,
                               knee_lead_s=brain.knee_lead_s / k,
                               knee_unfold_s=brain.knee_unfold_s / k,
                               pitch_rate_gain=brain.pitch_rate_gain / k,
                               pitch_rate_s=brain.pitch_rate_s / k,
                               distance_scale_m=DISTANCE_NORM_M * to_scale)


def scale_torque(torque_nm: float, scale: float) -> float:
    return torque_nm * scale**4


def scale_mass(mass_kg: float, scale: float) -> float:
    return mass_kg * scale**3
