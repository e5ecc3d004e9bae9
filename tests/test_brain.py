"""ANN, genome, controller and eq. (5): hand-checked values, batching, properties."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from controller import ann, genome
from controller.brain import BrainConfig, Controller
from controller.errors import ConfigError, GenomeError
from controller.fitness import FitnessAccumulator, FitnessSpec, step_terms
from controller.observation import InputScale, ann_inputs, eye_geometry
from tests.fakes import JOINTS, LIMITS, STANCE, body_state, random_body

TAIL = FitnessSpec((1.0, 1.0, 2.0), (4.5, 5.0))


def test_sigmoid_is_eq4():
    for x, T in ((0.0, 1.0), (2.0, 1.0), (-3.0, 0.5), (40.0, 2.0)):
        assert ann.sigmoid(x, T) == pytest.approx(1 / (1 + math.exp(-x / T)))


def test_folded_forward_equals_literal_forward():
    rng = np.random.default_rng(0)
    g = rng.uniform(-4, 4, (5, genome.N_GENES))
    x = rng.normal(size=(5, 6))
    for T in (0.5, 1.0, 3.0):
        folded = ann.FoldedAnn(genome.decode(g), T)
        folded.inputs[:, :6] = x
        np.testing.assert_allclose(0.5 + 0.5 * folded.forward_tanh(),
                                   ann.forward(genome.decode(g), x, T), atol=1e-12)


def test_genome_layout_round_trip():
    rng = np.random.default_rng(2)
    g = rng.uniform(-4, 4, (3, genome.N_GENES))
    w = genome.decode(g)
    assert w.w1.shape == (3, 7, 7) and w.w2.shape == (3, 8, 4)
    assert w.w1[1, 0, 0] == g[1, 0] and w.w1[1, 0, 1] == g[1, 1]  # row-major, input first
    assert w.w1[1, 6, 0] == g[1, 42]  # first hidden bias
    assert w.w2[1, 7, 3] == g[1, 80]  # last output bias
    np.testing.assert_array_equal(genome.encode(w), g)
    assert genome.N_GENES == 6 * 7 + 7 + 7 * 4 + 4


def test_genome_file_round_trip_and_refusals(tmp_path):
    g = np.linspace(-1, 1, genome.N_GENES)
    meta = genome.GenomeMeta(model="tail", joint_names=list(JOINTS), fitness=12.5, seed=3)
    path = tmp_path / "g.npz"
    genome.save(path, g, meta)
    loaded, m = genome.load(path, model="tail", joint_names=JOINTS)
    np.testing.assert_array_equal(loaded, g)
    assert m.seed == 3 and m.fitness == 12.5
    with pytest.raises(GenomeError, match="evolved for model 'tail', not 'biped'"):
        genome.load(path, model="biped")
    with pytest.raises(GenomeError, match="drives joints"):
        genome.load(path, joint_names=("a", "b"))
    short = tmp_path / "short.npz"
    np.savez(short, genome=g[:50], meta=np.array('{"model": "tail", "joint_names": []}'))
    with pytest.raises(GenomeError, match="expected 81 genes"):
        genome.load(short)
    bad = g.copy()
    bad[7] = np.nan
    nan_file = tmp_path / "nan.npz"
    np.savez(nan_file, genome=bad, meta=np.array('{"model": "tail", "joint_names": []}'))
    with pytest.raises(GenomeError, match="gene 7 is not finite"):
        genome.load(nan_file)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(GenomeError, match="not a trex-gait genome"):
        genome.load(junk)
    obj = tmp_path / "pickled.npz"
    np.savez(obj, genome=np.array([object()], dtype=object), meta=np.array("{}"))
    with pytest.raises(GenomeError):
        genome.load(obj)  # object arrays need pickle: refused


def test_eye_geometry_hand_computed():
    # Eye 3 m up at the origin looking along +x; goal 4 m ahead: D = 5, θ = 0.
    s = body_state([[0, 1, 3], [0, -1, 3]], [[1, 0, 0], [1, 0, 0]], destination=(4, 1, 0))
    g = eye_geometry(s)
    assert g.distance[0] == pytest.approx(5.0)
    assert g.angle[0] == pytest.approx(0.0)
    assert g.angle[1] == pytest.approx(math.atan2(2, 4))  # goal to the left of the right eye
    assert g.distance[1] == pytest.approx(math.sqrt(16 + 4 + 9))


def test_eq5_terms_hand_computed():
    s = body_state([[0, 0, 3], [0, 0, 3]], [[1, 0, 0], [0, 1, 0]], destination=(4, 0, 0),
                   pitch=0.3, roll=-0.2, height=4.7)
    t = step_terms(TAIL, eye_geometry(s), s)
    # θ1 = 0, θ2 = −90°: α (1/5 + 0/5) = 0.2; β cos 0.3; γ cos −0.2; no penalty.
    np.testing.assert_allclose(t, [0.2, math.cos(0.3), 2 * math.cos(0.2), 0.0], atol=1e-12)


@pytest.mark.parametrize("height, penalty", [(4.49, -100.0), (4.5, 0.0), (5.0, 0.0),
                                             (5.01, -100.0), (float("nan"), -100.0)])
def test_penalty_exactly_100_outside_band(height, penalty):
    s = body_state([[0, 0, 3], [0, 0, 3]], [[1, 0, 0], [1, 0, 0]], height=height)
    assert step_terms(TAIL, eye_geometry(s), s)[3] == penalty


def test_accumulator_sums_terms_per_step():
    acc = FitnessAccumulator(TAIL, 2)
    s = body_state(np.zeros((2, 2, 3)) + [0, 0, 3], [[1, 0, 0], [1, 0, 0]],
                   destination=(4, 0, 0), height=np.array([4.7, 1.0]))
    for _ in range(10):
        acc.add(eye_geometry(s), s)
    # Per step: heading 2 × 1/5, pitch 1, roll 2, and −100 for the second individual.
    np.testing.assert_allclose(acc.total, [10 * 3.4, 10 * (3.4 - 100)])
    assert acc.terms()["penalty"][1] == -1000 and list(acc.in_band_steps) == [10, 0]


def _controller(g, config=None):
    return Controller(g, config or BrainConfig(), JOINTS, LIMITS, STANCE)


def test_batched_and_single_agree():
    rng = np.random.default_rng(5)
    P = 6
    g = rng.uniform(-4, 4, (P, genome.N_GENES))
    config = BrainConfig(outputs=("u_left", "rate_scale", "fatigue", "output_gain"),
                         feedback_gain=0.3, pitch_gain=0.2, pitch_rate_gain=-0.1)
    batch = _controller(g, config)
    singles = [_controller(g[i], config) for i in range(P)]
    for _ in range(200):
        body = random_body(rng, P)
        q = STANCE + rng.normal(0, 0.2, (P, 6))
        out = batch.tick(body, q)
        for i, c in enumerate(singles):
            one = body_state(body.eye_pos[i], body.eye_dir[i], body.destination[i],
                             body.pitch[i], body.roll[i], body.torso_height[i])
            np.testing.assert_allclose(c.tick(one, q[i]), out[i:i + 1], rtol=0, atol=1e-12)


def test_ramp_starts_from_present_pose_without_jolt():
    rng = np.random.default_rng(8)
    c = _controller(rng.uniform(-4, 4, genome.N_GENES))
    start = STANCE + 0.3
    c.reset(start)
    body = body_state([[0, 0.3, 4], [0, -0.3, 4]], [[1, 0, 0], [1, 0, 0]])
    first = c.tick(body, start)
    assert np.max(np.abs(first - start)) < 0.005  # smoothstep: ~0 motion on tick one
    prev, steps = first, []
    for _ in range(300):
        nxt = c.tick(body, start)
        steps.append(np.max(np.abs(nxt - prev)))
        prev = nxt
    # During the 1 s ramp no tick moves much more than the settled gait's own fastest
    # tick (the blend adds its own slope to the gait's); a jolt would be ~0.3 rad at once.
    assert max(steps[:59]) <= 1.25 * max(steps[120:])


def test_tick_to_runs_skipped_periods_so_the_gait_keeps_the_wall_clock():
    rng = np.random.default_rng(9)
    g = rng.uniform(-4, 4, genome.N_GENES)
    body = body_state([[0, 0.3, 4], [0, -0.3, 4]], [[1, 0, 0], [1, 0, 0]])
    every, skipping = _controller(g), _controller(g)
    for k in range(120):
        expected = every.tick(body, STANCE)
        if k % 7 != 3:  # the loop overran into periods 3, 10, 17, …: skipped, never sent
            np.testing.assert_array_equal(skipping.tick_to(k, body, STANCE), expected)
    assert skipping.ticks == every.ticks == 120 and skipping.time == every.time


def test_default_controller_oscillates_legs_in_antiphase():
    c = _controller(np.zeros(genome.N_GENES))
    body = body_state([[0, 0.3, 4], [0, -0.3, 4]], [[1, 0, 0], [1, 0, 0]])
    hips = np.array([c.tick(body, STANCE)[0, [0, 3]] for _ in range(900)])[300:]
    assert np.ptp(hips[:, 0]) > 0.2
    assert np.corrcoef(hips[:, 0], hips[:, 1])[0, 1] < -0.8


def test_config_refuses_bad_parameter_choices():
    with pytest.raises(ConfigError, match="choose from"):
        BrainConfig(outputs=("u_left", "u_right", "rate_scale", "banana"))
    with pytest.raises(ConfigError, match="4 distinct"):
        BrainConfig(outputs=("u_left", "u_left", "rate_scale", "hip_offset"))
    with pytest.raises(ConfigError, match="oscillate"):
        BrainConfig(a=1.2)


def test_ann_inputs_are_normalised():
    s = body_state([[0, 0.3, 0], [0, -0.3, 0]], [[1, 0, 0], [1, 0, 0]])
    x = ann_inputs(eye_geometry(s)._replace(), np.array([[np.pi / 2, -np.pi / 4]]))
    assert x.shape == (1, 6)
    assert x[0, 0] == pytest.approx(math.hypot(15, 0.3) / 15)
    assert x[0, 4] == pytest.approx(1.0) and x[0, 5] == pytest.approx(-0.5)
    assert InputScale(distance_m=0.75).vector()[0] == pytest.approx(1 / 0.75)


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=150, deadline=None)
@given(
    g=arrays(np.float64, genome.N_GENES, elements=st.floats(-4, 4)),
    eyes=arrays(np.float64, (2, 3), elements=finite_or_not),
    dirs=arrays(np.float64, (2, 3), elements=finite_or_not),
    q=arrays(np.float64, 6, elements=finite_or_not),
    scalars=arrays(np.float64, 3, elements=finite_or_not),
    ticks=st.integers(1, 90),
)
def test_targets_always_finite_and_inside_limits(g, eyes, dirs, q, scalars, ticks):
    c = _controller(g, BrainConfig(outputs=("u_left", "u_right", "rate_scale", "fatigue"),
                                   feedback_gain=0.5, steer_gain=-10.0, steer_max=2.0))
    c.reset(q)
    body = body_state(eyes, dirs, pitch=scalars[0], roll=scalars[1], height=scalars[2])
    with np.errstate(all="ignore"):  # NaN/inf inputs may warn; the outputs must not care
        for _ in range(ticks):
            t = c.tick(body, q)
    assert np.all(np.isfinite(t))
    assert np.all(t >= LIMITS.lower) and np.all(t <= LIMITS.upper)


def test_the_arrival_reflex_stills_the_legs_at_the_goal_and_nowhere_else():
    g = np.random.default_rng(10).uniform(-4, 4, genome.N_GENES)
    off, on = _controller(g), _controller(g, BrainConfig(stop_radius_m=1.0, stop_ramp_m=1.0))
    far = body_state([[0, 0.3, 4], [0, -0.3, 4]], [[1, 0, 0], [1, 0, 0]])
    for _ in range(240):  # 15 m away: bit for bit the paper's brain
        np.testing.assert_array_equal(on.tick(far, STANCE), off.tick(far, STANCE))
    # eyes 0.8 m (ground distance) from the goal, 4 m up: inside the radius
    at = body_state([[14.2, 0.3, 4], [14.2, -0.3, 4]], [[1, 0, 0], [1, 0, 0]])
    still = np.array([on.tick(at, STANCE) for _ in range(240)])[-60:]
    moving = np.array([off.tick(at, STANCE) for _ in range(240)])[-60:]
    assert np.ptp(still, axis=0).max() < 1e-3 < np.ptp(moving, axis=0).max()
    # the legs come to rest at the stance (plus the ANN's hip offset), not anywhere
    offset = on.parameter("hip_offset")[0]
    np.testing.assert_allclose(still[-1, 0, [1, 4]], STANCE[[1, 4]], atol=1e-3)
    np.testing.assert_allclose(still[-1, 0, [0, 3]], STANCE[[0, 3]] + offset, atol=1e-3)
    with pytest.raises(ConfigError, match="stop_ramp_m"):
        BrainConfig(stop_ramp_m=0.0)


def _stopping_pair(base=None, **extra):
    """The arrival reflex at 1 m + 1 m (and `base`), plain and with `extra`, on one random
    genome."""
    g = np.random.default_rng(10).uniform(-4, 4, genome.N_GENES)
    cfg = dict(stop_radius_m=1.0, stop_ramp_m=1.0, **(base or {}))
    return _controller(g, BrainConfig(**cfg)), _controller(g, BrainConfig(**cfg, **extra))


def _eyes_before_goal(ground_m: float, up_m: float = 5.0):
    """Both eyes this far (ground distance) before the goal at (15, 0, 0), up_m up."""
    x = 15.0 - ground_m
    return body_state([[x, 0.3, up_m], [x, -0.3, up_m]], [[1, 0, 0], [1, 0, 0]])


def test_the_held_stop_stays_stopped_until_the_body_is_well_away():
    free, held = _stopping_pair(stop_hold_m=2.0)

    def at(ground_m: float):
        return _eyes_before_goal(ground_m, up_m=4.0)

    def swing(c, body, ticks=240):
        return np.ptp(np.array([c.tick(body, STANCE) for _ in range(ticks)])[-60:],
                      axis=0).max()

    far = at(14.0)
    for _ in range(120):  # before the goal is reached: the same brain, bit for bit
        np.testing.assert_array_equal(held.tick(far, STANCE), free.tick(far, STANCE))
    assert swing(held, at(0.8)) < 1e-3 and swing(free, at(0.8)) < 1e-3  # both stop
    # swayed back into the ramp (1.5 m): the free stop walks again, the held one not
    assert swing(held, at(1.5)) < 1e-3 < swing(free, at(1.5))
    assert swing(held, at(3.5)) < 1e-3  # still within 2 m of the ramp's outer edge
    assert swing(held, at(4.5)) > 1e-3  # pushed well away: it walks again
    with pytest.raises(ConfigError, match="stop_radius_m"):
        BrainConfig(stop_hold_m=2.0)


@pytest.mark.parametrize("lost", [np.nan, np.inf, -np.inf])
def test_a_held_stop_stays_held_while_both_eyes_are_lost(lost):
    _, held = _stopping_pair(stop_hold_m=2.0)
    at = _eyes_before_goal(0.8)
    for _ in range(240):
        held.tick(at, STANCE)
    assert held.arrival_gate[0] == 0.0
    g = eye_geometry(at)
    blind = g._replace(distance=np.full(2, lost))
    with np.errstate(invalid="ignore"):
        for _ in range(240):
            held.tick(at, STANCE, blind)
    assert held.arrival_gate[0] == 0.0
    assert np.abs(held.cpg.state[0, :4]).max() < 1e-3  # the legs did not restart


def _gate_pair(**base):
    """The stopping pair with the gate reading the sight as it is, and through a 0.5 s
    filter."""
    return _stopping_pair(base, stop_filter_s=0.5)


def _noisy(body, rng, relative=0.03):
    """The eyes' reading with range noise, each eye and tick apart (robust draws ≤ 5 %)."""
    g = eye_geometry(body)
    return g._replace(distance=g.distance * (1 + relative * rng.standard_normal(2)))


