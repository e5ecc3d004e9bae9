"""Evolution and evaluation over scenarios (issue 15): worlds in one batch, each its own."""

from __future__ import annotations

import numpy as np
import pytest

from sim.evaluator import EpisodeSpec, PopulationEvaluator
from sim.scenario import Scenario, World, build_worlds
from tests.conftest import built
from trex.genomes import read_genome
from trex.scenarios import ROBUST, draw, scenarios

STEPS = 150


@pytest.fixture(scope="module")
def biped():
    g = read_genome("results/paper/biped/best.npz")
    b = built("biped")
    with PopulationEvaluator(b, g.brain, EpisodeSpec(steps=STEPS, record=True),
                             workers=2) as ev:
        yield g, b, ev


def worlds(b, *chosen: Scenario) -> list[World]:
    return build_worlds(b.morphology, list(chosen), b.scale, "biped", STEPS)


@pytest.mark.parametrize("seed", [0, 3, 1_000_003])
def test_evaluation_and_evolution_never_draw_the_same_scenarios(seed):
    ev = draw("robust", 50, seed, "evaluate")
    assert ev == draw("robust", 50, seed, "evaluate")
    evo = [s for g in range(5) for seed2 in (0, 3, 1_000_003)
           for s in draw("robust", 10, seed2, "evolve", g)]
    assert not set(ev) & set(evo)
    assert draw("robust", 4, seed, "evolve", 0) != draw("robust", 4, seed, "evolve", 1)
    for s in ev:
        for key, (lo, hi) in ROBUST.items():
            assert lo <= getattr(s, key) <= hi, key


