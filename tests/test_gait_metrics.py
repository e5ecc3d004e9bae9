"""Gait figures from the contacts: consistent with Newton, and measuring what they say."""

from __future__ import annotations

import pytest

import trex
from trex.cli import main


@pytest.fixture(scope="module")
def tail():
    return trex.replay("results/tail/best.npz", steps=1200).to_dict()


def test_the_ground_carries_the_weight_and_impulses_balance(tail):
    g = tail["gait"]
    # Over 20 s from rest the ground's vertical impulse is the weight's, within 2 %.
    assert g["vertical_impulse_body_weight_s"] == pytest.approx(20.0, rel=0.02)
    shares = g["vertical_impulse_share"]
    assert sum(shares.values()) == pytest.approx(1.0, abs=1e-9)
    # Horizontal impulses of all parts sum to the body's forward momentum, which is small.
    net = sum(g["net_horizontal_impulse_n_s"].values())
    weight_impulse = 7700 * 9.81 * 20.0
    assert abs(net) < 0.01 * weight_impulse


def test_figures_are_in_their_ranges(tail):
    g = tail["gait"]
    for foot in ("left_foot", "right_foot"):
        assert 0 < g["duty_factor"][foot] < 1 and g["foot_slip_m"][foot] >= 0
    assert g["peak_ground_force_bw"] >= 1 and g["deepest_penetration_m"] >= 0
    assert g["mean_speed_m_s"] == pytest.approx(g["distance_m"] / 20.0)
    assert g["cadence_steps_s"] > 0 and g["mechanical_cost_of_transport"] > 0


def test_replay_prints_the_gait(capsys):
    assert main(["replay", "results/tail/best.npz", "--steps", "300"]) == 0
    out = capsys.readouterr().out
    assert "gait:" in out and "weight on feet" in out


def test_the_evaluator_reads_the_same_contacts_batched(tail):
    """The contact sensors the evaluator sums (no per-contact Python) agree with the
    replay's contact-by-contact re-simulation."""
    batched = tail["contacts"]["weight_share"]
    for part, share in tail["gait"]["vertical_impulse_share"].items():
        assert batched[part] == pytest.approx(share, abs=1e-4)
    forward = tail["contacts"]["forward_impulse_n_s"]
    for part, impulse in tail["gait"]["net_horizontal_impulse_n_s"].items():
        assert forward[part] == pytest.approx(impulse, rel=1e-3, abs=50.0)


def test_the_contact_fall_rule_sees_the_biped_on_its_snout():
    import numpy as np

    from sim.evaluator import EpisodeSpec, PopulationEvaluator
    from tests.conftest import built

    outcomes = {}
    for model in ("tail", "biped"):
        g = trex.read_genome(f"results/{model}/best.npz")
        for rule in ("height", "contact"):
            with PopulationEvaluator(built(model), g.brain,
                                     EpisodeSpec(steps=3000, fall_rule=rule)) as ev:
                r = ev.evaluate(g.vector[None])
            outcomes[model, rule] = (bool(r.fell[0]), float(r.fell_time_s[0]),
                                     float(r.fitness[0]))
    assert not outcomes["tail", "height"][0] and not outcomes["biped", "height"][0]
    # The tail-support model may rest on its tail; the biped's skull lands at 34.3 s.
    assert not outcomes["tail", "contact"][0]
    assert outcomes["biped", "contact"][0]
    assert outcomes["biped", "contact"][1] == pytest.approx(34.3, abs=0.05)
    # The rule changes the verdict, not E (eq. (5) stays the paper's without early stop).
    assert outcomes["biped", "contact"][2] == outcomes["biped", "height"][2]
    with pytest.raises(ValueError):
        EpisodeSpec(fall_rule="maybe")
    assert np.isfinite(outcomes["tail", "contact"][2])
