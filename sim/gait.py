"""What a biomechanist asks of a gait, per individual, from the evaluator's running sums.

Every figure is an array over the population, derived with numpy from the episode's
contact summary (sim/contacts.py, where the definitions are) and the torso's path; a
replay reports one individual's row (`GaitFigures.row`). Arrival is the first tick an eye
comes within ARRIVAL_M (× the model's scale) of the destination in the ground plane.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from controller.brain import CONTROL_DT
from sim.contacts import GROUPS, ContactSummary

ARRIVAL_M = 1.5
FEET = ("left_foot", "right_foot")
# The walk's figures count the ticks before arrival and before a fall in which the torso
# had moved, over the last WALKING_WINDOW_S, more than WALKING_M_S on average (full size;
# × √scale by Froude, the window too): standing, at the goal or short of it, the drop onto
# the feet at reset and a slide or tumble after a fall are not walking. Over a window, not
# within the tick: a surging gait stops dead within each step, and its hops go straight up
# (a per-tick test let those escape).
WALKING_M_S = 0.1
WALKING_WINDOW_S = 1.0


def walking_window(scale: float) -> tuple[int, float]:
    """(ticks in the window, the torso's ground-plane travel over it that is walking)."""
    ticks = max(1, round(WALKING_WINDOW_S * math.sqrt(scale) / CONTROL_DT))
    return ticks, WALKING_M_S * math.sqrt(scale) * ticks * CONTROL_DT


def _ratio(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a / b, NaN where b is 0 (a figure that has no meaning there, e.g. no stance)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    out = np.full(np.broadcast(a, b).shape, np.nan)
    np.divide(a, b, out=out, where=b != 0)
    return out


class GaitFigures(NamedTuple):
    """Per individual; (P,) unless noted, per foot (P, 2) left/right, per part (P, 4)."""

    seconds: np.ndarray
    distance_m: np.ndarray  # torso's start-to-end displacement in the ground plane
    mean_speed_m_s: np.ndarray
    arrival_time_s: np.ndarray  # NaN: never arrived
    speed_until_arrival_m_s: np.ndarray  # to the end when it never arrived
    cadence_steps_s: np.ndarray
    stride_length_m: np.ndarray  # (P, 2)
    duty_factor: np.ndarray  # (P, 2)
    foot_slip_m: np.ndarray  # (P, 2)
    foot_slip_per_stance_m: np.ndarray  # (P, 2)
    foot_slip_per_distance: np.ndarray
    vertical_impulse_share: np.ndarray  # (P, 4) feet, tail, head_neck_torso, legs
    net_horizontal_impulse_n_s: np.ndarray  # (P, 4) along +x: > 0 pushes forward
    peak_ground_force_bw: np.ndarray
    deepest_penetration_m: np.ndarray
    mechanical_cost_of_transport: np.ndarray
    # While walking (`walking_window`): each foot's duty factor, and the fractions of that
    # time on both feet, on neither (the tail or nothing carries the body) and with
    # nothing on the ground at all. A walk: duty > 0.5, always a foot down.
    duty_factor_walking: np.ndarray  # (P, 2)
    double_support_fraction: np.ndarray
    feet_off_fraction: np.ndarray
    airborne_fraction: np.ndarray
    # The walk as a biomechanist quotes it, over the same walking ticks: speed = the
    # torso's path length ÷ the walking time, cadence = all touchdowns ÷ that time, stride
    # = the path ÷ each foot's touchdowns. The whole episode's figures above also count the
    # standing, the shuffles at the goal and the drop at reset. And each part's net
    # horizontal impulse while walking: over the whole episode a tail's push while walking
    # can hide behind its brake while standing, and the other way round.
    walking_time_s: np.ndarray
    speed_walking_m_s: np.ndarray
    cadence_walking_steps_s: np.ndarray
    stride_length_walking_m: np.ndarray  # (P, 2)
    net_horizontal_impulse_walking_n_s: np.ndarray  # (P, 4)

    @staticmethod
    def of(c: ContactSummary, seconds: np.ndarray, distance_m: np.ndarray,
           arrival_time_s: np.ndarray, distance_until_arrival_m: np.ndarray,
           weight_n: float | np.ndarray) -> GaitFigures:
        until = np.where(np.isnan(arrival_time_s), seconds, arrival_time_s)
        steps = c.touchdowns.sum(axis=1)
        ticks = np.maximum(np.round(seconds / CONTROL_DT), 1)[:, None]
        total_vertical = c.vertical_impulse_n_s.sum(axis=1, keepdims=True)
        return GaitFigures(
            seconds=seconds, distance_m=distance_m,
            mean_speed_m_s=_ratio(distance_m, seconds),
            arrival_time_s=arrival_time_s,
            speed_until_arrival_m_s=_ratio(distance_until_arrival_m, until),
            cadence_steps_s=_ratio(steps, seconds),
            stride_length_m=_ratio(distance_m[:, None], c.touchdowns),
            duty_factor=c.loaded_ticks / ticks,
            foot_slip_m=c.foot_slip_m,
            foot_slip_per_stance_m=_ratio(c.foot_slip_m, c.touchdowns),
            foot_slip_per_distance=_ratio(c.foot_slip_m.sum(axis=1), distance_m),
            vertical_impulse_share=_ratio(c.vertical_impulse_n_s, total_vertical),
            net_horizontal_impulse_n_s=c.forward_impulse_n_s,
            peak_ground_force_bw=c.peak_ground_force_n / weight_n,
            deepest_penetration_m=c.deepest_penetration_m,
            mechanical_cost_of_transport=_ratio(c.positive_work_j, weight_n * distance_m),
            duty_factor_walking=_ratio(c.loaded_walking_ticks, c.walk_ticks[:, None]),
            double_support_fraction=_ratio(c.double_support_ticks, c.walk_ticks),
            feet_off_fraction=_ratio(c.feet_off_ticks, c.walk_ticks),
            airborne_fraction=_ratio(c.airborne_ticks, c.walk_ticks),
            walking_time_s=c.walk_ticks * CONTROL_DT,
            speed_walking_m_s=_ratio(c.walking_travel_m, c.walk_ticks * CONTROL_DT),
            cadence_walking_steps_s=_ratio(c.walking_touchdowns.sum(axis=1),
                                           c.walk_ticks * CONTROL_DT),
            stride_length_walking_m=_ratio(c.walking_travel_m[:, None],
                                           c.walking_touchdowns),
            net_horizontal_impulse_walking_n_s=np.where(
                c.walk_ticks[:, None] > 0, c.walking_forward_impulse_n_s, np.nan),
        )

    @staticmethod
    def concatenate(parts: list[GaitFigures]) -> GaitFigures:
        return GaitFigures(*(np.concatenate([getattr(p, f) for p in parts])
                             for f in GaitFigures._fields))

    def row(self, i: int) -> dict:
        """Individual i as JSON-ready data (NaN → None; per-foot and per-part as dicts)."""
        def num(v) -> float | None:
            v = float(v)
            return v if np.isfinite(v) else None

        out: dict = {}
        for name in self._fields:
            v = np.asarray(getattr(self, name))[i]
            if v.ndim == 0:
                out[name] = num(v)
            else:
                keys = FEET if v.shape[0] == 2 else GROUPS
                out[name] = {k: num(x) for k, x in zip(keys, v, strict=True)}
        return out
