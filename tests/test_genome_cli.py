"""`trex genome`: show a genome file, and copy it with brain settings changed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import trex
from controller import genome as genome_io
from trex.cli import main

TAIL = "results/steering/tail/mirrored.npz"


def test_it_shows_the_model_episode_and_the_brain_a_genome_sets(capsys):
    assert main(["genome", TAIL]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"{TAIL}: model tail (scale 1), 3000-tick episodes")
    assert "mirror_right_turns true" in lines[1] and "steer_gain -4.0" in lines[1]
    assert main(["genome", "results/paper/tail/best.npz", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["model"] == "tail" and d["brain"]["steer_gain"] == 0.0
    assert "steer_gain" not in d["brain_set"] and d["extra"]["generation"] >= 1


def test_a_copy_changes_the_brain_and_nothing_else(tmp_path, capsys):
    before = Path(TAIL).read_bytes()
    out = tmp_path / "off.npz"
    assert main(["genome", TAIL, "--set", "brain.mirror_right_turns=false", "--set",
                 "brain.ranges.rate_scale=[0.5, 2.5]", "--set", "brain.steer_max=0.95",
                 "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["path"] == str(out)
    assert Path(TAIL).read_bytes() == before
    a, b = trex.read_genome(TAIL), trex.read_genome(out)
    np.testing.assert_array_equal(a.vector, b.vector)
    assert (b.brain.mirror_right_turns, b.brain.steer_max) == (False, 0.95)
    assert b.brain.ranges == {"rate_scale": (0.5, 2.5)} and b.brain.steer_gain == -4.0
    assert b.meta.extra["edits"] == [{"from": TAIL, "brain": {
        "mirror_right_turns": False, "ranges": {"rate_scale": [0.5, 2.5]},
        "steer_max": 0.95}, "fitness_before": a.meta.fitness}]
    # the score was earned with the old brain: the copy does not claim it
    assert b.meta.fitness is None and (b.steps, b.model) == (a.steps, a.model)
    again = tmp_path / "again.npz"
    assert main(["genome", str(out), "--set", "brain.ranges.u_left=[0.3, 1.2]", "--out",
                 str(again)]) == 0
    c = trex.read_genome(again)
    assert c.brain.ranges == {"rate_scale": (0.5, 2.5), "u_left": (0.3, 1.2)}  # one more
    assert len(c.meta.extra["edits"]) == 2


def test_a_no_op_edit_replays_bit_for_bit(tmp_path):
    out = tmp_path / "same.npz"
    assert main(["genome", TAIL, "--set", "brain.steer_gain=-4", "--out", str(out)]) == 0
    steps = 120
    assert trex.replay(out, steps=steps).fitness == trex.replay(TAIL, steps=steps).fitness


@pytest.mark.parametrize("argv, needle", [
    (["--set", "brain.spin=1"], "unknown field 'spin'"),
    (["--set", "steer_gain=1"], "write brain.FIELD=VALUE"),
    (["--set", "brain.steer_gain=abc"], "'abc' is not one TOML value"),
    (["--set", "brain.steer_gain=100"], "brain.steer_gain must be in [-10, 10]"),
    (["--set", "brain.mirror_right_turns=1"], "must be true or false"),
    (["--set", "brain.ranges.rate_scale=[2, 1]"], "low < high"),
    (["--set", "brain.ranges.spin=[0, 1]"], "unknown CPG parameter 'spin'"),
    (["--set", "brain.ranges.output_gain=[0.5, 1e300]"], "two numbers in [-100, 100]"),
    (["--set", "brain.steer_gain=" + "9" * 400], "must be a finite number"),
    (["--set", "brain.ranges.u_left=[0.3, " + "9" * 400 + "]"], "two finite numbers"),
    (["--set", "brain.steer_gain=1\nt_r = 2"], "is not one TOML value"),
    (["--physics", "grip=2"], "physics: unknown setting 'grip'"),
    (["--physics", "actuator_stiffness_scale=5"], "must be a number in [0.2, 2]"),
    (["--physics", "impratio"], "give FIELD=VALUE"),
])
def test_a_bad_setting_is_one_line_and_writes_nothing(tmp_path, capsys, argv, needle):
    out = tmp_path / "x.npz"
    assert main(["genome", TAIL, *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err
    assert not out.exists() and not list(tmp_path.iterdir())


def test_the_copy_never_overwrites_its_genome_nor_trusts_odd_metadata(tmp_path, capsys):
    own = tmp_path / "own.npz"
    own.write_bytes(Path(TAIL).read_bytes())
    assert main(["genome", str(own), "--set", "brain.steer_gain=1", "--out", str(own)]) == 2
    assert "is the genome itself" in capsys.readouterr().err
    assert own.read_bytes() == Path(TAIL).read_bytes()
    g = trex.read_genome(own)
    g.meta.extra["edits"] = 3
    odd = tmp_path / "odd.npz"
    genome_io.save(odd, g.vector, g.meta)
    assert main(["genome", str(odd), "--set", "brain.steer_gain=1", "--out",
                 str(tmp_path / "x.npz")]) == 2
    assert "extra.edits must be a list" in capsys.readouterr().err


def test_set_needs_out_and_out_needs_set(tmp_path, capsys):
    assert main(["genome", TAIL, "--set", "brain.steer_gain=1"]) == 2
    assert "--set needs --out" in capsys.readouterr().err
    for bad in ("grip=2", "actuator_stiffness_scale=5", "impratio"):
        assert main(["genome", TAIL, "--physics", bad]) == 2
        assert "--physics needs --out" in capsys.readouterr().err
    assert main(["genome", TAIL, "--out", str(tmp_path / "x.npz")]) == 2
    assert "give --set" in capsys.readouterr().err
    assert main(["genome", TAIL, "--set", "brain.steer_gain=1", "--out",
                 str(tmp_path / "x.txt")]) == 2
    assert "must end in .npz" in capsys.readouterr().err


def test_a_physics_copy_records_it_and_replays_on_it(tmp_path, capsys):
    """`--physics` sets the copy's recorded physics as `trex evolve --physics` sets a run's:
    merged over the genome's own record, a field at the model's own value dropped."""
    soft = tmp_path / "soft.npz"
    assert main(["genome", "results/tail/best.npz", "--physics",
                 "actuator_stiffness_scale=0.7", "--physics", "impratio=1",
                 "--out", str(soft)]) == 0
    a, b = trex.read_genome("results/tail/best.npz"), trex.read_genome(soft)
    np.testing.assert_array_equal(a.vector, b.vector)
    assert a.physics["impratio"] == 10.0 and "impratio" not in b.physics  # the tail's own 1
    assert b.physics == {**{k: v for k, v in a.physics.items() if k != "impratio"},
                         "actuator_stiffness_scale": 0.7}
    assert b.meta.extra["edits"][-1]["physics"] == {"actuator_stiffness_scale": 0.7,
                                                    "impratio": 1}
    assert "actuator_stiffness_scale 0.7" in capsys.readouterr().out
    steps = 90
    assert trex.replay(soft, steps=steps).fitness != trex.replay(a.path, steps=steps).fitness
    back = tmp_path / "back.npz"
    assert main(["genome", str(soft), "--physics", "actuator_stiffness_scale=1",
                 "--physics", "impratio=10", "--out", str(back)]) == 0
    assert trex.read_genome(back).physics == a.physics
    assert trex.replay(back, steps=steps).fitness == trex.replay(a.path, steps=steps).fitness
