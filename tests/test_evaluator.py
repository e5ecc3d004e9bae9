"""The population evaluator: determinism, agreement with the single-body path, early stop."""

from __future__ import annotations

import numpy as np
import pytest

from controller.brain import BrainConfig
from controller.genome import N_GENES
from sim.evaluator import EpisodeSpec, PopulationEvaluator
from tests.conftest import built


@pytest.fixture(scope="module")
def genomes():
    return np.random.default_rng(0).uniform(-2, 2, (12, N_GENES))


def test_bit_identical_whatever_the_worker_count_and_position(genomes):
    b = built("tail")
    spec = EpisodeSpec(steps=240)
    with PopulationEvaluator(b, BrainConfig(), spec, workers=1) as one, \
            PopulationEvaluator(b, BrainConfig(), spec, workers=2) as two, \
            PopulationEvaluator(b, BrainConfig(), spec, workers=3) as three:
        f1 = one.evaluate(genomes).fitness
        np.testing.assert_array_equal(two.evaluate(genomes).fitness, f1)
        np.testing.assert_array_equal(three.evaluate(genomes).fitness, f1)
        flipped = three.evaluate(genomes[::-1]).fitness[::-1]
        np.testing.assert_array_equal(flipped, f1)
        alone = np.array([one.evaluate(g[None]).fitness[0] for g in genomes[:3]])
        np.testing.assert_array_equal(alone, f1[:3])


def test_matches_the_single_body_path(genomes):
    """Evaluator vs. SimWorld stepping with the controller called per tick (same physics
    but a continuously warm-started solver), over a 2 s stand-up: close, not identical."""
    from sim.body import SimWorld
    from sim.single_body import SingleBody

    b = built("tail")
    g = genomes[0]
    with PopulationEvaluator(b, BrainConfig(), EpisodeSpec(steps=120)) as ev:
        fast = ev.evaluate(g[None])
    world = SimWorld(b)
    single = SingleBody(world, g, BrainConfig())
    single.run(120)
    assert single.fitness.total[0] == pytest.approx(fast.fitness[0], rel=1e-3)
    assert world.torso_position()[0] == pytest.approx(fast.forward_distance_m[0], abs=0.02)


def test_result_fields_are_consistent(genomes):
    b = built("biped")
    with PopulationEvaluator(b, BrainConfig(), EpisodeSpec(steps=300), workers=2) as ev:
        r = ev.evaluate(genomes)
    total = sum(r.terms[k] for k in ("heading", "pitch", "roll", "penalty"))
    np.testing.assert_allclose(total, r.fitness)
    assert np.all((r.in_band_fraction >= 0) & (r.in_band_fraction <= 1))
    np.testing.assert_allclose(-r.terms["penalty"] / 100, 300 * (1 - r.in_band_fraction))
    assert np.all(r.min_eye_distance_m <= r.final_eye_distance_m + 1e-12)
    assert np.array_equal(r.fell, ~np.isnan(r.fell_time_s))
    assert r.physics_steps == 12 * 300 * b.morphology.physics_substeps


def test_early_stop_is_off_by_default_and_charges_the_lost_steps(genomes):
    b = built("tail")
    with PopulationEvaluator(b, BrainConfig(), EpisodeSpec(steps=400), workers=2) as full, \
            PopulationEvaluator(b, BrainConfig(), EpisodeSpec(steps=400, early_stop=True),
                                workers=2) as early:
        assert not EpisodeSpec().early_stop
        rf, re = full.evaluate(genomes), early.evaluate(genomes)
    assert re.physics_steps < rf.physics_steps and rf.fell.any()
    standing = ~rf.fell
    np.testing.assert_array_equal(re.fitness[standing], rf.fitness[standing])
    # A fallen individual loses its posture and heading terms after the fall and pays the
    # penalty for every missing step, so its E can only be lower or equal.
    assert np.all(re.fitness[rf.fell] <= rf.fitness[rf.fell] + 1e-9)


@pytest.mark.parametrize("how", ["signal", "two signals", "a lane fails"])
def test_an_interrupt_while_lanes_run_ends_every_lane_at_its_next_tick(genomes, monkeypatch,
                                                                       how):
    """SIGTERM (which `trex evolve` turns into KeyboardInterrupt) arriving while the main
    thread waits on two lanes, a second one while the lanes stop, or an error in one lane:
    evaluate raises once both lanes have ended, each before its next tick instead of
    finishing its episode, and the evaluator is usable again. Before, the lanes ran on
    and the pool's shutdown waited minutes for a generation's batch."""
    import signal
    import threading

    from sim import evaluator as module

    b = built("tail")
    ev = PopulationEvaluator(b, BrainConfig(), EpisodeSpec(steps=400), workers=2)
    lanes, step, run = ev._lanes, module._Lane._step, module._Lane.run
    ticks = {0: 0, 1: 0}
    ended = {0: threading.Event(), 1: threading.Event()}
    raised: dict[int, type] = {}
    blocked = {}
    handled = [threading.Event(), threading.Event()]
    main = threading.main_thread().ident

    def counted(lane, *args):
        i = lanes.index(lane)
        ticks[i] += 1
        if ticks[i] == 1:
            blocked[i] = signal.pthread_sigmask(signal.SIG_BLOCK, [])
        if i == 0 and ticks[0] == 5:  # lane 0 holds here until the word comes
            assert ev._cancel.wait(10.0)
            if how == "two signals":
                signal.pthread_kill(main, signal.SIGTERM)
                assert handled[1].wait(10.0)  # bounded: raised inside the lanes' wait
        if i == 1 and ticks[1] == 20:
            if how == "a lane fails":
                raise RuntimeError("lane 1 fails")
            signal.pthread_kill(main, signal.SIGTERM)
            assert ev._cancel.wait(10.0)  # bounded: the main thread's handler sets it
        return step(lane, *args)

    def watched(lane, *args):
        i = lanes.index(lane)
        try:
            return run(lane, *args)
        except BaseException as e:
            raised[i] = type(e)
            raise
        finally:
            ended[i].set()

    def interrupt(signum, frame):
        handled[handled[0].is_set()].set()  # the first call sets [0], a second [1]
        raise KeyboardInterrupt

    monkeypatch.setattr(module._Lane, "_step", counted)
    monkeypatch.setattr(module._Lane, "run", watched)
    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        with pytest.raises(RuntimeError if how == "a lane fails" else KeyboardInterrupt):
            ev.evaluate(genomes[:4])
        # Both lanes had ended before evaluate raised, each at the tick it was told.
        assert ended[0].is_set() and ended[1].is_set()
        assert raised == {0: module.LaneCancelled,
                          1: RuntimeError if how == "a lane fails" else module.LaneCancelled}
        assert ticks == {0: 5, 1: 20}
        assert handled[1].is_set() == (how == "two signals")
        assert ev._cancel.is_set() is False
        assert all({signal.SIGINT, signal.SIGTERM} <= m for m in blocked.values())
        monkeypatch.undo()
        again = ev.evaluate(genomes[:4]).fitness
    finally:
        signal.signal(signal.SIGTERM, previous)
        ev.close()
    with PopulationEvaluator(b, BrainConfig(), EpisodeSpec(steps=400), workers=1) as fresh:
        np.testing.assert_array_equal(again, fresh.evaluate(genomes[:4]).fitness)