def test_the_gate_filter_keeps_range_noise_from_latching_a_stop_short_of_the_goal():
    raw, steady = _gate_pair(stop_hold_m=2.0)
    rng = np.random.default_rng(3)

    def drive(c, body, noisy, ticks=240):  # the oscillator's activity at the end
        for _ in range(ticks):
            c.tick(body, STANCE, _noisy(body, rng) if noisy else None)
        return np.abs(c.cpg.state[0, :4]).max()  # x of the one individual

    far = _eyes_before_goal(14.0)
    for _ in range(120):  # far from the goal: the same brain, bit for bit
        np.testing.assert_array_equal(steady.tick(far, STANCE), raw.tick(far, STANCE))
    # 2.2 m out, inside the ramp: a noisy tick reads ≤ 1 m and latches the raw gate
    near = _eyes_before_goal(2.2)
    assert drive(raw, near, noisy=True) < 1e-3 < drive(steady, near, noisy=True)
    assert drive(steady, _eyes_before_goal(0.8), noisy=False) < 1e-3  # at the goal, it stops
    with pytest.raises(ConfigError, match="stop_radius_m"):
        BrainConfig(stop_filter_s=0.5)


def test_the_gate_filter_averages_the_squared_distance_without_bias():
    # 1.5 m out the gate should read 0.5. The root of a noisy square, or a clip at 0, would
    # pull it low (≈ 0.35 at 3 % noise); the filtered square does not.
    raw, steady = _gate_pair()
    rng = np.random.default_rng(4)
    body = _eyes_before_goal(1.5)
    gates = []
    for _ in range(1200):
        g = _noisy(body, rng)
        raw.tick(body, STANCE, g)
        steady.tick(body, STANCE, g)
        gates.append((raw.arrival_gate[0], steady.arrival_gate[0]))
    gates = np.array(gates[300:])
    assert abs(gates[:, 1].mean() - 0.5) < 0.05
    assert gates[:, 1].std() < 0.5 * gates[:, 0].std()  # and it is steadier


