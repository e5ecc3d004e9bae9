"""Model radians ↔ servo ticks and rad/s ↔ velocity units: the one place they convert.

ticks = zero + direction · angle · 4096 / 2π, and back. In single-turn position mode a
servo reports 0–4095, so `ticks_to_rad` unwraps a reading to the turn nearest the joint's
calibrated range; in extended position mode readings are signed 32-bit and pass through.
"""

from __future__ import annotations

import math

import numpy as np

from calibration.record import Calibration

# The X-series encoder and velocity unit (e-Manual); `calibration` is a leaf and does not
# import `hw`, so tests/test_calibration.py checks these against hw.control_table.
TICKS_PER_TURN = 4096
VELOCITY_UNIT_RPM = 0.229
TICKS_PER_RAD = TICKS_PER_TURN / (2.0 * math.pi)
VELOCITY_UNITS_PER_RAD_S = 60.0 / (2.0 * math.pi) / VELOCITY_UNIT_RPM


class JointConverter:
    """Vectorised conversions for the joints of one calibration, in its joint order."""

    def __init__(self, calibration: Calibration, extended: bool = False):
        j = calibration.joints
        self.calibration = calibration
        self.joint_names = calibration.joint_names
        self.servo_ids = calibration.servo_ids
        self.homing_offsets = tuple(x.homing_offset for x in j)
        self.position_gains = tuple(x.position_gains for x in j)
        self.zero = np.array([x.zero_ticks for x in j], dtype=float)
        self.direction = np.array([x.direction for x in j], dtype=float)
        self.min_ticks = np.array([x.min_ticks for x in j], dtype=float)
        self.max_ticks = np.array([x.max_ticks for x in j], dtype=float)
        self.extended = extended
        self._center = 0.5 * (self.min_ticks + self.max_ticks)
        lo = self.ticks_to_rad(self.min_ticks)
        hi = self.ticks_to_rad(self.max_ticks)
        self.lower_rad, self.upper_rad = np.minimum(lo, hi), np.maximum(lo, hi)

    def rad_to_ticks(self, rad: np.ndarray) -> np.ndarray:
        """Goal ticks (whole numbers) for joint angles; not clamped (see `clamp_ticks`)."""
        return np.rint(self.zero + self.direction * np.asarray(rad) * TICKS_PER_RAD)

    def clamp_ticks(self, ticks: np.ndarray) -> np.ndarray:
        return np.clip(ticks, self.min_ticks, self.max_ticks)

    def ticks_to_rad(self, ticks: np.ndarray) -> np.ndarray:
        t = np.asarray(ticks, dtype=float)
        if not self.extended:  # readings wrap at 4096: take the turn nearest the range
            t = t + TICKS_PER_TURN * np.round((self._center - t) / TICKS_PER_TURN)
        return self.direction * (t - self.zero) / TICKS_PER_RAD

    def rad_s_to_velocity_units(self, rad_s: np.ndarray) -> np.ndarray:
        return np.rint(self.direction * np.asarray(rad_s) * VELOCITY_UNITS_PER_RAD_S)

    def velocity_units_to_rad_s(self, units: np.ndarray) -> np.ndarray:
        return self.direction * np.asarray(units, dtype=float) / VELOCITY_UNITS_PER_RAD_S


def signed32(value: int) -> int:
    """A 4-byte register read as unsigned → its signed value (extended position mode)."""
    value &= 0xFFFFFFFF
    return value - (1 << 32) if value & 0x80000000 else value
