"""Eye-to-destination geometry: the one place the ANN inputs and eq. (5) terms come from.

Decisions (docs/controller.md): distances are 3-D, from the eye to the destination
point on the ground, so they never reach zero and 1/D in eq. (5) stays finite; angles
are measured in the horizontal plane between the eye's facing direction and the
direction to the destination, signed (positive: the destination lies to the left),
because steering needs to know the side, and eq. (5) only takes their cosine. Both eyes
are computed together, as the last-but-one axis of size 2 (left, right).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controller.interfaces import BodyState

N_INPUTS = 6
DISTANCE_NORM_M = 15.0  # the paper's start distance: inputs near 1 at the start
INPUT_LIMIT = 1e4  # raw units; ±inf from a broken sensor saturates here


class EyeGeometry(NamedTuple):
    distance: np.ndarray  # (..., 2): D1, D2 in m
    angle: np.ndarray  # (..., 2): θ1, θ2 in rad, signed, in (−π, π]


def _horizontal(v: np.ndarray) -> np.ndarray:
    """The (x, y) part of 3-vectors as complex numbers x + iy, without copying."""
    try:
        return v[..., :2].view(np.complex128)[..., 0]
    except ValueError:  # last axis not contiguous (a broadcast or transposed input)
        return np.ascontiguousarray(v)[..., :2].view(np.complex128)[..., 0]


def eye_geometry(state: BodyState) -> EyeGeometry:
    to_goal = np.asarray(state.destination)[..., None, :] - state.eye_pos
    distance = np.sqrt(np.vecdot(to_goal, to_goal))
    # arg(goal · conj(eye)) is the signed horizontal angle from the eye to the goal.
    z = _horizontal(to_goal) * np.conj(_horizontal(state.eye_dir))
    angle = np.arctan2(z.imag, z.real)
    return EyeGeometry(distance, angle)


def squared_ground_distances(geometry: EyeGeometry, state: BodyState) -> np.ndarray:
    """Each eye's squared ground distance to the destination, (..., 2): the 3-D distance²
    less the height difference², unclipped (a noisy range can read below the height)."""
    dz = state.eye_pos[..., 2] - np.asarray(state.destination)[..., None, 2]
    return geometry.distance**2 - dz**2


def ground_distances(geometry: EyeGeometry, state: BodyState) -> np.ndarray:
    """Each eye's distance to the destination in the ground plane, (..., 2): the 3-D
    distance less the height difference (what arrival is judged by)."""
    return np.sqrt(np.maximum(squared_ground_distances(geometry, state), 0.0))


def nearest_ground_distance(geometry: EyeGeometry, state: BodyState) -> np.ndarray:
    """The nearer eye's ground distance to the destination, (...): arrival's measure."""
    return ground_distances(geometry, state).min(axis=-1)


class InputScale(NamedTuple):
    """Divisors that bring the six inputs to about ±1."""

    distance_m: float = DISTANCE_NORM_M  # the start distance (15·scale on the rig)
    angle_rad: float = np.pi
    joint_rad: float = np.pi / 2

    def vector(self) -> np.ndarray:
        d, a, j = 1.0 / self.distance_m, 1.0 / self.angle_rad, 1.0 / self.joint_rad
        return np.array([d, d, a, a, j, j])


def raw_inputs(geometry: EyeGeometry, leg_angles: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The ANN's 6 inputs in SI units (m, rad), sanitised, into `out` (P, 6).

    A NaN sensor reads as 0 and ±inf saturates at ±INPUT_LIMIT, so a broken sensor can
    never poison the network. The check costs two operations when all is well (one sum
    of |x| is NaN, inf or large exactly when some input is); the controller folds
    `InputScale` into its first layer.
    """
    p = leg_angles.shape[0]
    out[:, 0:2] = geometry.distance.reshape(p, 2)
    out[:, 2:4] = geometry.angle.reshape(p, 2)
    out[:, 4:6] = leg_angles
    if not np.add.reduce(np.abs(out), axis=None) <= INPUT_LIMIT * out.size:
        np.copyto(out, 0.0, where=np.isnan(out))
        np.clip(out, -INPUT_LIMIT, INPUT_LIMIT, out=out)
    return out


def ann_inputs(geometry: EyeGeometry, leg_angles: np.ndarray,
               scale: InputScale | None = None) -> np.ndarray:
    """The ANN's 6 inputs (D1, D2, θ1, θ2, left hip, right hip), normalised; (P, 6)."""
    x = raw_inputs(geometry, leg_angles, np.empty((leg_angles.shape[0], N_INPUTS)))
    return x * (scale or InputScale()).vector()
