"""The sight filter (`brain.eye_distance_filter_s`; docs/controller.md, "A stronger yaw, and
filtered sight"): each eye's distance reading low-passed before the network and the
reflexes see it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.brain import BrainConfig, Controller
from controller.errors import ConfigError
from controller.genome import N_GENES
from controller.observation import EyeGeometry
from tests.fakes import JOINTS, LIMITS, STANCE, body_state

TAU = 0.1
ALPHA = 1.0 - math.exp(-(1 / 60) / TAU)


def _controller(tau: float, population: int = 1) -> Controller:
    g = np.random.default_rng(7).uniform(-2, 2, (population, N_GENES))
    return Controller(g, BrainConfig(eye_distance_filter_s=tau), JOINTS, LIMITS, STANCE)


def _seen(ctl: Controller, distances) -> np.ndarray:
    """Tick once on these eye distances (P, 2), the goal ahead; what the network got."""
    d = np.atleast_2d(np.asarray(distances, dtype=float))
    body = body_state(np.tile([[0.0, 0.5, 4.0], [0.0, -0.5, 4.0]], (len(d), 1, 1)),
                      [1.0, 0.0, 0.0])
    ctl.tick(body, np.tile(STANCE, (len(d), 1)), EyeGeometry(d, np.zeros_like(d)))
    return ctl.ann.inputs[:, :2].copy()


def test_the_first_reading_starts_the_filter_and_a_step_is_followed_exponentially():
    ctl, raw = _controller(TAU), _controller(0.0)
    np.testing.assert_array_equal(_seen(ctl, [[10.0, 11.0]]), [[10.0, 11.0]])  # no lag from 0
    for n in range(1, 40):
        got = _seen(ctl, [[12.0, 11.0]])
        np.testing.assert_allclose(got, [[12.0 - 2.0 * (1 - ALPHA) ** n, 11.0]], atol=1e-12)
        np.testing.assert_array_equal(_seen(raw, [[12.0, 11.0]]), [[12.0, 11.0]])


def test_a_lost_reading_passes_through_and_the_filter_holds_where_it_was():
    ctl = _controller(TAU)
    _seen(ctl, [[10.0, 10.0]])
    _seen(ctl, [[12.0, 12.0]])
    held = 10.0 + 2.0 * ALPHA
    lost = _seen(ctl, [[np.nan, 12.0]])
    assert lost[0, 0] == 0.0  # a NaN input reads as 0, as without the filter
    np.testing.assert_allclose(lost[0, 1], held + ALPHA * (12.0 - held), atol=1e-12)
    back = _seen(ctl, [[12.0, 12.0]])
    np.testing.assert_allclose(back[0, 0], held + ALPHA * (12.0 - held), atol=1e-12)


def test_frame_to_frame_jitter_is_cut_to_the_first_order_filters_share():
    rng = np.random.default_rng(11)
    ctl = _controller(TAU, population=4)
    seen = np.array([_seen(ctl, 10.0 + rng.normal(0.0, 1.0, (4, 2))) for _ in range(6000)])
    expected = math.sqrt(ALPHA / (2 - ALPHA))  # 0.29 of the raw s.d. at 0.1 s
    assert np.std(seen[600:]) == pytest.approx(expected, rel=0.05)
    assert np.mean(seen[600:]) == pytest.approx(10.0, abs=0.02)


def test_each_individual_is_filtered_alone():
    rng = np.random.default_rng(5)
    d = 10.0 + rng.normal(0.0, 1.0, (50, 3, 2))
    batch = _controller(TAU, population=3)
    singles = [_controller(TAU) for _ in range(3)]
    for k in range(50):
        together = _seen(batch, d[k])
        for i, one in enumerate(singles):
            np.testing.assert_allclose(_seen(one, d[k, i:i + 1]), together[i:i + 1], atol=1e-12)


def test_a_time_constant_out_of_range_is_refused():
    with pytest.raises(ConfigError, match="eye_distance_filter_s"):
        BrainConfig(eye_distance_filter_s=-0.1)
