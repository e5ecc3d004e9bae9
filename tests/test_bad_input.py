"""Every bad input gets one line and exit 2: property tests over files and flags.

Valid genomes, calibrations, checkpoints and configs are mutated field by field, and every
command gets random values for its flags. Each case must end in exit 0, or in exit 2 with
one line on stderr and no traceback — never exit 1 — and must leave the files it was given
unchanged. The draws are derandomised (tests/conftest.py); `HYPOTHESIS_PROFILE=explore`
draws fresh ones. README: how many cases run and what they found.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from trex.cli import main
from trex.models import calibration_for_model

ROOT = Path(__file__).resolve().parents[1]
TAIL = ROOT / "results" / "paper" / "tail" / "best.npz"
CASES = settings(max_examples=80, deadline=None,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# Values that break naive code: wrong types, non-finite and huge numbers, empty things.
NASTY = st.one_of(
    st.none(), st.booleans(), st.sampled_from([0, -1, 1, 3, 2**63, -(2**70)]),
    st.sampled_from([0.0, -0.0, -1.0, 1e-300, 1e300, float("nan"), float("inf"),
                     float("-inf"), 0.5, 1e9]),
    st.sampled_from(["", "x", "tail", "many", "1", "nan", "\x00"]),
    st.sampled_from([[], [1, 2], ["left_hip"], {}, {"a": 1}, [[[[]]]]]),
)
INTS = st.sampled_from(["", "0", "-1", "3", "4", "2147483648", "99999999999999999999",
                        "1e3", "nan", "abc", "1.5", "-5"])
FLOATS = st.sampled_from(["", "0", "-0", "-1", "nan", "inf", "-inf", "1e300", "1e-300",
                          "abc", "0.5", "1e9", "2"])
PHYSICS = st.sampled_from(["", "=", "hip_yaw", "hip_yaw=1", "hip_yaw=true", "impratio=-1",
                           "impratio=nan", "physics_substeps=0", "contact_solref=[0.001, 1]",
                           "contact_solref=[1]", "bogus=1", "impratio=1e9"])
NAMES = st.sampled_from(["", "tail", "biped", "rig", "trex", "TAIL", "tail "])


def run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse's own exits
            code = int(e.code or 0)
    return code, out.getvalue(), err.getvalue()


def check(argv: list[str], inputs: list[Path] = ()) -> int:
    before = {p: p.read_bytes() for p in inputs if p.is_file()}
    code, _out, err = run(argv)
    assert code in (0, 2), (argv, code, err)
    if code == 2:
        assert err.count("\n") == 1 and "Traceback" not in err, (argv, err)
    for p, data in before.items():
        assert p.read_bytes() == data, f"{p} changed"
    return code


@pytest.fixture(scope="module")
def folder():
    with tempfile.TemporaryDirectory(prefix="trex-bad-") as d:
        yield Path(d)


def genome_parts() -> tuple[np.ndarray, dict]:
    with np.load(TAIL, allow_pickle=False) as z:
        return np.asarray(z["genome"]), json.loads(str(z["meta"]))


def write_genome(path: Path, vector: np.ndarray, meta: object) -> None:
    with open(path, "wb") as f:
        np.savez(f, genome=vector, meta=np.array(json.dumps(meta, allow_nan=True)))


# -- files, field by field -------------------------------------------------------------
GENOME_FIELDS = ["model", "joint_names", "layout_version", "fitness", "seed", "extra",
                 "extra.scale", "extra.steps", "extra.brain", "extra.brain.t_r",
                 "extra.brain.t_a", "extra.brain.a", "extra.brain.dt", "extra.brain.hip_gain",
                 "extra.brain.outputs", "extra.brain.ranges", "extra.brain.unknown",
                 "extra.brain.ramp_s", "extra.brain.temperature", "extra.brain.knee_lead"]


def set_path(d: dict, dotted: str, value: object) -> None:
    *parents, last = dotted.split(".")
    for key in parents:
        if not isinstance(d.get(key), dict):
            d[key] = {}
        d = d[key]
    d[last] = value


@CASES
@given(field=st.sampled_from(GENOME_FIELDS), value=NASTY,
       command=st.sampled_from(["replay", "torque", "deploy", "parity"]))
def test_mutated_genome_metadata(folder, field, value, command):
    vector, meta = genome_parts()
    meta["extra"]["steps"] = 30  # a metadata still valid after the mutation replays briefly
    set_path(meta, field, value)
    g = folder / "mutated.npz"
    write_genome(g, vector, meta)
    argv = {"replay": ["replay", str(g), "--steps", "5"],
            "torque": ["calibrate", "--torque-report", str(g)],
            "deploy": ["deploy", "--port", "/nonexistent/port", "--genome", str(g),
                       "--calibration", str(folder / "none.json")],
            "parity": ["parity", "--genome", str(g), "--seconds", "0.5"]}[command]
    code = check(argv, [g])
    if command == "deploy":
        assert code == 2  # nothing can succeed without a port


@CASES
@given(kind=st.sampled_from(["scale", "nan", "big", "complex", "short", "bool", "empty",
                             "bytes", "npy", "folder", "text"]))
def test_broken_genome_files(folder, kind):
    vector, meta = genome_parts()
    g = folder / f"broken-{kind}.npz"
    if kind == "folder":
        g.mkdir(exist_ok=True)
    elif kind == "empty":
        g.write_bytes(b"")
    elif kind == "bytes":
        g.write_bytes(os.urandom(512))
    elif kind == "text":
        g.write_text("hello")
    elif kind == "npy":
        with open(g, "wb") as f:
            np.save(f, vector)
    else:
        v = {"scale": vector * 1e300, "nan": np.full_like(vector, np.nan),
             "big": vector + 10.0, "complex": vector.astype(complex), "short": vector[:3],
             "bool": vector > 0}[kind]
        write_genome(g, v, meta)
    assert check(["replay", str(g), "--steps", "5"], [g]) == 2


CALIBRATION_FIELDS = ["version", "rig_scale", "joints", "extra_key", "joints.0",
                      "joints.0.servo_id", "joints.0.servo_model", "joints.0.zero_ticks",
                      "joints.0.direction", "joints.0.min_ticks", "joints.0.max_ticks",
                      "joints.0.homing_offset", "joints.0.position_gains", "joints.0.joint",
                      "joints.0.typo"]


@CASES
@given(field=st.sampled_from(CALIBRATION_FIELDS), value=NASTY)
def test_mutated_calibration(folder, field, value):
    d = json.loads(calibration_for_model("tail").to_json())
    parts = field.split(".")
    if len(parts) == 1:
        d[parts[0]] = value
    elif len(parts) == 2:
        d["joints"][0] = value
    else:
        d["joints"][0][parts[2]] = value
    c = folder / "mutated.json"
    c.write_text(json.dumps(d, allow_nan=True))
    check(["calibrate", "--check", str(c)], [c])


def test_deeply_nested_calibration_and_config(folder):
    c = folder / "nested.json"
    c.write_text("[" * 100_000 + "]" * 100_000)
    assert check(["calibrate", "--check", str(c)], [c]) == 2
    t = folder / "nested.toml"
    t.write_text("a = " + "[" * 10_000 + "]" * 10_000 + "\n")
    assert check(["evolve", "--config", str(t), "--out", str(folder / "never")], [t]) == 2
    assert not (folder / "never").exists()


@pytest.fixture(scope="module")
def run_folder(folder):
    out = folder / "run"
    assert run(["evolve", "--population", "4", "--generations", "2", "--steps", "5",
                "--workers", "1", "--out", str(out)])[0] == 0
    return out


CHECKPOINT_FIELDS = ["meta", "meta.history", "meta.evaluations", "meta.physics_steps",
                     "meta.wall_s", "meta.best_fitness", "meta.history.0", "best_genome",
                     "opt_population", "opt_fitness", "opt_generation", "opt_rng",
                     "opt_config"]


@CASES
@given(field=st.sampled_from(CHECKPOINT_FIELDS), value=NASTY)
def test_mutated_checkpoint(folder, run_folder, field, value):
    out = folder / "resume"
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(run_folder, out)
    with np.load(out / "checkpoint.npz", allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    meta = json.loads(str(data["meta"]))
    if field == "meta":
        data["meta"] = np.array(json.dumps(value, allow_nan=True))
    elif field.startswith("meta.history."):
        meta["history"][0] = value
        data["meta"] = np.array(json.dumps(meta, allow_nan=True))
    elif field.startswith("meta."):
        meta[field[5:]] = value
        data["meta"] = np.array(json.dumps(meta, allow_nan=True))
    else:
        data[field] = np.array(json.dumps(value, allow_nan=True)) if isinstance(
            value, dict | list | str | type(None)) else np.asarray(value)
    with open(out / "checkpoint.npz", "wb") as f:
        np.savez(f, **data)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    code = check(["evolve", "--out", str(out), "--resume", "--generations", "3"])
    if code == 2:  # refused before anything was written
        assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before


CONFIG_KEYS = ["model", "scale", "optimizer", "seed", "early_stop", "backend", "unknown",
               "ga", "ga.mutation_rate", "ga.selection_rate", "ga.mutation_per",
               "ga.rank_scale", "ga.typo", "brain", "brain.t_r", "brain.a", "brain.outputs",
               "brain.ranges", "brain.typo"]


@CASES
@given(key=st.sampled_from(CONFIG_KEYS),
       value=NASTY.filter(lambda v: v is not None and v == v and v not in (float("inf"),
                                                                          float("-inf"))))
def test_mutated_config(folder, key, value):
    import tomli_w

    from trex.run_config import load_config

    cfg = load_config(ROOT / "results" / "paper" / "tail" / "config.toml")
    set_path(cfg, key, value)
    path = folder / "config.toml"
    try:
        path.write_text(tomli_w.dumps(cfg))
    except (TypeError, ValueError):
        return  # TOML cannot hold this value: nothing to read back
    out = folder / "from-config"
    shutil.rmtree(out, ignore_errors=True)
    # Flags keep the run tiny whatever the file says (flags override the file).
    check(["evolve", "--config", str(path), "--population", "4", "--generations", "1",
           "--steps", "5", "--workers", "1", "--out", str(out)], [path])


# -- flags of every command ------------------------------------------------------------
def command_cases(folder: Path) -> dict[str, tuple[list[str], dict[str, st.SearchStrategy]]]:
    cal = folder / "rig.json"
    calibration_for_model("tail").save(cal)
    paths = st.sampled_from(["", str(folder), str(folder / "missing" / "x"),
                             str(folder / "out.txt"), str(folder / "out.npz"),
                             str(folder / "out.json"), str(folder / "out.xml"),
                             str(folder / "out.png"), str(folder / "out.gif")])
    return {
        "model": (["model", "--model", "tail", "--json"],
                  {"--scale": FLOATS, "--model": NAMES, "--export": paths,
                   "--physics": PHYSICS}),
        "cpg": (["cpg", "--json"], {"--tr": FLOATS, "--ta": FLOATS, "--a": FLOATS,
                                    "--b": FLOATS, "--u": FLOATS, "--seconds": FLOATS,
                                    "--plot": paths}),
        "evolve": (["evolve", "--population", "4", "--generations", "1", "--steps", "5",
                    "--workers", "1"],
                   {"--population": INTS, "--generations": INTS, "--steps": INTS,
                    "--seed": INTS, "--workers": INTS, "--mutation-rate": FLOATS,
                    "--selection-rate": FLOATS, "--model": NAMES, "--config": paths,
                    "--address": st.sampled_from(["", "1.2.3.4:6379"]),
                    "--objective": st.sampled_from(["", "gait", "speed"]),
                    "--servo-params": paths,
                    "--scenarios": st.one_of(st.sampled_from(["", "goals", "windy"]), paths),
                    "--scenarios-per-genome": INTS,
                    "--scenario-aggregate": st.sampled_from(["", "mean", "median"]),
                    "--init": paths, "--init-spread": FLOATS}),
        "evaluate": (["evaluate", str(TAIL), "--episodes", "1", "--json"],
                     {"--episodes": st.sampled_from(["", "0", "-1", "1", "abc", "1e3",
                                                     "100001"]),
                      "--seed": INTS, "--workers": INTS, "--model": NAMES,
                      "--scenarios": st.one_of(st.sampled_from(["", "goals", "windy"]),
                                               paths),
                      "--plot": paths, "--servo-params": paths, "--steps": INTS}),
        "replay": (["replay", str(TAIL), "--steps", "5", "--json"],
                   {"--steps": INTS, "--model": NAMES, "--video": paths,
                    "--size": st.sampled_from(["", "0x0", "640x360", "16x16", "abcx",
                                               "99999x99999", "1x"]),
                    "--gait-diagram": paths, "--servo-params": paths,
                    "--fall-rule": st.sampled_from(["", "height", "maybe"])}),
        "emulate": (["emulate", "--model", "tail", "--seconds", "0.05"],
                    {"--servos": INTS, "--ids": st.sampled_from(["", "1,2", "a", "300",
                                                                 "1,1", "-1", "5"]),
                     "--faults": st.sampled_from(["garbage=1e8", "silent=nan", "delay=inf",
                                                  "drop@99", "x=1", ":", "@", "drop:2",
                                                  "crc:-1", "overload=1e10@1", "drop:0.1"]),
                     "--fault-seed": INTS, "--baud": INTS,
                     "--seconds": st.sampled_from(["", "0", "-1", "nan", "inf", "1e300",
                                                   "0.05"]),
                     "--write-calibration": paths,
                     "--plant": st.sampled_from(["", "servo", "pendulum", "twin", "x"]),
                     "--arm-mass": FLOATS, "--arm-length": FLOATS,
                     "--servo-params": paths}),
        "deploy": (["deploy", "--port", "/nonexistent/port", "--genome", str(TAIL),
                    "--calibration", str(cal)],
                   {"--duration": FLOATS, "--max-speed": FLOATS, "--baud": INTS,
                    "--body": st.sampled_from(["", "imu:", "twin", "twin:", "camera:0",
                                               "static", "imu:/nonexistent"]),
                    "--pose-stale": FLOATS, "--genome": paths, "--calibration": paths}),
        "calibrate": (["calibrate", "--port", "/nonexistent/port"],
                      {"--rig-scale": FLOATS, "--baud": INTS, "--out": paths,
                       "--check": paths, "--torque-report": paths,
                       "--ids": st.sampled_from(["", "1,2", "1,1", "x"]),
                       "--joints": st.sampled_from(["", "a,a", "a,b,c"])}),
        "parity": (["parity", "--genome", str(folder / "missing.npz")],
                   {"--seconds": FLOATS, "--max-speed": FLOATS, "--genome": paths,
                    "--servo-params": paths, "--truth-params": paths,
                    "--pose-stale": FLOATS}),
        "identify": (["identify", "--port", "/nonexistent/port", "--id", "1", "--arm-mass",
                      "0.2", "--arm-length", "0.1", "--out", str(folder / "fit.json")],
                     {"--arm-mass": FLOATS, "--arm-length": FLOATS, "--limit": FLOATS,
                      "--id": INTS, "--baud": INTS, "--out": paths,
                      "--print-defaults": st.sampled_from(["", "xl430", "ax12"])}),
        "view": (["view"], {"--model": NAMES, "--model-file": paths}),
        "genome": (["genome", str(TAIL)],
                   {"--set": st.sampled_from(["", "=", "brain.", "brain.a=", "brain.a=x",
                                              "brain.steer_gain=nan", "brain.dt=1e400",
                                              "brain.ranges.u_left=[1]", "brain.x.y=1",
                                              "brain.outputs=[\"u_left\"]",
                                              "brain.steer_gain=2", "genes.0=1",
                                              "brain.steer_gain=" + "9" * 400]),
                    "--out": paths}),
    }


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_flag_values_for_every_command(folder, data):
    cases = command_cases(folder)
    name = data.draw(st.sampled_from(sorted(cases)))
    base, flags = cases[name]
    chosen = data.draw(st.lists(st.sampled_from(sorted(flags)), min_size=1, max_size=3,
                                unique=True))
    argv = list(base)
    if name == "evolve":  # a fresh folder each time: never the default runs/ in the cwd
        argv += ["--out", tempfile.mkdtemp(prefix="evolve-", dir=folder) + "/run"]
    for flag in chosen:
        argv += [flag, data.draw(flags[flag])]
    display = os.environ.pop("DISPLAY", None), os.environ.pop("WAYLAND_DISPLAY", None)
    try:
        check(argv, [TAIL])
    finally:
        for key, value in zip(("DISPLAY", "WAYLAND_DISPLAY"), display, strict=True):
            if value is not None:
                os.environ[key] = value
