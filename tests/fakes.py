"""Test doubles: bodies built from plain numbers, no simulator."""

from __future__ import annotations

import numpy as np

from controller.interfaces import BodyState, JointLimits

JOINTS = ("left_hip", "left_knee", "left_ankle", "right_hip", "right_knee", "right_ankle")
LIMITS = JointLimits(np.array([-1.2, -0.2, -1.4] * 2), np.array([1.0, 2.0, 1.0] * 2))
STANCE = np.array([-0.35, 0.7, -0.35] * 2)


def body_state(eye_pos, eye_dir, destination=(15.0, 0.0, 0.0), pitch=0.0, roll=0.0,
               height=4.7) -> BodyState:
    eye_pos = np.asarray(eye_pos, dtype=float)
    lead = eye_pos.shape[:-2]
    return BodyState(
        eye_pos=eye_pos,
        eye_dir=np.broadcast_to(np.asarray(eye_dir, dtype=float), eye_pos.shape).copy(),
        destination=np.broadcast_to(np.asarray(destination, dtype=float), (*lead, 3)).copy(),
        pitch=np.broadcast_to(np.asarray(pitch, dtype=float), lead).copy(),
        roll=np.broadcast_to(np.asarray(roll, dtype=float), lead).copy(),
        torso_height=np.broadcast_to(np.asarray(height, dtype=float), lead).copy(),
    )


def random_body(rng: np.random.Generator, population: int) -> BodyState:
    eye_pos = rng.normal(0, 3, (population, 2, 3))
    d = rng.normal(size=(population, 2, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return body_state(eye_pos, d, pitch=rng.normal(0, 0.3, population),
                      roll=rng.normal(0, 0.3, population),
                      height=rng.uniform(0, 6, population))
