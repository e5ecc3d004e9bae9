"""The ground's forces on each body part, for a whole population, from sensordata alone.

The builder gives every body part a contact sensor against the ground (net force in world
axes and whether it touches; sim/builder.py CONTACT_SENSORS). Per tick the evaluator hands
this every physics substep's sensordata of the lane; impulses are forces × timestep over
all substeps — gathered with numpy, no per-contact Python. What it keeps per individual:
each part group's vertical and forward (+x) impulse, the peak total ground force, and
when the head, neck or torso, and the tail, first touched the ground.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controller.brain import CONTROL_DT
from sim.readout import SensorLayout

GROUPS = ("feet", "tail", "head_neck_torso", "legs")
SENSOR_GROUP = {"contact_left_foot": "feet", "contact_right_foot": "feet",
                "contact_tail": "tail", "contact_torso": "head_neck_torso",
                "contact_head": "head_neck_torso", "contact_left_thigh": "legs",
                "contact_left_shin": "legs", "contact_right_thigh": "legs",
                "contact_right_shin": "legs"}
BODY, TAIL = GROUPS.index("head_neck_torso"), GROUPS.index("tail")


class ContactSummary(NamedTuple):
    """Per individual: arrays with the population axis first."""

    vertical_impulse_n_s: np.ndarray  # (P, len(GROUPS))
    forward_impulse_n_s: np.ndarray  # (P, len(GROUPS)); > 0 pushes towards +x
    peak_ground_force_n: np.ndarray  # (P,) the largest total vertical force in a substep
    body_touch_time_s: np.ndarray  # (P,) head, neck or torso first on the ground; NaN never
    tail_touch_time_s: np.ndarray  # (P,)

    @staticmethod
    def concatenate(parts: list[ContactSummary]) -> ContactSummary:
        return ContactSummary(*(np.concatenate([getattr(p, f) for p in parts])
                                for f in ContactSummary._fields))


class ContactAccumulator:
    """Running contact figures of P individuals (`add` once per tick)."""

    def __init__(self, layout: SensorLayout, population: int, timestep: float):
        names = [n for n in SENSOR_GROUP if n in layout.slices]
        starts = np.array([layout.slices[n].start for n in names], dtype=int)
        self.n = len(names)
        # One gather per tick: each sensor's contact count, then fx, then fz.
        self.columns = np.concatenate([starts, starts + 1, starts + 3])
        self.group = np.zeros((len(names), len(GROUPS)))
        for i, n in enumerate(names):
            self.group[i, GROUPS.index(SENSOR_GROUP[n])] = 1.0
        self.h = timestep
        # count, fx and fz blocks summed into their groups by one matrix product
        self.blocks = np.kron(np.eye(3), self.group)
        P = population
        self.vertical = np.zeros((P, len(GROUPS)))
        self.forward = np.zeros((P, len(GROUPS)))
        self.peak = np.zeros(P)
        self.body_touch = np.full(P, np.nan)
        self.tail_touch = np.full(P, np.nan)

    def add(self, substeps_sd: np.ndarray, rows: np.ndarray | slice, tick: int
            ) -> tuple[np.ndarray, np.ndarray]:
        """One tick's substeps' sensordata (n, nsub, nsd) of `rows`; returns whether the
        head/neck/torso and the tail touched the ground during it, (n,) each."""
        S = self.n
        x = substeps_sd[..., self.columns]  # (n, nsub, 3S)
        sums = x.sum(axis=1) @ self.blocks  # (n, 3 × groups): counts, fx, fz
        G = len(GROUPS)
        self.vertical[rows] += sums[:, 2 * G:] * self.h
        self.forward[rows] += sums[:, G:2 * G] * self.h
        self.peak[rows] = np.maximum(self.peak[rows], x[..., 2 * S:].sum(axis=2).max(axis=1))
        counts = sums[:, :G]  # contacts summed over the substeps: > 0 is a touch
        body, tail = counts[:, BODY] > 0, counts[:, TAIL] > 0
        if body.any() or tail.any():
            end = (tick + 1) * CONTROL_DT
            for touched, first in ((body, self.body_touch), (tail, self.tail_touch)):
                sel = first[rows]
                first[rows] = np.where(touched & np.isnan(sel), end, sel)
        return body, tail

    def summary(self) -> ContactSummary:
        return ContactSummary(self.vertical, self.forward, self.peak, self.body_touch,
                              self.tail_touch)