def test_the_gate_filter_forgets_a_lost_eye_and_the_last_episode():
    _, steady = _gate_pair()
    near, far = _eyes_before_goal(0.8), _eyes_before_goal(2.2)
    for _ in range(240):
        steady.tick(near, STANCE)
    assert steady.arrival_gate[0] == 0.0
    # the left eye goes blind, the body is pushed back: the right eye alone judges it
    g = eye_geometry(far)
    blind_left = g._replace(distance=np.array([np.nan, g.distance[1]]))
    for _ in range(600):
        steady.tick(far, STANCE, blind_left)
    assert steady.arrival_gate[0] == pytest.approx(1.0)
    steady.reset(STANCE)  # a new episode starts from its own first reading
    for _ in range(240):
        steady.tick(near, STANCE)
    steady.reset(STANCE)
    steady.tick(far, STANCE)
    assert steady.arrival_gate[0] == pytest.approx(1.0)


def test_standing_balance_leans_the_ankles_only_as_the_legs_stop():
    plain, lean = _stopping_pair(stand_pitch_gain=-0.5)
    pitch = 0.1  # nose down, rad
    far = body_state([[0, 0.3, 4], [0, -0.3, 4]], [[1, 0, 0], [1, 0, 0]], pitch=pitch)
    for _ in range(120):  # walking: the same brain, bit for bit
        np.testing.assert_array_equal(lean.tick(far, STANCE), plain.tick(far, STANCE))
    at = body_state([[14.2, 0.3, 4], [14.2, -0.3, 4]], [[1, 0, 0], [1, 0, 0]], pitch=pitch)
    for _ in range(240):
        a, b = lean.tick(at, STANCE)[0], plain.tick(at, STANCE)[0]
    np.testing.assert_allclose(a[[2, 5]] - b[[2, 5]], -0.5 * pitch, atol=1e-12)  # ankles
    np.testing.assert_array_equal(a[[0, 1, 3, 4]], b[[0, 1, 3, 4]])  # hips and knees
    with pytest.raises(ConfigError, match="stop_radius_m"):
        BrainConfig(stand_pitch_gain=-0.5)


