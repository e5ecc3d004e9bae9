"""What evolution selects on: eq. (5), or eq. (5) with the gait held to its figures."""

from __future__ import annotations

import numpy as np
import pytest

from controller.brain import BrainConfig
from controller.genome import N_GENES
from sim.evaluator import EpisodeSpec, PopulationEvaluator
from sim.objective import SLIP_PER_DISTANCE, selection_score, shortfalls, step_checked
from tests.conftest import built


@pytest.fixture(scope="module")
def result():
    rng = np.random.default_rng(0)
    genomes = rng.uniform(-0.5, 0.5, size=(4, N_GENES))
    with PopulationEvaluator(built("tail"), BrainConfig(), EpisodeSpec(steps=120)) as ev:
        return ev.evaluate(genomes)


def test_paper_objective_is_eq5(result):
    np.testing.assert_array_equal(selection_score(result, "paper", (1, 1, 2), 120, 1.0, True),
                                  result.fitness)
    with pytest.raises(ValueError):
        selection_score(result, "speed", (1, 1, 2), 120, 1.0, True)


def _met(result):
    """The same episodes with every gait figure met."""
    g = result.gait
    n = len(result.fitness)
    share = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return result._replace(gait=g._replace(
        foot_slip_per_distance=np.full(n, 0.05), peak_ground_force_bw=np.full(n, 1.5),
        speed_until_arrival_m_s=np.full(n, 1.0), vertical_impulse_share=share,
        net_horizontal_impulse_n_s=np.zeros((n, 4)),
        duty_factor_walking=np.full((n, 2), 0.6), double_support_fraction=np.full(n, 0.2),
        feet_off_fraction=np.zeros(n)))


def test_a_gait_that_meets_every_figure_keeps_its_e(result):
    met = _met(result)
    assert all(np.all(v == 0) for v in shortfalls(met, 1.0, True).values())
    np.testing.assert_array_equal(selection_score(met, "gait", (1, 1, 2), 120, 1.0, True),
                                  met.fitness)


@pytest.mark.parametrize("field, value, name", [
    ("foot_slip_per_distance", SLIP_PER_DISTANCE + 0.5, "slip"),
    ("peak_ground_force_bw", 5.0, "peak"),
    ("speed_until_arrival_m_s", 0.4, "speed"),
])
def test_each_missed_figure_costs_in_units_of_the_posture_reward(result, field, value, name):
    met = _met(result)
    n = len(met.fitness)
    worse = met._replace(gait=met.gait._replace(**{field: np.full(n, value)}))
    cost = met.fitness - selection_score(worse, "gait", (1, 1, 2), 120, 1.0, True)
    k = (1 + 2) * 120
    expected = {"slip": 0.5, "peak": 0.5 * (5.0 - 2.5) / 2.5, "speed": 2.0 * 0.5}[name]
    np.testing.assert_allclose(cost, k * expected)


def test_an_early_stopped_fall_is_no_fast_walk(result):
    # 120 ticks = 2 s. A body that dived 0.8 m forward in 0.5 s and was stopped there
    # (early stop) walked, over the episode, at 0.4 m/s, not 1.6.
    met = _met(result)
    n = len(met.fitness)
    g = met.gait._replace(speed_until_arrival_m_s=np.full(n, 1.6),
                          seconds=np.array([0.5, 2.0, 0.5, 0.5]),
                          arrival_time_s=np.array([np.nan, np.nan, 0.4, np.nan]))
    dived = met._replace(gait=g, fell=np.array([True, True, True, False]))
    cost = met.fitness - selection_score(dived, "gait", (1, 1, 2), 120, 1.0, True)
    k = (1 + 2) * 120
    # only the first: the second fell at the end, the third arrived first, the fourth
    # did not fall
    np.testing.assert_allclose(cost, [k * 2.0 * 0.5, 0, 0, 0])