def test_a_file_cycles_through_its_scenarios_in_evolution(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("".join(f"[[scenario]]\nbearing_deg = {b}.0\n\n" for b in (0, 10, 20)))
    bearings = [[s.bearing_deg for s in scenarios(str(path), 2, 0, "evolve", g)]
                for g in range(3)]
    assert bearings == [[0, 10], [20, 0], [10, 20]]
    assert len(scenarios(str(path), 2, 0, "evaluate")) == 3  # evaluation runs them all


def test_the_nominal_world_is_the_evaluator_s_own_bit_for_bit(biped):
    g, b, ev = biped
    alone = ev.evaluate(g.vector[None])
    inside = ev.evaluate(g.vector[None], worlds(b, Scenario()))
    assert alone.fitness[0] == inside.fitness[0]
    assert alone.gait.foot_slip_m.tolist() == inside.gait.foot_slip_m.tolist()


def test_different_bodies_in_one_batch_run_as_they_would_alone(biped):
    g, b, ev = biped
    chosen = (Scenario(torso_mass_scale=1.2, ground_friction=0.6, seed=1),
              Scenario(bearing_deg=30.0, eye_angle_noise_deg=3.0, delay_ticks=2, seed=2),
              Scenario(actuator_scale=0.8, joint_friction=0.02, start_heading_deg=10.0,
                       push_time_s=1.0, push_speed_m_s=0.3, seed=3))
    together = ev.evaluate(np.repeat(g.vector[None], 2, axis=0), worlds(b, *chosen))
    assert together.fitness.shape == (6,)
    for k, s in enumerate(chosen):
        alone = ev.evaluate(g.vector[None], worlds(b, s))
        assert together.fitness[k] == together.fitness[3 + k] == alone.fitness[0]
    assert len(set(together.fitness[:3].tolist())) == 3


def test_a_heavier_body_is_weighed_as_such(biped):
    g, b, ev = biped
    w = worlds(b, Scenario(), Scenario(torso_mass_scale=1.2))
    m = b.morphology
    assert w[1].weight_n - w[0].weight_n == pytest.approx(0.2 * m.torso_mass * 9.81, rel=1e-3)
    r = ev.evaluate(g.vector[None], w)
    # the standing load is about one body weight in each world: impulse ÷ (weight × time)
    support = r.contacts.vertical_impulse_n_s.sum(axis=1) / (
        np.array([x.weight_n for x in w]) * STEPS / 60)
    assert support == pytest.approx([1.0, 1.0], abs=0.05)


def test_a_delay_holds_the_targets_back_by_its_ticks(biped):
    g, b, ev = biped
    ev.evaluate(g.vector[None], worlds(b, Scenario(), Scenario(delay_ticks=2)))
    applied = ev.last_recording.targets  # (T, 2, nu)
    np.testing.assert_array_equal(applied[:2, 1], np.tile(ev.stance, (2, 1)))
    np.testing.assert_array_equal(applied[2, 1], applied[0, 0])


def test_a_push_changes_the_body_s_speed_at_its_tick(biped):
    g, b, ev = biped
    push = Scenario(push_time_s=1.0, push_speed_m_s=0.5, push_direction_deg=90.0)
    ev.evaluate(g.vector[None], worlds(b, Scenario(), push))
    qv = ev._qvel.start
    s = ev.last_recording.states  # tick t + 1's state: after the push at tick t
    vy = s[:, :, qv + 1]
    t = 60
    assert abs(vy[t, 1] - vy[t, 0]) < 1e-9  # the same until the push
    assert vy[t + 1, 1] - vy[t + 1, 0] == pytest.approx(0.5, abs=0.15)


def test_noise_reaches_the_controller_not_the_score(biped):
    g, b, ev = biped
    noisy = Scenario(eye_distance_noise=0.3, eye_angle_noise_deg=20.0, joint_noise_deg=5.0,
                     attitude_noise_deg=10.0, seed=4)
    # A brain that ignores its senses (all weights 0) scores the same with and without
    # noise, bit for bit: eq. (5) and the fall rule read the truth.
    deaf = ev.evaluate(np.zeros((1, g.vector.size)), worlds(b, Scenario(), noisy))
    assert deaf.fitness[0] == deaf.fitness[1]
    noisy = Scenario(eye_distance_noise=0.05, joint_noise_deg=0.5, seed=4)
    w = worlds(b, Scenario(), noisy, noisy)
    r = ev.evaluate(g.vector[None], w)
    assert r.fitness[1] == r.fitness[2] != r.fitness[0]  # one seed, one realisation
    other = ev.evaluate(g.vector[None], worlds(b, Scenario(eye_distance_noise=0.05,
                                                           joint_noise_deg=0.5, seed=5)))
    assert other.fitness[0] != r.fitness[1]


def test_a_push_on_the_rig_is_scaled_by_froude():
    rig = built("rig")
    w = World.of(rig, Scenario(push_time_s=1.0, push_speed_m_s=0.5, push_direction_deg=90.0),
                 STEPS)
    np.testing.assert_allclose(w.push_velocity, [0.0, 0.5 * np.sqrt(rig.scale)], atol=1e-12)
    assert w.push_tick == 60


def test_early_stopped_rows_in_a_batch_of_worlds_run_as_they_would_alone():
    g = read_genome("results/paper/biped/best.npz")
    b = built("biped")
    weak = Scenario(push_time_s=0.5, push_speed_m_s=5.0, push_direction_deg=90.0)  # falls
    chosen = worlds(b, Scenario(), weak, Scenario(bearing_deg=20.0, delay_ticks=1))
    spec = EpisodeSpec(steps=STEPS, early_stop=True)
    with PopulationEvaluator(b, g.brain, spec, workers=1) as ev:
        together = ev.evaluate(g.vector[None], chosen)
        alone = [ev.evaluate(g.vector[None], [w]).fitness[0] for w in chosen]
    assert together.fell.tolist() == [False, True, False]
    assert together.fitness.tolist() == alone


def test_a_start_heading_turns_the_body_about_the_vertical():
    b = built("biped")
    w = World.of(b, Scenario(start_heading_deg=30.0), STEPS)
    from sim.readout import SensorLayout

    layout = SensorLayout.of(b.model, b.joint_names, b.destination)
    d = w.sensor0[layout.slices["eyes_dir"]].reshape(2, 3).mean(axis=0)
    assert np.degrees(np.arctan2(d[1], d[0])) == pytest.approx(30.0, abs=0.5)


def test_evolution_over_scenarios_resumes_to_the_same_run(tmp_path):
    import trex
    from trex.run_folder import RunFolder

    cfg = {"model": "biped", "population": 6, "steps": 60, "workers": 2, "seed": 5,
           "scenarios": "robust", "scenarios_per_genome": 2, "step_check": True,
           "init_genome": "results/paper/biped/best.npz"}
    trex.evolve({**cfg, "generations": 3}, out=tmp_path / "a")
    trex.evolve({**cfg, "generations": 1}, out=tmp_path / "b")
    trex.evolve({**cfg, "generations": 3}, out=tmp_path / "b", resume=True)

    def history(p):
        return [{k: v for k, v in h.items() if k != "wall_s"}
                for h in RunFolder(p).read_checkpoint(6, "rex").history]

    assert history(tmp_path / "a") == history(tmp_path / "b")
    from controller import genome as genome_io

    h = history(tmp_path / "a")
    _, meta = genome_io.load(tmp_path / "a" / "best.npz")
    assert meta.fitness == h[-1]["best"]  # the latest generation's best, not the luckiest
    assert h[0]["physics_steps"] > 0
    # elites are scored again on each generation's scenarios: 6 evaluations a generation
    assert [r["evaluations"] for r in h] == [6, 12, 18]


def test_the_steering_reflex_takes_the_robust_tail_gait_to_goals_off_its_axis():
    """In the real physics: the committed robust tail genome (evolved without the reflex)
    misses goals 30° to either side; with the steering reflex it reaches both."""
    import dataclasses

    from sim.builder import build_spec
    from sim.variants import morphology
    from trex.evaluating import ARRIVAL_M, episodes_on

    g = read_genome("results/robust/tail/best.npz")
    tail = build_spec(morphology("tail"), scale=1.0, name="tail")
    goals = [Scenario(bearing_deg=b, distance_m=15.0, seed=i) for i, b in enumerate((30, -30))]
    steering = dataclasses.replace(g.brain, steer_gain=-4.0, steer_max=1.3)
    _, off = episodes_on(tail, g.vector, g.brain, g.steps, goals)
    _, on = episodes_on(tail, g.vector, steering, g.steps, goals)
    assert all(r["final_eye_distance_m"] > 3 * ARRIVAL_M for r in off)
    assert all(r["final_eye_distance_m"] <= ARRIVAL_M and not r["fell"] for r in on)


def test_including_the_paper_scenario_puts_it_first_beside_the_drawn_ones():
    from controller.errors import ConfigError
    from trex.evolution import config_from_dict, generation_scenarios
    from trex.scenarios import draw

    cfg = config_from_dict({"scenarios": "goals", "scenarios_per_genome": 4, "seed": 3,
                            "scenarios_include_paper": True})
    for g in (0, 1):
        got = generation_scenarios(cfg, g)
        assert got[0] == Scenario() and len(got) == 4
        assert got[1:] == draw("goals", 3, 3, "evolve", g)
    assert generation_scenarios(cfg, 0)[1:] != generation_scenarios(cfg, 1)[1:]
    for bad in ({"scenarios": "goals", "scenarios_per_genome": 1},
                {"scenarios": "paper", "scenarios_per_genome": 3}):
        with pytest.raises(ConfigError, match="scenarios_include_paper"):
            config_from_dict({**bad, "scenarios_include_paper": True})


def test_figures_on_paper_holds_only_the_paper_scenario_to_the_gait_figures():
    from controller.brain import BrainConfig
    from controller.errors import ConfigError
    from controller.genome import N_GENES
    from sim.objective import scores, selection_score
    from trex.evolution import config_from_dict

    b = built("tail")
    genomes = np.random.default_rng(5).uniform(-2, 2, (3, N_GENES))
    chosen = [draw("goals", 1, 0, "evolve", 0)[0], Scenario(),
              draw("goals", 1, 1, "evolve", 0)[0]]
    worlds = build_worlds(b.morphology, chosen, 1.0, "tail", 60)
    with PopulationEvaluator(b, BrainConfig(), EpisodeSpec(steps=60)) as ev:
        r = ev.evaluate(genomes, worlds)
        every, _ = scores(ev, genomes, "walk", worlds)
        paper, _ = scores(ev, genomes, "walk", worlds, figures_on="paper")
    m = b.morphology
    args = (r, "walk", m.fitness_weights, 60, 1.0, m.tail_may_touch)
    walk = selection_score(*args).reshape(3, 3)
    unheld = selection_score(*args, {"slip": 0, "peak": 0, "speed": 0}).reshape(3, 3)
    # one-second episodes miss figures, and (no walking time) every one a walk's duty
    assert (walk <= unheld).all() and (walk < unheld).sum() >= 6
    assert (unheld < r.fitness.reshape(3, 3)).all()
    np.testing.assert_allclose(every, walk.mean(axis=1))
    np.testing.assert_allclose(paper, (unheld[:, 0] + walk[:, 1] + unheld[:, 2]) / 3)
    # a run's evaluation passes it on (the local backend; the Ray one is held to the local)
    from trex.evolution import generation_scenarios, make_evaluation

    run = {"model": "tail", "steps": 60, "population": 4, "workers": 1, "objective": "walk",
           "scenarios": "goals", "scenarios_per_genome": 3, "scenarios_include_paper": True}
    for figures_on, want in (("every", "every"), ("paper", "paper")):
        cfg = config_from_dict({**run, "figures_on": figures_on})
        evaluate, close = make_evaluation(cfg)
        try:
            got, _ = evaluate(genomes, 2)
        finally:
            close()
        worlds = build_worlds(b.morphology, generation_scenarios(cfg, 2), 1.0, "tail", 60)
        with PopulationEvaluator(b, cfg.brain_config(), EpisodeSpec(steps=60)) as ev:
            np.testing.assert_array_equal(got, scores(ev, genomes, "walk", worlds,
                                                      figures_on=want)[0])
    with pytest.raises(ConfigError, match="figures_on"):
        config_from_dict({"scenarios": "goals", "scenarios_per_genome": 3, "objective": "walk",
                          "figures_on": "paper"})  # without the paper scenario among them
    with pytest.raises(ConfigError, match="figures_on"):
        config_from_dict({**run, "objective": "paper", "figures_on": "paper"})
    with pytest.raises(ConfigError, match="figures_on must be one of"):
        config_from_dict({"figures_on": "some"})