@pytest.mark.parametrize("outputs", [("u_left", "u_right", "rate_scale", "hip_offset"),
                                     ("u_left", "u_right", "hip_offset", "output_gain")])
def test_the_steering_reflex_skews_each_hips_swing_by_the_goals_bearing(outputs):
    g = np.random.default_rng(11).uniform(-4, 4, genome.N_GENES)
    gain, most = -2.0, 0.9
    off = _controller(g, BrainConfig(outputs=outputs))
    on = _controller(g, BrainConfig(outputs=outputs, steer_gain=gain, steer_max=most))
    ahead = body_state([[0, 0.3, 4], [0, -0.3, 4]], [[1, 0, 0], [1, 0, 0]])
    for _ in range(120):  # the goal dead ahead: the paper's brain, bit for bit
        np.testing.assert_array_equal(on.tick(ahead, STANCE), off.tick(ahead, STANCE))
    # the goal 10° to the left of both eyes' facing: s = clip(gain · 10°, ±max)
    turn = math.radians(10)
    facing = [[math.cos(-turn), math.sin(-turn), 0]] * 2
    aside = body_state([[0, 0.3, 4], [0, -0.3, 4]], facing, destination=(15.0, 0.0, 4.0))
    s = float(on.steering(eye_geometry(aside))[0])
    np.testing.assert_allclose(s, gain * turn, rtol=1e-6)
    a = np.array([on.tick(aside, STANCE)[0] for _ in range(240)])[-120:]
    b = np.array([off.tick(aside, STANCE)[0] for _ in range(240)])[-120:]
    centre = STANCE[[0, 3]] + off.parameter("hip_offset")[0]
    # each hip's swing about its centre: left × (1 − s), right × (1 + s)
    np.testing.assert_allclose(a[:, [0, 3]] - centre, (b[:, [0, 3]] - centre) * [1 - s, 1 + s],
                               atol=1e-9)
    # the ankles take the change back; the knees are untouched
    np.testing.assert_allclose(a[:, [0, 3]] + a[:, [2, 5]], b[:, [0, 3]] + b[:, [2, 5]],
                               atol=1e-9)
    np.testing.assert_array_equal(a[:, [1, 4]], b[:, [1, 4]])
    # blind eyes: straight on; and the skew never passes steer_max
    blind = body_state([[np.nan] * 3] * 2, [[1, 0, 0]] * 2)
    assert on.steering(eye_geometry(blind))[0] == 0.0
    one_eye = body_state([[0, 0.3, 4], [np.nan] * 3], facing, destination=(15.0, 0.0, 4.0))
    left_eye = float(eye_geometry(one_eye).angle[0])
    np.testing.assert_allclose(on.steering(eye_geometry(one_eye))[0], gain * left_eye)
    behind = body_state([[0, 0.3, 4], [0, -0.3, 4]], [[-1, 0.01, 0]] * 2)
    assert abs(on.steering(eye_geometry(behind))[0]) == most
    with pytest.raises(ConfigError, match="steer_max"):
        BrainConfig(steer_max=2.5)


