"""The two interfaces every body offers the controller: joints and body state.

A body is a MuJoCo T. rex, the scaled rig twin, a Dynamixel chain, or a test fake. The
controller only ever sees these records, so it runs unchanged on all of them. Arrays may
carry a leading population axis (shape ``(P, ...)``); a single body has none.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np


class JointState(NamedTuple):
    """One reading of all joints, in the interface's fixed joint order."""

    positions: np.ndarray  # rad
    velocities: np.ndarray  # rad/s
    efforts: np.ndarray  # N·m (sim) or the servo's load estimate converted to N·m
    timestamp: float  # s, on the body's own clock


class JointLimits(NamedTuple):
    lower: np.ndarray  # rad
    upper: np.ndarray  # rad

    def clamp(self, targets: np.ndarray) -> np.ndarray:
        return np.clip(targets, self.lower, self.upper)


@runtime_checkable
class JointInterface(Protocol):
    """Read joint state, command joint targets; nothing else crosses to a body."""

    @property
    def joint_names(self) -> tuple[str, ...]: ...

    @property
    def limits(self) -> JointLimits: ...

    def read(self) -> JointState: ...

    def command(self, targets_rad: np.ndarray) -> None: ...

    def close(self) -> None: ...


class BodyState(NamedTuple):
    """Where the eyes are and look, where the goal is, and the torso's attitude.

    Positions are world coordinates in metres, directions are unit vectors, angles are
    radians. With a population axis every field gains a leading ``P``.
    """

    eye_pos: np.ndarray  # (..., 2, 3): row 0 the left eye, row 1 the right eye
    eye_dir: np.ndarray  # (..., 2, 3): each eye's facing direction
    destination: np.ndarray  # (..., 3)
    pitch: np.ndarray  # (...,) torso pitch, nose-down positive
    roll: np.ndarray  # (...,) torso roll
    torso_height: np.ndarray  # (...,) torso-centre height above the ground, m


@runtime_checkable
class BodySensors(Protocol):
    """Source of the body state (simulator, IMU, static stand or rig twin)."""

    def body_state(self) -> BodyState: ...
