"""The ground's forces and the feet's motion, for a whole population, from sensordata alone.

The builder gives every body part a contact sensor against the ground (net force in world
axes and whether it touches; the feet also the force-weighted centroid of their contacts),
each sole a position/velocity/angular-velocity sensor, and one sensor for the deepest
contact (sim/builder.py). Per tick the evaluator hands this every physics substep's
sensordata of the lane; everything is gathered with numpy, no per-contact Python.

Definitions (the replay-side audit, sim/gait_metrics.py, uses the same ones contact by
contact):
- impulses are forces × timestep over all substeps (they add up to momentum change);
- a foot is *loaded* in a substep while its vertical force exceeds 5 % of body weight, and
  in a tick while the tick's mean force does; a *touchdown* is a loading after at least
  SWING_S off the ground (shorter gaps are bounces within one stance);
- slip is the horizontal speed of the foot's material at its load centroid
  (v_sole + ω × (centroid − sole)), integrated over the loaded substeps: a foot rolling
  onto its toes does not slip, a foot sliding does;
- positive work is Σ max(τ·q̇, 0) over the actuated joints and substeps;
- the peak ground force is the largest total vertical force in a substep from SETTLE_S
  on (before it the body lands from its start height).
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
FEET = ("contact_left_foot", "contact_right_foot")
SOLES = ("left_sole", "right_sole")
BODY, TAIL = GROUPS.index("head_neck_torso"), GROUPS.index("tail")
LOADED_BW = 0.05  # a foot carries weight when its vertical force exceeds 5 % of body weight
SWING_S = 0.1  # a touchdown ends at least this long off the ground (else it is a bounce)
# Every body starts 10 mm above the ground (sim/builder.py) and lands on it in its first
# 0.1 s: standing, 2.2 (tail), 2.6 (biped), 2.65 (anatomical) body weights in ticks 3–5,
# within 1.3 by 0.25 s (docs/model.md, "The start's drop"). That is the start, not a
# footfall, and it would put the anatomical model above issue 14's 2.5 whatever its gait.
# The peak ground force counts from SETTLE_S on; everything else from the first tick.
SETTLE_S = 0.25
SETTLE_TICKS = round(SETTLE_S / CONTROL_DT)
GRAVITY = 9.81


def body_weight_n(model) -> float:
    """The whole body's weight, N (world body's subtree mass × g)."""
    return float(model.body_subtreemass[0]) * GRAVITY


class ContactSummary(NamedTuple):
    """Per individual: arrays with the population axis first."""

    vertical_impulse_n_s: np.ndarray  # (P, len(GROUPS))
    forward_impulse_n_s: np.ndarray  # (P, len(GROUPS)); > 0 pushes towards +x
    peak_ground_force_n: np.ndarray  # (P,) the largest total vertical force, from SETTLE_S
    body_touch_time_s: np.ndarray  # (P,) head, neck or torso first on the ground; NaN never
    tail_touch_time_s: np.ndarray  # (P,)
    foot_slip_m: np.ndarray  # (P, 2) left, right: loaded material travel
    touchdowns: np.ndarray  # (P, 2) int
    loaded_ticks: np.ndarray  # (P, 2) int: ticks each foot carried weight
    deepest_penetration_m: np.ndarray  # (P,)
    positive_work_j: np.ndarray  # (P,) actuators' positive mechanical work
    # While walking: the ticks before arrival and the fall after which the torso had moved
    # over the last second (sim/gait.py, walking_window):
    walk_ticks: np.ndarray  # (P,) int
    loaded_walking_ticks: np.ndarray  # (P, 2) int: of those, each foot's loaded ones
    double_support_ticks: np.ndarray  # (P,) int: of those, both feet loaded
    feet_off_ticks: np.ndarray  # (P,) int: of those, neither foot loaded
    airborne_ticks: np.ndarray  # (P,) int: of those, nothing touching the ground at all
    walking_touchdowns: np.ndarray  # (P, 2) int: touchdowns in those ticks
    walking_travel_m: np.ndarray  # (P,) the torso's ground-plane path length in them
    walking_forward_impulse_n_s: np.ndarray  # (P, len(GROUPS)) along +x, in them

    @staticmethod
    def concatenate(parts: list[ContactSummary]) -> ContactSummary:
        return ContactSummary(*(np.concatenate([getattr(p, f) for p in parts])
                                for f in ContactSummary._fields))


def material_velocity(centroid: np.ndarray, sole_pos: np.ndarray, sole_vel: np.ndarray,
                      sole_omega: np.ndarray) -> np.ndarray:
    """The velocity of the foot's material at its load centroid, (..., 3): the sole's
    v + ω × (centroid − sole). Its horizontal part while loaded is slip."""
    return sole_vel + np.cross(sole_omega, centroid - sole_pos)


def _starts(layout: SensorLayout, names) -> np.ndarray:
    return np.array([layout.slices[n].start for n in names], dtype=int)


class ContactAccumulator:
    """Running contact figures of P individuals (`add` once per tick)."""

    def __init__(self, layout: SensorLayout, population: int, timestep: float,
                 weight_n: float | np.ndarray):
        names = [n for n in SENSOR_GROUP if n in layout.slices]
        starts = _starts(layout, names)
        self.n = len(names)
        # One gather per tick: each sensor's contact count, then fx, then fz.
        self.columns = np.concatenate([starts, starts + 1, starts + 3])
        self.group = np.zeros((len(names), len(GROUPS)))
        for i, n in enumerate(names):
            self.group[i, GROUPS.index(SENSOR_GROUP[n])] = 1.0
        self.h = timestep
        self.weight = np.broadcast_to(np.asarray(weight_n, dtype=float), (population,))
        # count, fx and fz blocks summed into their groups by one matrix product
        self.blocks = np.kron(np.eye(3), self.group)
        feet = _starts(layout, FEET)
        sole = {k: _starts(layout, [f"{s}_{k}" for s in SOLES]) for k in ("pos", "linvel",
                                                                           "angvel")}
        xyz = np.arange(3)
        # One more gather for the feet: fz (2), centroid (2 × 3), sole pos, vel, angvel.
        self.foot_columns = np.concatenate([
            feet + 3, (feet[:, None] + 4 + xyz).ravel(),
            *((sole[k][:, None] + xyz).ravel() for k in ("pos", "linvel", "angvel"))])
        self.mindist = layout.slices["ground_mindist"].start
        self.force, self.qvel = layout.slices["force"], layout.slices["qvel"]
        P = population
        self.vertical = np.zeros((P, len(GROUPS)))
        self.forward = np.zeros((P, len(GROUPS)))
        self.peak = np.zeros(P)
        self.body_touch = np.full(P, np.nan)
        self.tail_touch = np.full(P, np.nan)
        self.slip = np.zeros((P, 2))
        self.touchdowns = np.zeros((P, 2), dtype=np.int64)
        self.loaded_ticks = np.zeros((P, 2), dtype=np.int64)
        self.swing = max(1, round(SWING_S / CONTROL_DT))
        self.off_ticks = np.full((P, 2), self.swing, dtype=np.int64)  # start: after a swing
        self.deepest = np.zeros(P)
        self.work = np.zeros(P)
        self.walk_ticks = np.zeros(P, dtype=np.int64)
        self.loaded_walking = np.zeros((P, 2), dtype=np.int64)
        self.double_ticks = np.zeros(P, dtype=np.int64)
        self.feet_off_ticks = np.zeros(P, dtype=np.int64)
        self.airborne_ticks = np.zeros(P, dtype=np.int64)
        self.walking_touchdowns = np.zeros((P, 2), dtype=np.int64)
        self.walking_travel = np.zeros(P)
        self.walking_forward = np.zeros((P, len(GROUPS)))

    def add(self, substeps_sd: np.ndarray, rows: np.ndarray | slice, tick: int,
            walking: np.ndarray | None = None,
            moved_m: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One tick's substeps' sensordata (n, nsub, nsd) of `rows`; returns whether the
        head/neck/torso and the tail touched the ground during it, (n,) each. `walking`,
        (n,) bool: which rows count for the walk's figures this tick (None: all);
        `moved_m`, (n,): the torso's ground-plane travel in the tick (None: not known,
        and the travel while walking becomes NaN)."""
        S = self.n
        x = substeps_sd[..., self.columns]  # (n, nsub, 3S)
        sums = x.sum(axis=1) @ self.blocks  # (n, 3 × groups): counts, fx, fz
        G = len(GROUPS)
        self.vertical[rows] += sums[:, 2 * G:] * self.h
        forward = sums[:, G:2 * G] * self.h
        self.forward[rows] += forward
        if tick >= SETTLE_TICKS:
            self.peak[rows] = np.maximum(self.peak[rows],
                                         x[..., 2 * S:].sum(axis=2).max(axis=1))
        w = np.ones(len(x), dtype=bool) if walking is None else walking
        # np.where, not × w: a NaN in a tick that is not walking must not count.
        self.walking_forward[rows] += np.where(w[:, None], forward, 0.0)
        self.walking_travel[rows] += (np.nan if moved_m is None
                                      else np.where(w, moved_m, 0.0))
        self._feet(substeps_sd, rows, w)
        dist = substeps_sd[..., self.mindist + 1]  # 0 where nothing touches
        self.deepest[rows] = np.maximum(self.deepest[rows], -dist.min(axis=1))
        power = substeps_sd[..., self.force] * substeps_sd[..., self.qvel]
        self.work[rows] += np.maximum(power, 0.0).sum(axis=(1, 2)) * self.h
        counts = sums[:, :G]  # contacts summed over the substeps: > 0 is a touch
        self.airborne_ticks[rows] += (counts.sum(axis=1) == 0) & w
        body, tail = counts[:, BODY] > 0, counts[:, TAIL] > 0
        if body.any() or tail.any():
            end = (tick + 1) * CONTROL_DT
            for touched, first in ((body, self.body_touch), (tail, self.tail_touch)):
                sel = first[rows]
                first[rows] = np.where(touched & np.isnan(sel), end, sel)
        return body, tail

    def _feet(self, sd: np.ndarray, rows: np.ndarray | slice, w: np.ndarray) -> None:
        f = sd[..., self.foot_columns]  # (n, nsub, 2 + 4 × 6)
        fz = f[..., :2]
        centroid, pos, vel, omega = (f[..., 2 + 6 * i: 8 + 6 * i].reshape(*f.shape[:2], 2, 3)
                                     for i in range(4))
        v = material_velocity(centroid, pos, vel, omega)
        threshold = LOADED_BW * self.weight[rows]
        loaded = fz > threshold[:, None, None]
        self.slip[rows] += (np.hypot(v[..., 0], v[..., 1]) * loaded).sum(axis=1) * self.h
        tick_loaded = fz.mean(axis=1) > threshold[:, None]  # (n, 2)
        off = self.off_ticks[rows]
        down = tick_loaded & (off >= self.swing)
        self.touchdowns[rows] += down
        self.walking_touchdowns[rows] += down & w[:, None]
        self.loaded_ticks[rows] += tick_loaded
        self.off_ticks[rows] = np.where(tick_loaded, 0, off + 1)
        self.walk_ticks[rows] += w
        self.loaded_walking[rows] += tick_loaded & w[:, None]
        self.double_ticks[rows] += tick_loaded.all(axis=1) & w
        self.feet_off_ticks[rows] += ~tick_loaded.any(axis=1) & w

    def summary(self) -> ContactSummary:
        return ContactSummary(self.vertical, self.forward, self.peak, self.body_touch,
                              self.tail_touch, self.slip, self.touchdowns, self.loaded_ticks,
                              self.deepest, self.work, self.walk_ticks, self.loaded_walking,
                              self.double_ticks, self.feet_off_ticks, self.airborne_ticks,
                              self.walking_touchdowns, self.walking_travel,
                              self.walking_forward)