def test_the_balance_reflex_offsets_both_hips_by_the_pitch_and_its_filtered_rate():
    g = np.random.default_rng(14).uniform(-4, 4, genome.N_GENES)
    eyes, facing = [[0, 0.3, 4], [0, -0.3, 4]], [[1, 0, 0], [1, 0, 0]]
    off = _controller(g)
    idle = _controller(g, BrainConfig(pitch_rate_s=2.0, pitch_ref=0.3))
    for _ in range(120):  # both gains 0: the paper's brain, bit for bit, at any pitch
        tilted = body_state(eyes, facing, pitch=0.4)
        np.testing.assert_array_equal(idle.tick(tilted, STANCE), off.tick(tilted, STANCE))
    k, ref, kd, tau = 0.2, 0.05, -0.5, 0.1
    on = _controller(g, BrainConfig(pitch_gain=k, pitch_ref=ref, pitch_rate_gain=kd,
                                    pitch_rate_s=tau))
    plain = _controller(g)
    rate = 0.1  # rad/s, nose going down
    a, b, pitches = [], [], []
    for t in range(600):
        pitch = -0.2 + rate * max(t - 300, 0) / 60
        body = body_state(eyes, facing, pitch=pitch)
        a.append(on.tick(body, STANCE)[0])
        b.append(plain.tick(body, STANCE)[0])
        pitches.append(pitch)
    a, b, pitches = np.array(a), np.array(b), np.array(pitches)
    change = a - b
    # a steady pitch: the P term alone, on both hips, the ankles taking it back
    np.testing.assert_allclose(change[120:300, [0, 3]], k * (-0.2 - ref), atol=1e-12)
    np.testing.assert_allclose(change[120:300, [2, 5]], -k * (-0.2 - ref), atol=1e-12)
    np.testing.assert_array_equal(change[:, [1, 4]], 0.0)  # the knees are untouched
    # a steady rate: after five time constants the filter has it within 1 %
    late = slice(300 + 30, 600)
    derivative = change[late, 0] - k * (pitches[late] - ref)
    np.testing.assert_allclose(derivative[-1], kd * rate, rtol=0.01)
    assert np.all(np.diff(derivative) <= 1e-12)  # approaching kd · rate from 0, no overshoot
    # a missing reading (NaN, ±inf): no P term, the filter held, no jump when it returns
    blind = _controller(g, BrainConfig(pitch_gain=k, pitch_ref=ref, pitch_rate_gain=kd,
                                       pitch_rate_s=tau))
    seen = _controller(g)
    readings = [-0.2 + rate * t / 60 for t in range(300)]
    readings[200:230] = [np.nan] * 15 + [np.inf] * 5 + [-np.inf] * 10
    extra = []
    for pitch in readings:
        body = body_state(eyes, facing, pitch=pitch)
        extra.append((blind.tick(body, STANCE) - seen.tick(body, STANCE))[0, 0])
    extra = np.array(extra)
    assert np.all(np.isfinite(extra))
    held = extra[199] - k * (readings[199] - ref)  # the rate term just before the gap
    np.testing.assert_allclose(extra[200:230], held, atol=1e-12)
    np.testing.assert_allclose(held, kd * rate, rtol=0.01)
    # back: the first difference spans the gap (31 ticks at the same rate): no kick
    np.testing.assert_allclose(extra[230] - k * (readings[230] - ref), held, rtol=0.01)
    # held samples (a 10 Hz camera: each reading six ticks): the rate, not 0 then a spike
    held_c = _controller(g, BrainConfig(pitch_rate_gain=kd, pitch_rate_s=tau))
    level = _controller(g)
    rates = []
    for t in range(300):
        body = body_state(eyes, facing, pitch=-0.2 + rate * (t - t % 6) / 60)
        rates.append((held_c.tick(body, STANCE) - level.tick(body, STANCE))[0, 0] / kd)
    np.testing.assert_allclose(rates[120:], rate, rtol=0.01)
    with pytest.raises(ConfigError, match="pitch_rate_s"):
        BrainConfig(pitch_rate_s=0.0)


