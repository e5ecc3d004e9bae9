"""`trex evaluate`: scenarios drawn with a seed, success judged by issue 15's rule."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from controller.errors import FileFormatError
from trex.cli import main
from trex.scenarios import Scenario, apply, draw, read_scenarios

# A hip-swing-skew tail genome (results/tail/best.npz until 2026-12-23): it runs on the
# exported plain tail body, which a hip-yaw genome does not.
STEERING_TAIL = "results/steering/tail/mirrored.npz"


def test_the_sets_are_deterministic_and_inside_their_ranges():
    a, b = draw("robust", 20, 7), draw("robust", 20, 7)
    assert a == b and a != draw("robust", 20, 8)
    assert all(-45 <= s.bearing_deg <= 45 and 10 <= s.distance_m <= 20 for s in a)
    assert all(0.5 <= s.ground_friction <= 1.2 for s in a)
    assert draw("paper", 3, 0) == [Scenario()] * 3
    goals = draw("goals", 10, 1)
    assert all(s.torso_mass_scale == 1.0 for s in goals)


def test_a_scenario_moves_the_destination_and_changes_the_body():
    from sim.builder import build_spec
    from sim.variants import morphology

    m = morphology("biped")
    s = Scenario(bearing_deg=30.0, distance_m=10.0, torso_mass_scale=1.2, actuator_scale=0.8)
    b = build_spec(apply(m, s), name="biped")
    np.testing.assert_allclose(b.destination[:2], [10 * np.cos(np.pi / 6), 5.0], atol=1e-9)
    assert b.model.body_subtreemass[0] == pytest.approx(m.total_mass + 0.2 * m.torso_mass)


def test_evaluate_reports_rows_and_an_interval(capsys, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[[scenario]]\nbearing_deg = 0.0\n\n[[scenario]]\nbearing_deg = 30.0\n"
                    "distance_m = 12.0\n")
    assert main(["evaluate", "results/paper/biped/best.npz", "--scenarios", str(path),
                 "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["episodes"] == 2 and len(r["rows"]) == 2
    for row in r["rows"]:  # each world's own gait figures
        assert row["gait"]["distance_m"] == pytest.approx(row["distance_m"])
        assert row["gait"]["peak_ground_force_bw"] > 0.9
    lo, hi = r["success_interval_95"]
    assert 0 <= lo <= r["success_rate"] <= hi <= 1
    assert r["rows"][1]["scenario"]["bearing_deg"] == 30.0
    by_side = r["by_side"]
    assert [by_side[s]["episodes"] for s in ("left", "ahead", "right")] == [1, 1, 0]
    assert sum(v["successes"] for v in by_side.values()) == r["successes"]
    for row in r["rows"]:  # for the biped, a touch of body or tail is a fall, at its time
        touches = [t for t in (row["body_touch_time_s"], row["tail_touch_time_s"])
                   if t is not None]
        assert not touches or (row["fell"] and row["fell_time_s"] <= min(touches) + 1e-9)


def test_the_goals_side_is_judged_from_the_starts_facing():
    from trex.evaluating import goal_side

    assert [goal_side(b) for b in (0, 5, -5, 6, -6, 350, 185, 170)] == [
        "ahead", "ahead", "ahead", "left", "right", "right", "right", "left"]


@pytest.mark.parametrize("text, needle", [
    ("[[scenario]]\nspin = 1\n", "unknown field 'spin'"),
    ("[[scenario]]\nground_friction = -1\n", "ground_friction must be a number"),
    ("x = 1\n", "expected one or more"),
])
def test_a_bad_scenarios_file_is_one_line(tmp_path, text, needle):
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(FileFormatError, match=needle):
        read_scenarios(path)


def test_bad_counts_and_names_exit_2(capsys):
    assert main(["evaluate", "results/paper/biped/best.npz", "--episodes", "0"]) == 2
    assert "--episodes must be" in capsys.readouterr().err
    assert main(["evaluate", "results/paper/biped/best.npz", "--scenarios", "windy"]) == 2
    assert "choose paper, goals, robust" in capsys.readouterr().err
    assert main(["evaluate", "results/paper/biped/best.npz", "--steps", "0"]) == 2
    assert "--steps must be a whole number of ticks" in capsys.readouterr().err


def test_evaluate_runs_episodes_of_the_length_asked(capsys):
    import json

    assert main(["evaluate", "results/paper/biped/best.npz", "--episodes", "1", "--steps", "90",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["steps"] == 90
    # the 1.5 s episode ends long before any arrival: still 14 m from the goal
    assert out["rows"][0]["final_eye_distance_m"] > 10


def test_evaluate_a_rig_genome_on_a_servo_parameter_file(tmp_path, capsys):
    import trex
    from controller import genome as genome_io
    from tests.conftest import built

    g = tmp_path / "rig.npz"
    genome_io.save(g, np.zeros(genome_io.N_GENES),
                   genome_io.GenomeMeta("rig", list(built("rig").joint_names),
                                        extra={"steps": 120, "scale": 0.05}))
    servo = tmp_path / "servo.json"
    assert main(["identify", "--print-defaults", "xl430", "--out", str(servo)]) == 0
    capsys.readouterr()
    a = trex.evaluate(g, episodes=1)
    b = trex.evaluate(g, episodes=1, servo_params=servo)
    # the defaults are the rig's own (sim/ holds them to 6 significant digits)
    assert a.rows[0]["fitness"] == pytest.approx(b.rows[0]["fitness"], rel=1e-5)
    assert main(["evaluate", "results/paper/biped/best.npz", "--servo-params", str(servo)]) == 2
    capsys.readouterr()
    png = tmp_path / "paths.png"
    assert main(["evaluate", str(g), "--scenarios", "goals", "--episodes", "3", "--plot",
                 str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["evaluate", str(g), "--plot", str(tmp_path / "paths.jpg")]) == 2
    assert "--plot" in capsys.readouterr().err


def test_a_right_turn_is_the_mirror_image_of_the_left_turn_in_the_physics():
    """The body is left-right symmetric, so with mirror_right_turns the walk to a goal 20°
    right is the walk to 20° left in a mirror, contact for contact (5 s of the tail gait)."""
    from sim.builder import build_spec
    from sim.variants import morphology
    from trex.evaluating import episodes_on
    from trex.genomes import read_genome

    g = read_genome(STEERING_TAIL)
    built = build_spec(morphology(g.model), scale=g.scale, name=g.model)
    brain = dataclasses.replace(g.brain, mirror_right_turns=True)
    turns = [Scenario(bearing_deg=b, distance_m=15, seed=0) for b in (20, -20)]
    _, (left, right) = episodes_on(built, g.vector, brain, 300, turns, 1)
    for key in ("fitness", "forward_distance_m", "final_eye_distance_m"):
        assert right[key] == pytest.approx(left[key], rel=1e-9), key
    plain = dataclasses.replace(g.brain, mirror_right_turns=False)
    _, (_, plain_right) = episodes_on(built, g.vector, plain, 300, turns, 1)
    assert abs(plain_right["fitness"] - left["fitness"]) > 1.0  # without it, not a mirror


SCENARIO_FILE = """
[[scenario]]
bearing_deg = 30.0
distance_m = 12.0

