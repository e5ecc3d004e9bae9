"""Body-state sources that need no simulator: a leg rig on a stand, optionally with an IMU."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from controller.interfaces import BodyState


class StaticBody:
    """The start pose, for ever: a rig on a stand does not walk towards its destination."""

    def __init__(self, state: BodyState):
        self.state = state

    def body_state(self) -> BodyState:
        return self.state


class AttitudeBody:
    """The static pose with pitch and roll from a live source (an IMU)."""

    def __init__(self, state: BodyState, attitude: Callable[[], tuple[float, float]]):
        self.state, self.attitude = state, attitude

    def body_state(self) -> BodyState:
        pitch, roll = self.attitude()
        return self.state._replace(pitch=np.asarray(pitch, float), roll=np.asarray(roll, float))