def test_the_knee_lead_folds_the_knee_while_the_hip_protracts_and_only_then():
    g = np.random.default_rng(13).uniform(-4, 4, genome.N_GENES)
    ahead = body_state([[0, 0.3, 4], [0, -0.3, 4]], [[1, 0, 0], [1, 0, 0]])
    off = _controller(g)
    zero = _controller(g, BrainConfig(knee_lead=0.0, knee_lead_s=1.0))
    on = _controller(g, BrainConfig(knee_lead=1.0))
    for _ in range(120):  # knee_lead 0 is the paper's map, bit for bit
        np.testing.assert_array_equal(zero.tick(ahead, STANCE), off.tick(ahead, STANCE))
    a = np.array([on.tick(ahead, STANCE)[0] for _ in range(600)])[-300:]
    plain = _controller(g)
    b = np.array([plain.tick(ahead, STANCE)[0] for _ in range(600)])[-300:]
    hips, knees = a[:, [0, 3]], a[:, [1, 4]] - STANCE[[1, 4]]
    np.testing.assert_array_equal(hips, b[:, [0, 3]])  # the hips are untouched
    rate = np.diff(hips, axis=0)  # + retracts (the foot goes back), − protracts
    fold = knees[1:]
    assert np.all(np.abs(fold[rate > 1e-4]) < 1e-9)  # straight (stance) while retracting
    assert np.all(fold[rate < -1e-3] > 0.0)  # folded while protracting
    assert fold.max() > 0.1  # a fold that lifts the foot, not a rounding error
    # the ankle takes the knee's change back: hip + knee + ankle as in the plain map
    # (unless the clamp stops the knee at its limit)
    free = (a[:, [1, 4]] < np.asarray(LIMITS.upper)[[1, 4]]).all(axis=1)
    np.testing.assert_allclose(a[free].reshape(-1, 2, 3).sum(axis=2),
                               b[free].reshape(-1, 2, 3).sum(axis=2), atol=1e-9)
    with pytest.raises(ConfigError, match="knee_lead"):
        BrainConfig(knee_lead=1.5)


