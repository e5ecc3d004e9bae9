"""The hip yaw: a body-plan switch (`hip_yaw` in a run's physics) and the reflex that
drives it (`brain.yaw_gain`); docs/model.md, "A run's own physics", and docs/controller.md,
"The hip yaw"."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from controller.brain import BrainConfig, Controller
from controller.errors import ConfigError
from controller.genome import N_GENES
from controller.interfaces import BodyState
from controller.observation import eye_geometry
from sim.builder import STAND_KEY, build_spec, joint_limits, yaw_actuators
from sim.evaluator import EpisodeSpec, PopulationEvaluator
from sim.variants import build_variant, morphology

YAW_BRAIN = BrainConfig(yaw_gain=3.0, yaw_max=1.5)


@pytest.fixture(scope="module")
def yawed():
    return build_variant("tail", 1.0, {"hip_yaw": True})


def test_the_yaw_turns_the_whole_leg_about_the_vertical_and_keeps_the_legs_ids(yawed):
    m = yawed.model
    plain = build_variant("tail", 1.0).model
    assert m.nu == plain.nu + 2 and m.nq == plain.nq + 2
    assert [m.actuator(i).name for i in range(m.nu)] == [*yawed.joint_names, "left_hip_yaw",
                                                         "right_hip_yaw"]
    np.testing.assert_array_equal(yaw_actuators(m), [6, 7])
    assert yaw_actuators(plain).size == 0
    for side in ("left", "right"):
        thigh = m.body(f"{side}_thigh").id
        on_thigh = [j for j in range(m.njnt) if m.jnt_bodyid[j] == thigh]
        assert [m.joint(j).name for j in on_thigh] == [f"{side}_hip_yaw", f"{side}_hip"]
    key = m.key(STAND_KEY)
    assert len(key.qpos) == m.nq and np.all(key.ctrl[6:] == 0.0)
    # the stand is the plain body's: same leg targets, the yaws straight
    np.testing.assert_array_equal(key.ctrl[:6], plain.key(STAND_KEY).ctrl)


@pytest.mark.parametrize("name", ["tail", "anatomical"])  # anatomical: the legs are rolled
def test_the_yaw_axis_is_the_world_vertical_at_the_stand(name):
    m = build_variant(name, 1.0, {"hip_yaw": True}).model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(STAND_KEY).id)
    mujoco.mj_forward(m, d)
    for side in ("left", "right"):
        np.testing.assert_allclose(d.xaxis[m.joint(f"{side}_hip_yaw").id], [0, 0, 1],
                                   atol=1e-9)


def test_a_servo_body_refuses_it():
    with pytest.raises(ValueError, match="servo"):
        build_spec(morphology("rig").with_changes(hip_yaw=True), scale=1 / 20)


def _body(bearing_rad: float) -> BodyState:
    """Two eyes 1 m apart at the origin looking along +x, the goal at `bearing_rad`."""
    eyes = np.array([[0.0, 0.5, 4.0], [0.0, -0.5, 4.0]])
    goal = 15.0 * np.array([np.cos(bearing_rad), np.sin(bearing_rad), 0.0])
    return BodyState(eye_pos=eyes[None], eye_dir=np.tile([1.0, 0.0, 0.0], (1, 2, 1)),
                     destination=goal[None], pitch=np.zeros(1), roll=np.zeros(1),
                     torso_height=np.full(1, 4.6))


def _controllers(brain: BrainConfig, yawed) -> Controller:
    g = np.random.default_rng(3).uniform(-2, 2, (1, N_GENES))
    limits = joint_limits(yawed.model, yawed.joint_names)
    stance = np.asarray(yawed.model.key(STAND_KEY).ctrl)[:6]
    return Controller(g, brain, yawed.joint_names, limits, stance)


def test_the_reflex_is_the_commanded_hip_swing_times_the_clipped_turn(yawed):
    ctl = _controllers(YAW_BRAIN, yawed)
    off = _controllers(BrainConfig(), yawed)
    q = np.asarray(yawed.model.key(STAND_KEY).ctrl)[None, :6]
    for k in range(90):
        body = _body(0.6)  # 3 × 0.6 rad: the turn is clipped at yaw_max
        t = ctl.tick(body, q)
        t_off = off.tick(body, q)
        assert off.yaw is None
        np.testing.assert_array_equal(t, t_off)  # the legs' targets are the plain brain's
        y = np.maximum(ctl.cpg.x_block[:, 0], 0.0)
        swing = 0.6 * (y[0::2] - y[1::2])
        w = min(1.0, (k + 1) / 60)
        w = w * w * (3 - 2 * w) if w < 1 else 1.0
        bearing = ctl.steering_bearing(eye_geometry(body))[0]  # ≈ 0.6: the eyes are apart
        np.testing.assert_allclose(ctl.yaw[0], w * swing * min(3.0 * bearing, 1.5), atol=1e-12)
    assert np.abs(ctl.yaw).max() > 0.01


def test_a_deadband_leaves_a_goal_near_ahead_unturned_and_shrinks_the_rest(yawed):
    band = dataclasses.replace(YAW_BRAIN, yaw_deadband=0.1)
    q = np.asarray(yawed.model.key(STAND_KEY).ctrl)[None, :6]
    for bearing, turned in ((0.08, False), (-0.08, False), (0.3, True), (-0.3, True)):
        ctl, plain = _controllers(band, yawed), _controllers(YAW_BRAIN, yawed)
        for _ in range(90):
            ctl.tick(_body(bearing), q)
            plain.tick(_body(bearing), q)
        if not turned:
            assert np.all(ctl.yaw == 0.0) and np.abs(plain.yaw).max() > 0.01
        else:  # 3 × (0.3 − 0.1) against 3 × 0.3, both under yaw_max; same swing
            seen = ctl.steering_bearing(eye_geometry(_body(bearing)))[0]
            ratio = (abs(seen) - 0.1) / abs(seen)
            np.testing.assert_allclose(ctl.yaw, plain.yaw * ratio, rtol=1e-9)
    with pytest.raises(ConfigError, match="yaw_deadband"):
        BrainConfig(yaw_gain=3.0, yaw_deadband=1.5)
    with pytest.raises(ConfigError, match=r"set brain\.yaw_gain"):
        BrainConfig(yaw_deadband=0.05)  # alone it would do nothing


def test_with_the_skew_reflex_on_the_yaw_follows_the_skewed_swing(yawed):
    brain = dataclasses.replace(YAW_BRAIN, steer_gain=1.0, steer_max=0.5)
    ctl = _controllers(brain, yawed)
    q = np.asarray(yawed.model.key(STAND_KEY).ctrl)[None, :6]
    for _ in range(90):
        body = _body(0.2)
        ctl.tick(body, q)
    geometry = eye_geometry(body)
    s = ctl.steering(geometry)[0]
    y = np.maximum(ctl.cpg.x_block[:, 0], 0.0)
    swing = 0.6 * (y[0::2] - y[1::2]) * np.array([1.0 - s, 1.0 + s])  # left shorter
    turn = min(3.0 * ctl.steering_bearing(geometry)[0], 1.5)
    assert 0 < s <= 0.5
    np.testing.assert_allclose(ctl.yaw[0], swing * turn, atol=1e-12)


def test_a_mirrored_goal_gets_the_mirrored_yaw(yawed):
    brain = dataclasses.replace(YAW_BRAIN, mirror_right_turns=True)
    left, right = _controllers(brain, yawed), _controllers(brain, yawed)
    q = np.asarray(yawed.model.key(STAND_KEY).ctrl)[None, :6]
    for _ in range(120):
        left.tick(_body(0.4), q)
        right.tick(_body(-0.4), q)
        np.testing.assert_allclose(right.yaw, -left.yaw[:, ::-1], atol=1e-12)
    assert np.abs(left.yaw).max() > 0.01


def test_the_evaluator_drives_the_yaws_and_agrees_with_the_single_body_path(yawed):
    from sim.body import SimWorld
    from sim.single_body import SingleBody

    g = np.random.default_rng(5).uniform(-2, 2, N_GENES)
    spec = EpisodeSpec(steps=120, record=True)
    with PopulationEvaluator(yawed, YAW_BRAIN, spec) as ev:
        fast = ev.evaluate(g[None])
        applied = ev.last_recording.targets[:, 0, 6:]
    assert np.abs(applied).max() > 0.01  # the yaws moved
    world = SimWorld(yawed)
    single = SingleBody(world, g, YAW_BRAIN)
    single.run(120)
    assert single.fitness.total[0] == pytest.approx(fast.fitness[0], rel=1e-3)
    assert world.torso_position()[0] == pytest.approx(fast.forward_distance_m[0], abs=0.02)
    yaw_q = [world.model.jnt_qposadr[world.model.joint(f"{s}_hip_yaw").id]
             for s in ("left", "right")]
    assert np.abs(world.data.qpos[yaw_q]).max() > 1e-3


def test_a_delay_holds_the_yaws_back_with_the_legs(yawed):
    from sim.scenario import Scenario, build_worlds

    goal = Scenario(bearing_deg=20.0)  # a turn from the first tick
    w = build_worlds(yawed.morphology, [goal, dataclasses.replace(goal, delay_ticks=2)], 1.0,
                     "tail", 90)
    g = np.random.default_rng(5).uniform(-2, 2, N_GENES)
    with PopulationEvaluator(yawed, YAW_BRAIN, EpisodeSpec(steps=90, record=True)) as ev:
        ev.evaluate(g[None], w)
        applied = ev.last_recording.targets  # (T, 2, nu)
    np.testing.assert_array_equal(applied[:2, 1], np.tile(ev.ctrl0, (2, 1)))
    np.testing.assert_array_equal(applied[2, 1], applied[0, 0])  # the yaws' columns too
    assert np.abs(applied[0, 0, 6:]).max() > 0 and np.abs(applied[:, 0, 6:]).max() > 1e-3


def test_a_yaw_brain_on_a_body_without_the_joints_is_refused():
    from sim.body import SimWorld
    from sim.single_body import SingleBody

    plain = build_variant("tail", 1.0)
    with pytest.raises(ConfigError, match="hip_yaw"):
        PopulationEvaluator(plain, YAW_BRAIN, EpisodeSpec(steps=10))
    with pytest.raises(ConfigError, match="hip_yaw"):
        SingleBody(SimWorld(plain), np.zeros(N_GENES), YAW_BRAIN)


def test_the_physics_table_carries_it_and_the_rig_refuses_it():
    from sim.physics import check_physics
    from trex.run_config import config_from_dict

    assert check_physics({"hip_yaw": True}) == {"hip_yaw": True}
    with pytest.raises(ConfigError, match="hip_yaw must be true or false"):
        check_physics({"hip_yaw": 1})
    with pytest.raises(ConfigError, match="six servos"):
        config_from_dict({"model": "rig", "physics": {"hip_yaw": True}})
    assert config_from_dict({"model": "tail", "physics": {"hip_yaw": True}}).physics == {
        "hip_yaw": True}
    with pytest.raises(ConfigError, match="add physics hip_yaw"):
        config_from_dict({"model": "tail", "brain": {"yaw_gain": 2.0}})


def test_commands_that_run_on_the_rig_refuse_a_yaw_genome_in_one_line(tmp_path, capsys):
    from controller import genome as genome_io
    from trex.cli import main

    rig_names = list(build_variant("rig").joint_names)
    rig_yaw = tmp_path / "rig-yaw.npz"
    genome_io.save(rig_yaw, np.zeros(N_GENES), genome_io.GenomeMeta(
        "rig", rig_names, extra={"scale": 0.05, "physics": {"hip_yaw": True}}))
    assert main(["replay", str(rig_yaw)]) == 2
    err = capsys.readouterr().err
    assert "six servos" in err and err.count("\n") == 1
    tail_yaw = tmp_path / "tail-yaw.npz"
    genome_io.save(tail_yaw, np.zeros(N_GENES), genome_io.GenomeMeta(
        "tail", list(build_variant("tail").joint_names), extra={"physics": {"hip_yaw": True}}))
    for command in (["parity", "--genome", str(tail_yaw), "--seconds", "1"],
                    ["calibrate", "--torque-report", str(tail_yaw)]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert "none for a yaw" in err and err.count("\n") == 1


def test_a_model_file_may_carry_the_yaws_after_the_legs(yawed, tmp_path):
    from sim.model_file import load_model_file

    path = tmp_path / "yawed.xml"
    path.write_text(yawed.spec.to_xml())
    loaded = load_model_file(path, yawed.morphology, 1.0)
    np.testing.assert_array_equal(yaw_actuators(loaded.model), [6, 7])
    with PopulationEvaluator(loaded, YAW_BRAIN, EpisodeSpec(steps=30)) as ev:
        assert np.isfinite(ev.evaluate(np.zeros((1, N_GENES))).fitness).all()


def test_model_export_takes_a_runs_physics_and_the_hip_yaw(tmp_path, capsys):
    import json

    from sim.model_file import load_model_file
    from sim.physics import apply_physics
    from trex.cli import main

    xml = tmp_path / "yawed.xml"
    assert main(["model", "--model", "tail", "--physics", "hip_yaw=true", "--physics",
                 "impratio=10", "--export", str(xml), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["nu"] == 8
    loaded = load_model_file(xml, apply_physics(morphology("tail"), {"hip_yaw": True}), 1.0)
    np.testing.assert_array_equal(yaw_actuators(loaded.model), [6, 7])
    assert loaded.model.opt.impratio == 10
    assert main(["model", "--model", "rig", "--physics", "hip_yaw=true"]) == 2
    assert "six servos" in capsys.readouterr().err
