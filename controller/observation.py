"""Eye-to-destination geometry: the one place the ANN inputs and eq. (5) terms come from.

Decisions (docs/controller.md): distances are 3-D, from the eye to the destination
point on the ground, so they never reach zero and 1/D in eq. (5) stays finite; angles
are measured in the horizontal plane between the eye's facing direction and the
direction to the destination, signed (positive: the destination lies to the left),
because steering needs to know the side, and eq. (5) only takes their cosine.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controller.interfaces import BodyState

N_INPUTS = 6
DISTANCE_NORM_M = 15.0  # the paper's start distance: inputs near 1 at the start
ANGLE_NORM_RAD = np.pi
JOINT_NORM_RAD = np.pi / 2


class EyeGeometry(NamedTuple):
    distance_left: np.ndarray  # D1, m
    distance_right: np.ndarray  # D2, m
    angle_left: np.ndarray  # θ1, rad, signed
    angle_right: np.ndarray  # θ2, rad, signed


def _signed_heading(eye_pos: np.ndarray, eye_dir: np.ndarray, dest: np.ndarray) -> np.ndarray:
    to_goal = dest - eye_pos
    goal_yaw = np.arctan2(to_goal[..., 1], to_goal[..., 0])
    eye_yaw = np.arctan2(eye_dir[..., 1], eye_dir[..., 0])
    return np.angle(np.exp(1j * (goal_yaw - eye_yaw)))  # wrapped to (-π, π]


def eye_geometry(state: BodyState) -> EyeGeometry:
    d1 = np.linalg.norm(state.destination - state.eye_left_pos, axis=-1)
    d2 = np.linalg.norm(state.destination - state.eye_right_pos, axis=-1)
    a1 = _signed_heading(state.eye_left_pos, state.eye_left_dir, state.destination)
    a2 = _signed_heading(state.eye_right_pos, state.eye_right_dir, state.destination)
    return EyeGeometry(d1, d2, a1, a2)


def ann_inputs(
    geometry: EyeGeometry,
    left_leg_angle: np.ndarray,
    right_leg_angle: np.ndarray,
    distance_scale_m: float = DISTANCE_NORM_M,
) -> np.ndarray:
    """The ANN's 6 inputs, normalised to about [-1, 1]; shape (..., 6).

    ``distance_scale_m`` is the start distance of the body at hand (15 m full size, less
    on the scaled rig), so the network sees the same numbers at any scale.
    """
    x = np.stack(
        (
            geometry.distance_left / distance_scale_m,
            geometry.distance_right / distance_scale_m,
            geometry.angle_left / ANGLE_NORM_RAD,
            geometry.angle_right / ANGLE_NORM_RAD,
            left_leg_angle / JOINT_NORM_RAD,
            right_leg_angle / JOINT_NORM_RAD,
        ),
        axis=-1,
    )
    # A broken sensor must not poison the network: NaN reads as 0, ±inf saturates.
    return np.clip(np.nan_to_num(x, nan=0.0, posinf=1e3, neginf=-1e3), -1e3, 1e3)