def test_the_knee_unfolds_slowly_after_the_protraction_with_knee_unfold_s():
    g = np.random.default_rng(13).uniform(-4, 4, genome.N_GENES)
    ahead = body_state([[0, 0.3, 4], [0, -0.3, 4]], [[1, 0, 0], [1, 0, 0]])
    tau = 0.2
    fast = _controller(g, BrainConfig(knee_lead=1.0))
    slow = _controller(g, BrainConfig(knee_lead=1.0, knee_unfold_s=tau))
    a = np.array([fast.tick(ahead, STANCE)[0] for _ in range(600)])[-300:]
    b = np.array([slow.tick(ahead, STANCE)[0] for _ in range(600)])[-300:]
    np.testing.assert_array_equal(a[:, [0, 3]], b[:, [0, 3]])  # the hips are untouched
    fold_a, fold_b = a[:, [1, 4]] - STANCE[[1, 4]], b[:, [1, 4]] - STANCE[[1, 4]]
    assert np.all(fold_b >= fold_a - 1e-12)  # never less folded …
    retracting = np.diff(a[:, [0, 3]], axis=0) > 1e-4
    # … and still folded while the hip retracts, where the plain lead is straight
    assert np.all(np.abs(fold_a[1:][retracting]) < 1e-9)
    assert fold_b[1:][retracting].max() > 0.05
    # once the fold stops rising it decays by exp(−dt/τ) a tick (below the knee's limit)
    free = (b[:, [1, 4]] < np.asarray(LIMITS.upper)[[1, 4]]).all(axis=1)
    ratio = fold_b[1:] / np.where(fold_b[:-1] > 0.05, fold_b[:-1], np.nan)
    decaying = retracting & free[1:, None] & free[:-1, None] & np.isfinite(ratio)
    np.testing.assert_allclose(ratio[decaying], math.exp(-BrainConfig().dt / tau), rtol=1e-9)
    with pytest.raises(ConfigError, match="knee_unfold_s"):
        BrainConfig(knee_unfold_s=-1.0)
    with pytest.raises(ConfigError, match="needs the knee lead"):
        BrainConfig(knee_unfold_s=0.2)  # without knee_lead it would do nothing


def test_the_push_off_extends_the_ankle_only_while_its_hip_retracts_behind_the_centre():
    g = np.random.default_rng(13).uniform(-4, 4, genome.N_GENES)
    ahead = body_state([[0, 0.3, 4], [0, -0.3, 4]], [[1, 0, 0], [1, 0, 0]])
    lead = BrainConfig(knee_lead=1.0)
    on, plain = _controller(g, BrainConfig(knee_lead=1.0, push_off=0.5)), _controller(g, lead)
    a = np.array([on.tick(ahead, STANCE)[0] for _ in range(600)])[-300:]
    b = np.array([plain.tick(ahead, STANCE)[0] for _ in range(600)])[-300:]
    np.testing.assert_array_equal(a[:, [0, 1, 3, 4]], b[:, [0, 1, 3, 4]])  # hips and knees
    for hip, ankle in ((0, 2), (3, 5)):
        push, rate = (a[:, ankle] - b[:, ankle])[1:], np.diff(b[:, hip])
        assert np.all(push >= 0.0)  # toes down only
        assert np.all(push[rate < 0.0] == 0.0)  # never while the hip protracts
        assert push.max() > 0.02, hip  # a push, not a rounding error
        free = a[1:, ankle] < np.asarray(LIMITS.upper)[ankle]
        # 0.5 × the hip's swing behind its centre (the ANN's offset is steady here)
        behind = b[1:, hip] - b[:, hip].min()
        assert np.all(push[free] <= 0.5 * behind[free] + 1e-9)
    # with the skew reflex past 1 the right hip swings reversed: its push follows the
    # steered hip, not the flexor
    turn = math.radians(20)
    aside = body_state([[0, 0.3, 4], [0, -0.3, 4]], [[math.cos(-turn), math.sin(-turn), 0]] * 2,
                       destination=(15.0, 0.0, 4.0))
    steer = BrainConfig(knee_lead=1.0, steer_gain=-4.0, steer_max=1.3)
    on = _controller(g, dataclasses.replace(steer, push_off=0.5))
    plain = _controller(g, steer)
    a = np.array([on.tick(aside, STANCE)[0] for _ in range(600)])[-300:]
    b = np.array([plain.tick(aside, STANCE)[0] for _ in range(600)])[-300:]
    for hip, ankle in ((0, 2), (3, 5)):
        push, rate = (a[:, ankle] - b[:, ankle])[1:], np.diff(b[:, hip])
        assert np.all(push[rate < 0.0] == 0.0) and push.max() > 0.02, hip
    with pytest.raises(ConfigError, match="push_off"):
        BrainConfig(push_off=-0.1)