[[scenario]]
actuator_scale = 0.85
damping_scale = 1.2

[[scenario]]
joint_friction = 0.02
ground_friction = 0.6

[[scenario]]
"""


def test_evaluate_on_a_model_file_applies_each_scenario_to_the_file(tmp_path, capsys):
    """The exported built-in model as a user's file: destination, actuators, damping,
    joint and ground friction scenarios run as on the built-in model (1.5 s; the file's
    six-digit numbers are the only difference), and the JSON names the file."""
    xml, scen = tmp_path / "tail.xml", tmp_path / "s.toml"
    assert main(["model", "--model", "tail", "--export", str(xml)]) == 0
    scen.write_text(SCENARIO_FILE)
    capsys.readouterr()
    runs = []
    for extra in ([], ["--model-file", str(xml)]):
        assert main(["evaluate", STEERING_TAIL, "--scenarios", str(scen),
                     "--steps", "90", "--json", *extra]) == 0
        runs.append(json.loads(capsys.readouterr().out))
    built_in, on_file = runs
    assert built_in["model_file"] is None and on_file["model_file"] == str(xml)
    for a, b in zip(built_in["rows"], on_file["rows"], strict=True):
        assert b["final_eye_distance_m"] == pytest.approx(a["final_eye_distance_m"], abs=1e-4)
        assert b["fitness"] == pytest.approx(a["fitness"], rel=1e-5)
    # The scenarios did something: the 30° goal is nearer and off the axis.
    assert built_in["rows"][0]["final_eye_distance_m"] < built_in["rows"][3][
        "final_eye_distance_m"] - 1.0


def test_a_softer_ground_lets_the_standing_feet_sink_deeper(tmp_path):
    """ground_timeconst_scale × the ground contact's time constant, on a built-in model and
    on its exported file alike; standing, k = 2 (a ground four times softer) sinks the
    feet about four times deeper."""
    import mujoco

    from sim.builder import build_spec
    from sim.file_scenario import apply_to_spec
    from sim.variants import morphology

    m = morphology("biped")
    soft = Scenario(ground_timeconst_scale=2.0)
    xml = tmp_path / "biped.xml"
    assert main(["model", "--model", "biped", "--export", str(xml)]) == 0
    spec = mujoco.MjSpec.from_file(str(xml))
    apply_to_spec(spec, soft, m)
    from_file = spec.compile()
    sink = []
    for k, model in ((1.0, build_spec(m).model), (2.0, build_spec(apply(m, soft)).model),
                     (2.0, from_file)):
        assert model.geom_solref[model.geom("ground").id][0] == pytest.approx(
            k * m.contact_solref[0])
        d = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, d, 0)
        mujoco.mj_step(model, d, round(2.0 / model.opt.timestep))  # 2 s: settled
        sink.append(-min(d.contact[i].dist for i in range(d.ncon)))
    assert 3.0 < sink[1] / sink[0] < 5.0
    assert sink[2] == pytest.approx(sink[1], rel=0.05)


def test_a_file_scenario_scales_the_files_own_masses_by_part(tmp_path):
    import mujoco

    from sim.file_scenario import apply_to_spec
    from sim.variants import morphology

    xml = tmp_path / "anatomical.xml"
    assert main(["model", "--model", "anatomical", "--export", str(xml)]) == 0
    base = mujoco.MjSpec.from_file(str(xml)).compile()
    spec = mujoco.MjSpec.from_file(str(xml))
    apply_to_spec(spec, Scenario(torso_mass_scale=1.2, tail_mass_scale=0.5,
                                 leg_mass_scale=2.0), morphology("anatomical"))
    m = spec.compile()

    def mass_of_body_holding(model, geom: str) -> float:
        return float(model.body_mass[model.geom(geom).bodyid[0]])

    # (the foot's body holds the metatarsus and the toe, both leg)
    for geom, k in (("tail_1", 0.5), ("left_toe", 2.0), ("right_thigh", 2.0),
                    ("skull", 1.0)):
        assert mass_of_body_holding(m, geom) == pytest.approx(
            k * mass_of_body_holding(base, geom)), geom
    torso = m.body("torso").id  # the torso's capsule × 1.2, the neck on the same body not
    gained = float(m.body_mass[torso] - base.body_mass[torso])
    spec0 = mujoco.MjSpec.from_file(str(xml))
    capsule = next(g.mass for g in spec0.geoms if g.name == "torso")
    assert gained == pytest.approx(0.2 * capsule)


def test_evaluate_refuses_a_bad_model_file_in_one_line(tmp_path, capsys):
    assert main(["evaluate", STEERING_TAIL, "--model-file",
                 str(tmp_path / "none.xml")]) == 2
    err = capsys.readouterr().err
    assert "no such MJCF file" in err and err.count("\n") == 1
    assert main(["evaluate", "results/robust/rig/best.npz", "--model-file",
                 str(tmp_path / "none.xml"), "--servo-params", "x.json"]) == 2
    assert "no model_file" in capsys.readouterr().err


def test_a_model_file_whose_actuators_or_start_moved_is_refused(tmp_path, capsys):
    import re

    xml = tmp_path / "tail.xml"
    assert main(["model", "--model", "tail", "--export", str(xml)]) == 0
    text = xml.read_text()
    extra = tmp_path / "extra.xml"  # a seventh actuator, on the tail
    extra.write_text(text.replace("</actuator>",
                                  '<motor name="tail_motor" joint="tail_1_pitch"/></actuator>'))
    moved = tmp_path / "moved.xml"  # the whole animal 2 m to the left at the start
    key = re.search(r'<key name="stand" qpos="(\S+) (\S+) ', text)
    assert key is not None
    moved.write_text(text.replace(key.group(0), f'<key name="stand" qpos="{key[1]} 2 '))
    capsys.readouterr()
    assert main(["evaluate", STEERING_TAIL, "--model-file", str(extra)]) == 2
    err = capsys.readouterr().err
    assert "the controller drives exactly left_hip" in err and err.count("\n") == 1
    assert main(["evaluate", STEERING_TAIL, "--model-file", str(moved)]) == 2
    err = capsys.readouterr().err
    assert "keep the start at 0 0" in err and err.count("\n") == 1
