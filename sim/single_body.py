"""One controller on one simulated body, tick by tick: the reference path.

The population evaluator is the fast path; this is the plain loop it must agree with
(tests/test_evaluator.py), the direct side of `trex parity`, the live `trex view` and the
benchmark's per-individual baseline: read sensors, add eq. (5)'s step, tick the
controller, command the joints, advance the physics one 1/60 s tick.
"""

from __future__ import annotations

import numpy as np

from controller.brain import BrainConfig, Controller
from controller.fitness import FitnessAccumulator, FitnessSpec
from controller.observation import eye_geometry
from sim.body import SimJoints, SimSensors, SimWorld
from sim.builder import require_yaw_joints


class SingleBody:
    """`genome` driving `world` from its present pose; `step()` runs one tick."""

    def __init__(self, world: SimWorld, genome: np.ndarray, brain: BrainConfig):
        self.world = world
        self.joints, self.sensors = SimJoints(world, lockstep=True), SimSensors(world)
        require_yaw_joints(world.built, brain.yaw_gain)
        self.controller = Controller(genome, brain, self.joints.joint_names,
                                     self.joints.limits, world.stance())
        self.controller.reset(self.joints.read().positions)
        b = world.built
        self.fitness = FitnessAccumulator(FitnessSpec(b.morphology.fitness_weights,
                                                      b.height_band_m), 1)
        self.ticks = 0

    def step(self) -> np.ndarray:
        """One tick; returns the joint angles the controller read at its start."""
        body = self.sensors.body_state()
        geometry = eye_geometry(body)
        self.fitness.add(geometry, body)
        q = self.joints.read().positions
        targets = self.controller.tick(body, q, geometry)[0]
        if self.controller.yaw is not None:  # before command(), which steps the physics
            self.world.set_yaw(self.controller.yaw[0])
        self.joints.command(targets)
        self.ticks += 1
        return q

    def run(self, ticks: int) -> np.ndarray:
        """`ticks` ticks; the joint trajectory, shape (ticks, joints)."""
        traj = np.empty((ticks, len(self.joints.joint_names)))
        for k in range(ticks):
            traj[k] = self.step()
        return traj
