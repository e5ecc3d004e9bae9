"""`trex evolve` and `trex replay` as a user runs them."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

import trex
from controller import genome as genome_io
from tests.conftest import CTRL_C_ABLE, built, reap, wait_until
from trex.cli import main

SMALL = ["--population", "8", "--steps", "60", "--workers", "2"]


def history(path):
    with open(path / "history.csv") as f:
        return list(csv.DictReader(f))


def without_wall(rows):
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


def test_evolve_writes_the_run_folder_and_json(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["evolve", *SMALL, "--generations", "3", "--seed", "5", "--out", str(out),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("evaluations", "physics_steps", "wall_s", "best_fitness"):
        assert key in summary
    assert summary["evaluations"] == 8 + 7 + 7  # the elite keeps its fitness
    substeps = built("tail").morphology.physics_substeps
    assert summary["physics_steps"] == summary["evaluations"] * 60 * substeps
    rows = history(out)
    assert [int(r["generation"]) for r in rows] == [1, 2, 3]
    assert {"generation", "best", "mean", "std", "evaluations", "wall_s"} <= set(rows[0])
    assert (out / "fitness.png").read_bytes()[:4] == b"\x89PNG"
    _, meta = genome_io.load(out / "best.npz", model="tail")
    assert meta.fitness == pytest.approx(summary["best_fitness"]) and meta.seed == 5
    assert "population = 8" in (out / "config.toml").read_text()


@pytest.mark.parametrize("optimizer", ["rex", "cmaes"])
def test_resume_ends_exactly_like_an_uninterrupted_run(tmp_path, optimizer):
    whole, split = tmp_path / "whole", tmp_path / "split"
    args = [*SMALL, "--seed", "2", "--optimizer", optimizer]
    assert main(["evolve", *args, "--generations", "4", "--out", str(whole)]) == 0
    assert main(["evolve", *args, "--generations", "2", "--out", str(split)]) == 0
    assert main(["evolve", *args, "--generations", "4", "--out", str(split), "--resume"]) == 0
    assert without_wall(history(split)) == without_wall(history(whole))
    a, _ = genome_io.load(whole / "best.npz")
    b, _ = genome_io.load(split / "best.npz")
    np.testing.assert_array_equal(a, b)


def test_resume_refuses_a_different_run_and_a_corrupt_checkpoint(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["evolve", *SMALL, "--generations", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["evolve", *SMALL, "--generations", "2", "--out", str(out), "--resume",
                 "--model", "biped"]) == 2
    err = capsys.readouterr().err
    assert "model: run has 'tail', now 'biped'" in err and err.count("\n") == 1
    assert main(["evolve", *SMALL, "--generations", "2", "--out", str(out), "--resume",
                 "--mutation-rate", "0.3"]) == 2
    assert "ga.mutation_rate" in capsys.readouterr().err
    data = (out / "checkpoint.npz").read_bytes()
    (out / "checkpoint.npz").write_bytes(data[: len(data) // 2])
    assert main(["evolve", *SMALL, "--generations", "2", "--out", str(out), "--resume"]) == 2
    assert "corrupt or truncated checkpoint" in capsys.readouterr().err
    assert len(history(out)) == 1  # nothing was restarted or overwritten
    assert main(["evolve", *SMALL, "--generations", "2", "--out", str(out)]) == 2
    assert "already holds files" in capsys.readouterr().err


def test_resume_accepts_a_config_written_before_a_brain_field_existed(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["evolve", *SMALL, "--generations", "1", "--out", str(out)]) == 0
    full = tmp_path / "full.toml"
    full.write_text((out / "config.toml").read_text())
    old = [line for line in full.read_text().splitlines()
           if not line.startswith("mirror_right_turns")]
    assert len(old) < len(full.read_text().splitlines())
    (out / "config.toml").write_text("\n".join(old) + "\n")  # as an older version wrote it
    capsys.readouterr()
    assert main(["evolve", "--config", str(full), "--generations", "2", "--out", str(out),
                 "--resume"]) == 0, capsys.readouterr().err
    assert len(history(out)) == 2


@pytest.mark.parametrize("argv, needle", [
    (["--population", "2"], "--population must be between 4"),
    (["--steps", "0"], "--steps must be between 1"),
    (["--model", "raptor", "--generations", "1"], "choose one of"),
    (["--mutation-rate", "1.5", "--generations", "1"], "mutation rate must be in [0, 1]"),
    (["--workers", "0", "--generations", "1"], "--workers must be between 1"),
])
def test_bad_numbers_exit_2_with_one_line(tmp_path, argv, needle):
    r = subprocess.run([sys.executable, "-m", "trex.cli", "evolve", *argv, "--out",
                        str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert needle in r.stderr and r.stderr.count("\n") == 1


@pytest.mark.parametrize("sig, workers", [(signal.SIGINT, "1"), (signal.SIGTERM, "2")])
def test_ctrl_c_leaves_a_checkpoint_and_exits_cleanly(tmp_path, sig, workers):
    """Ctrl-C, or SIGTERM while the main thread waits on two lanes (sim/evaluator.py
    ends them at their next tick: tests/test_evaluator.py)."""
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "trex.cli", "evolve", "--population", "8", "--steps",
         "300", "--generations", "1000", "--workers", workers, "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **CTRL_C_ABLE)
    try:
        # Wait for the first generation's checkpoint (or the process dying early).
        assert wait_until(lambda: (out / "checkpoint.npz").exists() or proc.poll() is not None,
                          120), "no checkpoint within 120 s"
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        reap(proc)
    assert proc.returncode == 130
    assert "interrupted" in err and "--resume" in err and "Traceback" not in err
    done = len(history(out))
    assert done >= 1
    assert main(["evolve", "--population", "8", "--steps", "300", "--generations",
                 str(done + 1), "--workers", "1", "--out", str(out), "--resume"]) == 0
    assert len(history(out)) == done + 1


def test_replay_reproduces_the_evolved_fitness_and_renders(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["evolve", *SMALL, "--generations", "2", "--out", str(out)]) == 0
    capsys.readouterr()
    gif = tmp_path / "gait.gif"
    assert main(["replay", str(out / "best.npz"), "--model", "tail", "--json",
                 "--video", str(gif)]) == 0
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    _, meta = genome_io.load(out / "best.npz")
    assert rep["fitness"] == meta.fitness  # the same evaluator, bit for bit
    for key in ("forward_distance_m", "min_eye_distance_m", "final_eye_distance_m",
                "in_band_fraction", "fell", "term_heading", "term_pitch", "term_roll",
                "term_penalty"):
        assert key in rep
    assert gif.read_bytes()[:3] == b"GIF" and rep["video_frames"] == 31
    assert main(["replay", str(out / "best.npz"), "--model", "biped"]) == 2


def test_replay_refuses_a_missing_or_foreign_file(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "nope.npz")]) == 2
    assert "no such genome file" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    bad.write_text("hello")
    assert main(["replay", str(bad)]) == 2


@pytest.mark.skipif(os.environ.get("TREX_SKIP_RAY") == "1", reason="TREX_SKIP_RAY=1")
def test_ray_backend_matches_local(tmp_path):
    pytest.importorskip("ray")
    import ray

    from controller.brain import BrainConfig, brain_to_dict
    from sim.evaluator import EpisodeSpec, PopulationEvaluator
    from sim.objective import scores
    from sim.ray_backend import RayEvaluation
    from sim.scenario import build_worlds
    from tests.conftest import built
    from trex.scenarios import draw

    genomes = np.random.default_rng(3).uniform(-2, 2, (6, genome_io.N_GENES))
    b = built("tail")
    chosen = draw("robust", 2, 0, "evolve", 4)
    with PopulationEvaluator(b, BrainConfig(), EpisodeSpec(steps=90)) as ev:
        local = ev.evaluate(genomes)
        over = scores(ev, genomes, "paper", build_worlds(b.morphology, chosen, 1.0, "tail", 90),
                      "mean-std")
    from sim.objective import half_step

    with PopulationEvaluator(half_step(b), BrainConfig(), EpisodeSpec(steps=90)) as ev:
        over_half = scores(ev, genomes, "paper", build_worlds(b.morphology, chosen, 1.0, "tail",
                                                              90, substeps_factor=2), "mean-std")
    import signal

    def mine(*_):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, mine)  # as `trex evolve` installs its own
    try:
        remote = RayEvaluation("tail", 1.0, brain_to_dict(BrainConfig()), 90, False, num_cpus=2,
                               aggregate="mean-std")
        assert signal.getsignal(signal.SIGTERM) is mine  # ray.init did not take it over
        fitness, steps = remote(genomes)
        remote_over = remote(genomes, scenarios=[s.to_dict() for s in chosen])
        remote_half = remote(genomes, substeps_factor=2, scenarios=[s.to_dict() for s in chosen])
        fine = RayEvaluation("tail", 1.0, brain_to_dict(BrainConfig()), 90, False,
                             physics={"physics_substeps": 16})
        remote_fine, _ = fine(genomes[:2])
    finally:
        signal.signal(signal.SIGTERM, previous)
        ray.shutdown()
    np.testing.assert_array_equal(fitness, local.fitness)
    assert steps == local.physics_steps
    np.testing.assert_array_equal(remote_over[0], over[0])  # scenarios: the same scores
    assert remote_over[1] == over[1]
    np.testing.assert_array_equal(remote_half[0], over_half[0])  # the step check's too
    from sim.variants import build_variant

    with PopulationEvaluator(build_variant("tail", physics={"physics_substeps": 16}),
                             BrainConfig(), EpisodeSpec(steps=90)) as ev:
        np.testing.assert_array_equal(remote_fine, ev.evaluate(genomes[:2]).fitness)


def test_replay_renders_headless_without_mujoco_gl_set(tmp_path):
    """A user on a headless machine types the README's command with no MUJOCO_GL: trex
    picks EGL before MuJoCo is imported (it chooses its GL platform then)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")}
    gif = tmp_path / "gait.gif"
    r = subprocess.run([sys.executable, "-m", "trex.cli", "replay", "results/paper/tail/best.npz",
                        "--steps", "20", "--video", str(gif)], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert gif.read_bytes()[:3] == b"GIF"


def test_objective_weights_from_flags_land_in_the_run_config(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["evolve", *SMALL, "--generations", "1", "--objective", "gait",
                 "--objective-weight", "slip=10", "--objective-weight", "peak=5",
                 "--out", str(out)]) == 0
    cfg = trex.config_from_dict(trex.load_config(out / "config.toml"))
    assert cfg.objective_weights == {"slip": 10.0, "peak": 5.0}


@pytest.mark.parametrize("argv, needle", [
    (["--objective", "gait", "--objective-weight", "slip"], "give NAME=NUMBER"),
    (["--objective", "gait", "--objective-weight", "grip=2"], "unknown shortfall 'grip'"),
    (["--objective-weight", "slip=2"], "objective paper has none"),
])
def test_bad_objective_weights_exit_2_in_one_line(tmp_path, capsys, argv, needle):
    assert main(["evolve", *SMALL, "--generations", "1", *argv,
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err


def test_a_runs_own_physics_is_recorded_and_replayed(tmp_path, capsys):
    """`--physics` sets the model's physics for the run; the genome records it, and replay,
    evaluate and `trex genome` rebuild that physics from the file alone."""
    out = tmp_path / "run"
    assert main(["evolve", *SMALL, "--generations", "2", "--physics", "physics_substeps=16",
                 "--physics", "impratio=10", "--physics", "contact_solref=[0.03, 1]",
                 "--out", str(out)]) == 0
    own = {"physics_substeps": 16, "impratio": 10.0, "contact_solref": [0.03, 1.0]}
    assert trex.config_from_dict(trex.load_config(out / "config.toml")).physics == own
    genes, meta = genome_io.load(out / "best.npz")
    assert meta.extra["physics"] == own
    capsys.readouterr()
    assert main(["replay", str(out / "best.npz"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rep["fitness"] == meta.fitness  # replayed on the physics it was evolved on
    assert rep["timestep_s"] == pytest.approx(1 / 960) and rep["impratio"] == 10.0
    from controller.brain import BrainConfig
    from sim.evaluator import EpisodeSpec, PopulationEvaluator

    with PopulationEvaluator(built("tail"), BrainConfig(), EpisodeSpec(steps=60)) as ev:
        assert ev.evaluate(genes[None]).fitness[0] != meta.fitness  # it would differ
    assert main(["evaluate", str(out / "best.npz"), "--scenarios", "paper", "--episodes",
                 "1", "--json"]) == 0
    row = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["rows"][0]
    assert row["fitness"] == pytest.approx(meta.fitness, rel=1e-12)
    assert main(["genome", str(out / "best.npz")]) == 0
    assert "physics: physics_substeps 16, impratio 10.0, contact_solref [0.03, 1.0]" in \
        capsys.readouterr().out
    plain = tmp_path / "plain.npz"  # the same genes, the record of its physics dropped
    meta.extra = {k: v for k, v in meta.extra.items() if k != "physics"}
    genome_io.save(plain, genes, meta)
    assert trex.torque_report(out / "best.npz") != trex.torque_report(plain)


@pytest.mark.parametrize("argv, needle", [
    (["--physics", "impratio"], "give FIELD=VALUE"),
    (["--physics", "grip=2"], "physics: unknown setting 'grip'"),
    (["--physics", "impratio=0.5"], "physics.impratio must be a number in [1, 100]"),
    (["--physics", "physics_substeps=2.5"], "physics.physics_substeps must be a whole number"),
    (["--physics", "contact_solref=[0.03]"], "physics.contact_solref must be [time constant"),
    (["--physics", "contact_solref=[0.0001, 1]"], "physics.contact_solref must be [time"),
    (["--physics", "contact_solref=[0.003, 1]"], "is under two physics steps"),
    (["--physics", "physics_substeps=" + "9" * 400], "must be a number in [4, 64]"),
])
def test_bad_physics_exits_2_in_one_line(tmp_path, capsys, argv, needle):
    assert main(["evolve", *SMALL, "--generations", "1", *argv,
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err
    assert not (tmp_path / "x").exists()


def test_a_genome_with_a_bad_physics_record_is_refused(tmp_path, capsys):
    genes, meta = genome_io.load("results/paper/tail/best.npz")
    bad = tmp_path / "bad.npz"
    meta.extra = {**meta.extra, "physics": {"physics_substeps": 0}}
    genome_io.save(bad, genes, meta)
    assert main(["replay", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "extra.physics.physics_substeps must be a number in [4, 64]" in err, err
    assert err.count("\n") == 1


def test_a_runs_physics_is_its_identity_and_its_own_values_are_no_change(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["evolve", *SMALL, "--generations", "1", "--physics", "physics_substeps=8",
                 "--out", str(out)]) == 0  # the tail model's own 8: no physics of its own
    _, meta = genome_io.load(out / "best.npz")
    assert "physics" not in meta.extra
    capsys.readouterr()
    assert main(["evolve", "--out", str(out), "--resume", "--generations", "2",
                 "--physics", "impratio=10"]) == 2
    err = capsys.readouterr().err
    assert "impratio" in err and err.count("\n") == 1, err


def test_servo_params_refuse_a_genome_with_its_own_physics(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["evolve", "--model", "rig", "--population", "4", "--steps", "30",
                 "--generations", "1", "--physics", "physics_substeps=12",
                 "--out", str(out)]) == 0
    params = tmp_path / "servo.json"
    assert main(["identify", "--print-defaults", "xl430", "--out", str(params)]) == 0
    capsys.readouterr()
    for argv in (["replay", str(out / "best.npz")],
                 ["evaluate", str(out / "best.npz"), "--episodes", "1"]):
        assert main([*argv, "--servo-params", str(params)]) == 2
        err = capsys.readouterr().err
        assert "cannot be combined" in err and err.count("\n") == 1, err
    assert main(["evolve", "--model", "rig", "--population", "4", "--steps", "30",
                 "--generations", "1", "--physics", "target_timeconst_s=0.02",
                 "--out", str(tmp_path / "x")]) == 2
    assert "own loop" in capsys.readouterr().err
    assert main(["model", "--model", "rig", "--physics", "target_timeconst_s=0.02"]) == 2
    assert "own loop" in capsys.readouterr().err
