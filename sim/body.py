"""One simulated body behind the controller's two interfaces.

`SimWorld` owns the MjData and the clock; `SimJoints` and `SimSensors` are thin views
on it. In lockstep mode every `command()` also advances the physics by one control tick,
so a loop written for real hardware (where time passes between ticks by itself) drives
the simulator unchanged.
"""

from __future__ import annotations

import mujoco
import numpy as np

from controller.brain import CONTROL_DT
from controller.interfaces import BodyState, JointLimits, JointState
from sim.builder import STAND_KEY, BuiltModel, joint_limits, yaw_actuators
from sim.readout import SensorLayout


class SimWorld:
    def __init__(self, built: BuiltModel):
        self.built = built
        self.model = built.model
        self.data = mujoco.MjData(self.model)
        self.layout = SensorLayout.of(self.model, built.joint_names, built.destination)
        self.substeps = round(CONTROL_DT / self.model.opt.timestep)
        ids = [self.model.actuator(n).id for n in built.joint_names]
        self._actuator_ids = np.array(ids)
        self.yaw_ids = yaw_actuators(self.model)  # the hip yaws, if the body has them
        self.reset()

    def reset(self) -> None:
        key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, STAND_KEY)
        mujoco.mj_resetDataKeyframe(self.model, self.data, key)
        mujoco.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def set_targets(self, targets_rad: np.ndarray) -> None:
        self.data.ctrl[self._actuator_ids] = targets_rad

    def stance(self) -> np.ndarray:
        """The leg joints' present targets (at reset: the standing pose's)."""
        return self.data.ctrl[self._actuator_ids].copy()

    def set_yaw(self, targets_rad: np.ndarray) -> None:
        """The hip yaws' targets, left and right (sim/builder.py, hip_yaw)."""
        self.data.ctrl[self.yaw_ids] = targets_rad

    def advance(self, ticks: int = 1) -> None:
        """Step the physics by whole control ticks.

        Sensors are those ``mj_step`` computed, one physics substep before the end of
        the tick, exactly as ``mujoco.rollout`` reports them to the population
        evaluator, so both paths see the same numbers.
        """
        mujoco.mj_step(self.model, self.data, nstep=self.substeps * ticks)

    def torso_position(self) -> np.ndarray:
        return self.layout.torso_position(self.data.sensordata).copy()


class SimJoints:
    """`JointInterface` over a `SimWorld` (clamps targets to the joint ranges)."""

    def __init__(self, world: SimWorld, lockstep: bool = False):
        self.world = world
        self.lockstep = lockstep
        self._limits = joint_limits(world.model, world.built.joint_names)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.world.built.joint_names

    @property
    def limits(self) -> JointLimits:
        return self._limits

    def read(self) -> JointState:
        return self.world.layout.joint_state(self.world.data.sensordata, self.world.time)

    def command(self, targets_rad: np.ndarray) -> None:
        self.world.set_targets(self._limits.clamp(np.asarray(targets_rad, dtype=float)))
        if self.lockstep:
            self.world.advance()

    def close(self) -> None:
        """A simulated body has nothing to release."""


class SimSensors:
    """`BodySensors` over a `SimWorld`."""

    def __init__(self, world: SimWorld):
        self.world = world

    def body_state(self) -> BodyState:
        return self.world.layout.body_state(self.world.data.sensordata.copy())
