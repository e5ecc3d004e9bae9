"""The `trex` package as a script, a notebook or a test uses it (issue: one composition root)."""

from __future__ import annotations

import json
import sys

import pytest

import trex
from controller.errors import ConfigError, TrexError
from trex.cli import main

TAIL = "results/paper/tail/best.npz"


def test_the_documented_contract(tmp_path):
    r = trex.replay(TAIL, steps=600)
    assert r.to_dict()["steps"] == 600 and r.fitness == r.to_dict()["fitness"]
    with trex.emulate(model="tail") as chain:
        assert isinstance(chain.port, str) and chain.port.startswith("/dev/")
        assert isinstance(chain.calibration_path, str)
        d = trex.deploy(port=chain.port, genome=TAIL, calibration=chain.calibration_path,
                        duration_s=2.0)
        # more than half the 120 periods ran (not every tick overran; a busy machine skips some)
        assert d.ticks > 60
        assert d.final_torque == "off" and d.outcome == "completed"
        assert d.to_dict()["ticks"] == d.ticks
        calibration = chain.calibration_path
    assert not __import__("os").path.exists(calibration)  # its temporary folder is gone


def test_json_objects_are_the_reports_to_dict(capsys):
    assert main(["replay", TAIL, "--steps", "120", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == trex.replay(TAIL, steps=120).to_dict()


def test_library_errors_name_parameters_and_the_cli_names_flags(capsys):
    with pytest.raises(ConfigError, match=r"^duration_s must be"):
        trex.deploy("/nonexistent", TAIL, "rig.json", duration_s=-1)
    assert main(["deploy", "--port", "/nonexistent", "--genome", TAIL, "--calibration",
                 "rig.json", "--duration", "-1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("trex deploy: --duration must be") and err.count("\n") == 1
    with pytest.raises(ConfigError, match=r"^steps must be"):
        trex.replay(TAIL, steps=0)


def test_a_run_folder_reruns_from_its_config(tmp_path, capsys):
    first = trex.evolve({"population": 6, "generations": 2, "steps": 40, "seed": 3,
                         "workers": 1}, out=tmp_path / "a")
    again = trex.evolve(tmp_path / "a" / "config.toml", out=tmp_path / "b")
    assert again.best_fitness == first.best_fitness
    assert (tmp_path / "a" / "history.csv").read_text().splitlines()[1].split(",")[:4] == \
        (tmp_path / "b" / "history.csv").read_text().splitlines()[1].split(",")[:4]
    # The CLI: the file's settings, flags over them.
    assert main(["evolve", "--config", str(tmp_path / "a" / "config.toml"), "--generations",
                 "1", "--out", str(tmp_path / "c"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["generations"] == 1 and summary["evaluations"] == 6


def test_the_paper_preset_is_table_1():
    cfg = trex.config_from_dict(trex.PRESETS["paper"])
    assert (cfg.population, cfg.generations, cfg.steps) == (200, 600, 3000)
    assert cfg.ga["mutation_rate"] == 0.1 and cfg.ga["selection_rate"] == 0.1


@pytest.mark.parametrize("text, needle", [
    ("populaton = 8\n", "unknown key 'populaton'"),
    ("population = 'many'\n", "population must be a int"),
    ("population = 2\n", "population must be between 4"),
    ("[ga]\nmutation_rat = 0.1\n", "unknown key ga.mutation_rat"),
    ("[brain]\nt_r = 0\n", "brain.t_r must be above 0"),
    ("model = 'trex'\n", "unknown model 'trex'"),
    ("not toml at all [", "not a TOML configuration"),
])
def test_a_bad_config_gets_one_line_naming_the_key(tmp_path, capsys, text, needle):
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(TrexError, match=needle.replace("(", r"\(")):
        trex.evolve(path, out=tmp_path / "run")
    assert main(["evolve", "--config", str(path), "--out", str(tmp_path / "run2")]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1
    assert not (tmp_path / "run").exists() and not (tmp_path / "run2").exists()


def test_view_frames_the_animal_and_destination_and_runs_a_genome_live():
    """The viewer itself needs a display; a stand-in handle gets what MuJoCo's would."""
    import mujoco

    from trex.viewing import view

    class Handle:
        def __init__(self, model, data):
            self.cam, self.texts, self.synced = mujoco.MjvCamera(), [], 0

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return None

        def lock(self):
            import contextlib

            return contextlib.nullcontext()

        def is_running(self):
            return True

        def sync(self):
            self.synced += 1

        def set_texts(self, texts):
            self.texts.append(texts)

    handles = []

    def launch(model, data):
        handles.append(Handle(model, data))
        return handles[-1]

    assert view(TAIL, launch=launch, seconds=0.5) == 30
    h = handles[-1]
    assert h.cam.type == mujoco.mjtCamera.mjCAMERA_TRACKING and 1 <= h.synced <= 30
    _font, _grid, left, right = h.texts[-1]
    assert "E" in left.split("\n") and "rate_scale" in left and len(right.split("\n")) == 10
    view(None, model="biped", launch=launch, seconds=0.05)
    cam = handles[-1].cam
    assert cam.type == mujoco.mjtCamera.mjCAMERA_FREE and cam.lookat[0] > 5  # towards the goal
    assert cam.distance > 15


def test_view_without_display_is_one_line(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is Linux's")
    assert main(["view", TAIL]) == 2
    err = capsys.readouterr().err
    assert "no display" in err and err.count("\n") == 1