def test_walk_holds_the_gait_to_a_walks_duty_factor_and_a_foot_always_down(result):
    """A hop (feet loaded 45 % of the time, 10 % of it on neither) costs under `walk`, not
    under `gait`; a walk that meets every figure keeps its E under both; no walking at all
    (NaN) is the worst of both."""
    met = _met(result)
    n = len(met.fitness)
    k = (1 + 2) * 120
    np.testing.assert_array_equal(selection_score(met, "walk", (1, 1, 2), 120, 1.0, True),
                                  met.fitness)
    hop = met._replace(gait=met.gait._replace(
        duty_factor_walking=np.tile([0.45, 0.5], (n, 1)), feet_off_fraction=np.full(n, 0.1)))
    np.testing.assert_array_equal(selection_score(hop, "gait", (1, 1, 2), 120, 1.0, True),
                                  met.fitness)
    cost = met.fitness - selection_score(hop, "walk", (1, 1, 2), 120, 1.0, True)
    np.testing.assert_allclose(cost, k * ((0.55 - 0.45) / 0.55 + 0.1 / 0.1))
    assert "duty" not in shortfalls(hop, 1.0, True)
    still = met._replace(gait=met.gait._replace(
        duty_factor_walking=np.full((n, 2), np.nan), feet_off_fraction=np.full(n, np.nan)))
    worst = shortfalls(still, 1.0, True, walk=True)
    np.testing.assert_array_equal(worst["duty"], 1.0)
    np.testing.assert_array_equal(worst["feet_off"], 10.0)


def test_a_tail_that_pushes_or_carries_too_much_costs_only_the_tail_support_model(result):
    met = _met(result)
    n = len(met.fitness)
    share = np.tile([0.6, 0.4, 0.0, 0.0], (n, 1))
    push = np.tile([-1e4, 1e4, 0.0, 0.0], (n, 1))
    tail = met._replace(gait=met.gait._replace(vertical_impulse_share=share,
                                               net_horizontal_impulse_n_s=push))
    s = shortfalls(tail, 1.0, True)
    assert np.all(s["tail_share"] > 0) and np.all(s["tail_push"] > 0)
    assert "tail_share" not in shortfalls(tail, 1.0, False)


def test_the_step_check_keeps_the_lower_score_of_the_best_fifth():
    score = np.arange(10, dtype=float)  # the best two: rows 9 and 8
    genomes = np.arange(10, dtype=float)[:, None]
    asked = []

    def rescore(g):
        asked.append(g[:, 0].tolist())
        return np.array([5.0, 100.0]), 7

    out, steps = step_checked(score, genomes, rescore)
    assert asked == [[9.0, 8.0]] and steps == 7
    assert out[9] == 5.0 and out[8] == 8.0  # the lower of the two scores
    np.testing.assert_array_equal(out[:8], score[:8])


def test_a_runs_objective_weights_replace_the_default_ones(result):
    """objective_weights = {slip = 10}: missing the slip figure by its own 0.1 costs K."""
    met = _met(result)
    n = len(met.fitness)
    worse = met._replace(gait=met.gait._replace(
        foot_slip_per_distance=np.full(n, 2 * SLIP_PER_DISTANCE)))
    k = (1 + 2) * 120
    default = met.fitness - selection_score(worse, "gait", (1, 1, 2), 120, 1.0, True)
    heavier = met.fitness - selection_score(worse, "gait", (1, 1, 2), 120, 1.0, True,
                                            {"slip": 10.0})
    np.testing.assert_allclose(default, 0.1 * k)
    np.testing.assert_allclose(heavier, 1.0 * k)


@pytest.mark.parametrize("weights, objective, needle", [
    ({"slipp": 1.0}, "gait", "unknown shortfall 'slipp'"),
    ({"slip": -1.0}, "walk", "slip must be a number in [0, 1e6)"),
    ({"slip": "a lot"}, "gait", "slip must be a number"),
    ({"slip": 10.0}, "paper", "objective paper has none"),
])
def test_bad_objective_weights_are_refused_by_name(weights, objective, needle):
    from controller.errors import ConfigError
    from trex.run_config import config_from_dict

    with pytest.raises(ConfigError, match="objective_weights") as e:
        config_from_dict({"objective": objective, "objective_weights": weights}, "run.toml")
    assert needle in str(e.value)
