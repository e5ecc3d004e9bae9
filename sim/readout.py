"""Turn MuJoCo sensordata into the controller's records, batched over any leading axes.

The builder adds one sensor per quantity the controller needs, so a whole population's
body and joint state comes out of one ``(P, nsensordata)`` array with slicing and a few
vectorised operations, and a single ``MjData`` goes through the very same code.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from controller.interfaces import BodyState, JointState


def pitch_roll_from_quat(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pitch (nose-down positive, about +y) and roll (about +x) of (w, x, y, z) quats."""
    w, x, y, z = np.moveaxis(q, -1, 0).copy()  # contiguous rows: ~3× faster at P = 200
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return pitch, roll


@dataclass(frozen=True)
class SensorLayout:
    """Where each named sensor sits in ``sensordata``."""

    slices: dict[str, slice]
    joint_names: tuple[str, ...]
    destination: np.ndarray
    _dest_cache: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def of(cls, model: mujoco.MjModel, joint_names: tuple[str, ...],
           destination: np.ndarray) -> SensorLayout:
        slices = {}
        for i in range(model.nsensor):
            adr, dim = int(model.sensor_adr[i]), int(model.sensor_dim[i])
            slices[mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, i)] = slice(adr, adr + dim)
        for kind in ("pos", "dir"):  # the builder puts left and right eye side by side
            slices[f"eyes_{kind}"] = slice(slices[f"eye_left_{kind}"].start,
                                           slices[f"eye_right_{kind}"].stop)
        for kind in ("qpos", "qvel", "force"):  # the per-joint sensors are contiguous
            first, last = slices[f"{joint_names[0]}_{kind}"], slices[f"{joint_names[-1]}_{kind}"]
            slices[kind] = slice(first.start, last.stop)
        return cls(slices, joint_names, np.asarray(destination, dtype=float))

    def body_state(self, sd: np.ndarray) -> BodyState:
        s = self.slices
        torso = sd[..., s["torso_pos"]]
        pitch, roll = pitch_roll_from_quat(sd[..., s["torso_quat"]])
        lead = sd.shape[:-1]
        return BodyState(
            eye_pos=sd[..., s["eyes_pos"]].reshape(*lead, 2, 3),
            eye_dir=sd[..., s["eyes_dir"]].reshape(*lead, 2, 3),
            destination=self._destination(torso.shape),
            pitch=pitch,
            roll=roll,
            torso_height=torso[..., 2],
        )

    def _destination(self, shape: tuple[int, ...]) -> np.ndarray:
        cached = self._dest_cache.get(shape)
        if cached is None:
            cached = self._dest_cache[shape] = np.broadcast_to(self.destination, shape)
        return cached

    def joint_state(self, sd: np.ndarray, timestamp: float) -> JointState:
        s = self.slices
        return JointState(
            positions=sd[..., s["qpos"]].copy(),
            velocities=sd[..., s["qvel"]].copy(),
            efforts=sd[..., s["force"]].copy(),
            timestamp=timestamp,
        )

    def torso_position(self, sd: np.ndarray) -> np.ndarray:
        return sd[..., self.slices["torso_pos"]]