def test_the_knee_lead_follows_the_steered_hip_even_when_its_swing_reverses():
    g = np.random.default_rng(13).uniform(-4, 4, genome.N_GENES)
    steer = BrainConfig(knee_lead=1.0, steer_gain=-4.0, steer_max=1.3)
    turn = math.radians(20)  # s = clip(−4 · 20°, ±1.3) = −1.3: the right hip swings reversed
    aside = body_state([[0, 0.3, 4], [0, -0.3, 4]], [[math.cos(-turn), math.sin(-turn), 0]] * 2,
                       destination=(15.0, 0.0, 4.0))
    c = _controller(g, steer)
    assert float(c.steering(eye_geometry(aside))[0]) == -1.3
    a = np.array([c.tick(aside, STANCE)[0] for _ in range(600)])[-300:]
    for hip, knee in ((0, 1), (3, 4)):
        rate, fold = np.diff(a[:, hip]), a[1:, knee] - STANCE[knee]
        assert np.all(np.abs(fold[rate > 1e-4]) < 1e-9), hip  # straight while it retracts
        assert np.all(fold[rate < -1e-3] > 0.0), hip  # folded while it protracts


def _mirror_world(body, q):
    """The same world seen in a mirror across the body's sagittal plane (y → −y)."""
    flip = np.array([1.0, -1.0, 1.0])
    return body._replace(eye_pos=body.eye_pos[..., ::-1, :] * flip,
                         eye_dir=body.eye_dir[..., ::-1, :] * flip,
                         destination=body.destination * flip, roll=-body.roll), q[..., SWAP]


SWAP = [3, 4, 5, 0, 1, 2]  # the joints' order with left and right swapped


@pytest.mark.parametrize("extra", [{}, {"knee_lead": 1.0, "push_off": 0.3}])
def test_a_mirrored_world_gets_the_mirror_image_of_the_controllers_answer(extra):
    rng = np.random.default_rng(12)
    g = rng.uniform(-4, 4, genome.N_GENES)
    config = BrainConfig(feedback_gain=0.3, steer_gain=-2.0, steer_max=0.9, stop_radius_m=1.0,
                         mirror_right_turns=True, **extra)
    plain = _controller(g, dataclasses.replace(config, mirror_right_turns=False))
    both = _controller(np.stack([g, g]), config)  # row 0 this world, row 1 its mirror image
    turn = math.radians(20)  # the goal 20° to the left at the first tick
    left = body_state([[[0, 0.3, 4], [0, -0.3, 4]]], [[math.cos(-turn), math.sin(-turn), 0]] * 2)
    for t in range(300):
        body = left if t == 0 else random_body(rng, 1)
        if 100 <= t < 160:  # the left eye 0.6 m from the goal: the arrival reflex acts
            body = body._replace(destination=body.eye_pos[:, 0] + [0.5, 0.3, -4.0])
        q = STANCE + rng.normal(0, 0.2, (1, 6))
        image, q_image = _mirror_world(body, q)
        pair = type(body)(*(np.concatenate([a, b]) for a, b in zip(body, image, strict=True)))
        out = both.tick(pair, np.concatenate([q, q_image]))
        np.testing.assert_array_equal(out[0], plain.tick(body, q)[0])  # goal left: as before
        np.testing.assert_allclose(out[1], out[0][SWAP], rtol=0, atol=1e-12)
    assert list(both.mirrored) == [False, True]
    # the parameters are reported in the body's own sides
    assert both.parameter("u_left")[1] == both.parameter("u_right")[0]
    with pytest.raises(ConfigError, match="mirror_right_turns must be true or false"):
        BrainConfig(mirror_right_turns=1)  # type: ignore[arg-type]


def test_the_side_is_chosen_when_the_goal_is_first_seen_early_in_the_start_ramp():
    g = np.random.default_rng(13).uniform(-4, 4, genome.N_GENES)
    config = BrainConfig(mirror_right_turns=True, ramp_s=1.0)
    c = _controller(np.stack([g, g, g, g]), config)
    turn = math.radians(-20)  # the goal 20° to the right for rows 0-2, dead ahead for row 3
    facing = np.array([[math.cos(-turn), math.sin(-turn), 0]] * 3 + [[1, 0, 0]])
    right = body_state([[[0, 0.3, 4], [0, -0.3, 4]]] * 4, facing[:, None, :])

    def seeing(rows):
        return right._replace(eye_pos=np.where(np.isin(np.arange(4), rows)[:, None, None],
                                               right.eye_pos, np.nan))

    # row 0 sees the goal from the start, row 1 from 0.1 s, row 2 only at 0.5 s, when
    # the ramp has blended the legs too far in for a swap
    out = [c.tick(seeing([0, 3] if t < 6 else [0, 1, 3] if t < 30 else [0, 1, 2, 3]),
                  np.tile(STANCE, (4, 1))).copy() for t in range(90)]
    assert list(c.mirrored) == [True, True, False, False]
    # the late choice jolts row 1's legs by at most 0.03 rad (a choice at the ramp's end:
    # half a radian); from then on it moves as row 0, whose side was chosen at once
    steps = np.abs(np.diff(out, axis=0)).max(axis=2)
    assert steps[5, 1] < 0.03
    np.testing.assert_allclose(steps[7:, 1], steps[7:, 0], atol=0.01)
    c.reset(STANCE)  # a new episode chooses again
    c.tick(seeing([3]), np.tile(STANCE, (4, 1)))
    assert not c.mirrored.any()
