"""The committed results still hold with the current code, and hold to their figures.

Each committed genome is replayed for its 50 s episode on the paper scenario: the robust
gaits (results/<model>/best.npz, evolved over scenarios, steering with the swing skew or the
hip yaw, issue 15),
the single-scenario ones (results/paper/<model>/best.npz, issue 14's run folders; the same
file is results/<model>/paper.npz), and the single-scenario gaits evolved with the knee
lead (results/knee-lead/<model>/, docs/controller.md "Knee timing"). E is its committed
replay.json's (bit for bit on the kind of CPU that recorded it; SAME_E across CPUs); it
never falls by the contact rule; its outcome belongs to the gait, not to the step
(closest and final eye distance agree within max(0.3 m, 10 %), and the fall verdict too,
at half the physics timestep: issue 14, item 1); and its gait meets the figures in
FIGURES. Those are issue 14's (item 6) where the gait meets them, else what it measured
when it was committed (marked "not yet"), so a change that makes a gait worse fails here
instead of silently.
"""

from __future__ import annotations

import json
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

import trex
from sim.builder import build_spec
from sim.evaluator import EpisodeSpec, PopulationEvaluator
from sim.objective import half_step
from sim.variants import morphology

RESULTS = Path(__file__).resolve().parents[1] / "results"
MODELS = ("tail", "biped", "anatomical")
FOLDERS = [f for m in MODELS for f in (m, f"paper/{m}", f"knee-lead/{m}", f"fine-physics/{m}",
                                       f"figures-first/{m}")
           if (RESULTS / f / "replay.json").is_file()]

Bounds = dict[str, tuple[float | None, float | None]]
# Issue 14, item 6: the figures of a walk to the goal, for a gait that meets all of them.
WALK: Bounds = {
    "min_eye_distance_m": (None, 1.5),
    "final_eye_distance_m": (None, 1.5),  # arrives and stays
    "abs_final_pitch_deg": (None, 20.0),
    "duty_factor_walking": (0.55, None),  # each foot down more than half the time …
    "feet_off_fraction": (None, 0.0),  # … and always one on the ground
    "slip_per_distance": (None, 0.10),
    "speed_until_arrival_m_s": (0.8, None),
    "peak_ground_force_bw": (None, 2.5),
}
# … and what carries the weight: the tail-support rule (it may rest on its tail, which never
# pushes it along, nor does any other part than the feet touch) or a biped's feet
TAIL_SUPPORT: Bounds = {"tail_share": (None, 0.25), "tail_push_n_s": (None, 0.0),
                        "head_neck_torso_share": (None, 0.0)}
FEET: Bounds = {"feet_share": (0.99, None)}

# folder -> figure -> (low, high); None: unbounded on that side. Issue 14's figure where the
# committed gait meets it; "not yet": what it measured when committed, a little slack.
FIGURES: dict[str, Bounds] = {
    "tail": {  # the robust tail: the figures-first walk with the held, filtered stop
        **WALK, **TAIL_SUPPORT,
        # over 50 s only just (−2.2 kN·s): standing, feet and tail squeeze against each other
        # (+54 kN·s from 12 s), so the walk itself is held too (docs/evolution.md)
        "tail_push_walking_n_s": (None, 0.0),
    },
    "biped": {  # the robust biped with the hip yaw (results/hip-yaw/biped, docs/evolution.md)
        **WALK, **FEET,
        "duty_factor_walking": (0.54, None),  # not yet: 0.55 (the right foot 0.543)
        "feet_off_fraction": (None, 0.01),  # not yet: 0 (on neither foot 0.7 % of the time)
        "slip_per_distance": (None, 0.11),  # not yet: ≤ 0.10 (0.109)
    },
    "paper/tail": {
        "tail_share": (None, 0.25),
        "tail_push_n_s": (None, 0.0),
        "head_neck_torso_share": (None, 0.0),
        "speed_until_arrival_m_s": (0.8, None),
        "min_eye_distance_m": (None, 1.5),
        "abs_final_pitch_deg": (None, 20.0),
        "slip_per_distance": (None, 0.26),  # not yet: ≤ 0.10
        "peak_ground_force_bw": (None, 3.9),  # not yet: ≤ 2.5
        "final_eye_distance_m": (None, 30.0),  # not yet: ≤ 1.5 (it walks on past the goal)
        "feet_off_fraction": (None, 0.32),  # not yet a walk: on neither foot 31 % of the time
    },
    "paper/biped": {
        "feet_share": (0.99, None),
        "feet_off_fraction": (None, 0.0),
        "abs_final_pitch_deg": (None, 20.0),
        "slip_per_distance": (None, 0.26),  # not yet: ≤ 0.10
        "speed_until_arrival_m_s": (0.30, None),  # not yet: ≥ 0.8
        "peak_ground_force_bw": (None, 2.6),  # not yet: ≤ 2.5
        "min_eye_distance_m": (None, 1.65),  # not yet: ≤ 1.5
        "final_eye_distance_m": (None, 5.5),  # not yet: ≤ 1.5
    },
    "paper/anatomical": {  # issue 14, item 4: the adducted body, `walk` objective
        "feet_share": (0.99, None),
        "tail_share": (None, 0.0),
        "abs_final_pitch_deg": (None, 20.0),
        "min_eye_distance_m": (None, 1.5),
        "final_eye_distance_m": (None, 1.5),  # 1.497 m: it arrives in the last 0.2 s
        "slip_per_distance": (None, 0.82),  # not yet: ≤ 0.10
        "speed_until_arrival_m_s": (0.19, None),  # not yet: ≥ 0.8
        "peak_ground_force_bw": (None, 4.7),  # not yet: ≤ 2.5
        "feet_off_fraction": (None, 0.09),  # not yet a walk: it hops, airborne 8.6 %
    },
    "knee-lead/tail": {  # the knee lead (docs/controller.md, "Knee timing"): a walk
        "tail_share": (None, 0.25),
        "tail_push_n_s": (None, 0.0),
        "head_neck_torso_share": (None, 0.0),
        "speed_until_arrival_m_s": (0.8, None),
        "min_eye_distance_m": (None, 1.5),
        "final_eye_distance_m": (None, 1.5),
        "abs_final_pitch_deg": (None, 20.0),
        "feet_off_fraction": (None, 0.0),  # a walk: always a foot on the ground …
        "duty_factor_walking": (0.55, None),  # … each down more than half the time
        "slip_per_distance": (None, 0.16),  # not yet: ≤ 0.10
        "peak_ground_force_bw": (None, 2.7),  # not yet: ≤ 2.5
    },
    "fine-physics/tail": {  # the knee-lead walk on its own physics (docs/evolution.md,
        # "A fourth and fifth stage"): every one of issue 14's figures, none "not yet"
        **WALK, **TAIL_SUPPORT,
        # the whole episode's net includes the standing tail's preload, whose sign follows
        # the contact settings (the audit there); while walking it brakes in every variant
        "tail_push_walking_n_s": (None, 0.0),
    },
    "figures-first/biped": {  # softer actuators, a short start ramp, a stronger pitch-rate
        # reflex (docs/evolution.md, "The biped on softer actuators"): issue 14's figures
        **WALK, **FEET,
        "feet_off_fraction": (None, 0.01),  # not yet: 0 (on neither foot 0.4 % of the time)
    },
    "knee-lead/anatomical": {  # the knee lead: a limping walk (docs/evolution.md)
        "feet_share": (0.99, None),
        "tail_share": (None, 0.0),
        "abs_final_pitch_deg": (None, 20.0),
        "speed_until_arrival_m_s": (0.8, None),
        "min_eye_distance_m": (None, 1.5),
        "final_eye_distance_m": (None, 1.5),
        "feet_off_fraction": (None, 0.0),
        "duty_factor_walking": (0.55, None),
        "slip_per_distance": (None, 0.27),  # not yet: ≤ 0.10
        "peak_ground_force_bw": (None, 3.9),  # not yet: ≤ 2.5
    },
    "knee-lead/biped": {  # the knee lead and the arrival reflex: it arrives and stays
        "feet_share": (0.99, None),
        "abs_final_pitch_deg": (None, 20.0),
        "min_eye_distance_m": (None, 1.5),
        "final_eye_distance_m": (None, 1.5),
        "feet_off_fraction": (None, 0.0),
        "duty_factor_walking": (0.55, None),
        "speed_until_arrival_m_s": (0.6, None),  # not yet: ≥ 0.8
        "slip_per_distance": (None, 0.31),  # not yet: ≤ 0.10
        "peak_ground_force_bw": (None, 2.75),  # not yet: ≤ 2.5
    },
}
# Does the closest eye distance agree at half the step? The single-scenario tail gait's
# path drifts 0.9 m further from the goal at 1/960 s (not yet); its fall verdict and final
# distance agree.
CLOSEST_AGREES = {"tail": True, "biped": True, "paper/tail": False, "paper/biped": True,
                  "paper/anatomical": True, "knee-lead/tail": True,
                  "knee-lead/anatomical": True, "knee-lead/biped": True,
                  "fine-physics/tail": True, "figures-first/biped": True}


# E is bit for bit on the kind of machine that recorded it (tests/test_evolve_cli.py holds
# that within one run). Across CPUs, MuJoCo's and OpenBLAS's code paths for other
# instruction sets (AVX-512 against AVX2) round differently: the results committed
# before 2026-12-18 replay 1e-9 to 4e-9 relative off on an AVX2-only AMD EPYC. Any change
# to the controller or physics moves E far more than this.
SAME_E = 1e-7


def agree(a: float, b: float) -> bool:
    return abs(a - b) <= max(0.3, 0.1 * max(a, b))


def _episode(folder: str, half: bool) -> dict:
    """The committed genome's paper-scenario episode: its replay, or at half the step its
    outcome (fell, final and closest eye distance)."""
    path = RESULTS / folder / "best.npz"
    if not half:
        return trex.replay(path).to_dict()
    model = _model(folder)
    g = trex.read_genome(path, model=model)
    built = half_step(g.build())  # on the genome's own physics, if it records one
    with PopulationEvaluator(built, g.brain, EpisodeSpec(steps=g.steps)) as ev:
        r = ev.evaluate(g.vector[None])
    return {"fell": bool(r.fell[0]), "final_eye_distance_m": float(r.final_eye_distance_m[0]),
            "min_eye_distance_m": float(r.min_eye_distance_m[0])}


_EPISODES: dict[tuple[str, bool], dict] = {}


@pytest.fixture(scope="module")
def episodes(request) -> dict[tuple[str, bool], dict]:
    """Every 50 s episode this session's tests ask for, run once, two processes at a time:
    they are most of the suite's time, and independent. Spawned, not forked: a fork of a
    process whose MuJoCo threads have run may hang."""
    wanted = sorted({(item.callspec.params["committed"], half)
                     for item in request.session.items
                     if "committed" in getattr(getattr(item, "callspec", None), "params", {})
                     for half in (False, True)} - set(_EPISODES))
    if wanted:
        with ProcessPoolExecutor(max_workers=min(2, os.cpu_count() or 1),
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            folders, halves = zip(*wanted, strict=True)
            _EPISODES.update(zip(wanted, pool.map(_episode, folders, halves), strict=True))
    return _EPISODES


@pytest.fixture(scope="module", params=FOLDERS)
def committed(request, episodes):
    folder = request.param
    return folder, RESULTS / folder / "best.npz", episodes[(folder, False)]


def _model(folder: str) -> str:
    return folder.rsplit("/", 1)[-1]


def test_replays_bit_for_bit(committed):
    folder, path, rep = committed
    saved = json.loads((RESULTS / folder / "replay.json").read_text())
    assert trex.read_genome(path, model=_model(folder)).steps == 3000  # the paper's 50 s
    assert rep["fitness"] == pytest.approx(saved["fitness"], rel=SAME_E)


@pytest.mark.parametrize("model", [m for m in MODELS if (RESULTS / m / "paper.npz").is_file()])
def test_the_single_scenario_genome_sits_beside_the_robust_one(model):
    """issue 15: the robust gait is results/<model>/best.npz, the paper's is paper.npz."""
    paper = (RESULTS / model / "paper.npz").read_bytes()
    assert paper == (RESULTS / "paper" / model / "best.npz").read_bytes()
    assert (RESULTS / model / "best.npz").read_bytes() != paper
    brain = trex.read_genome(RESULTS / model / "best.npz").brain
    assert brain.steer_gain or brain.yaw_gain  # it steers: the swing skew or the hip yaw


def test_never_falls_and_the_outcome_belongs_to_the_gait(committed, episodes):
    folder, _path, rep = committed
    assert not rep["fell"], rep["fell_time_s"]
    half = episodes[(folder, True)]
    assert half["fell"] == rep["fell"]
    assert agree(half["final_eye_distance_m"], rep["final_eye_distance_m"])
    closest = half["min_eye_distance_m"]
    if CLOSEST_AGREES[folder]:
        assert agree(closest, rep["min_eye_distance_m"])
    else:  # not yet: hold it to what it measured (0.87 m vs 1.79 m)
        assert abs(closest - rep["min_eye_distance_m"]) <= 1.0


def test_the_gait_holds_its_figures(committed):
    folder, _path, rep = committed
    g = rep["gait"]
    values = {
        "feet_share": g["vertical_impulse_share"]["feet"],
        "tail_share": g["vertical_impulse_share"]["tail"],
        "head_neck_torso_share": g["vertical_impulse_share"]["head_neck_torso"],
        "tail_push_n_s": g["net_horizontal_impulse_n_s"]["tail"],
        "tail_push_walking_n_s": g["net_horizontal_impulse_walking_n_s"]["tail"],
        "slip_per_distance": g["foot_slip_per_distance"],
        "speed_until_arrival_m_s": g["speed_until_arrival_m_s"],
        "peak_ground_force_bw": g["peak_ground_force_bw"],
        "min_eye_distance_m": rep["min_eye_distance_m"],
        "final_eye_distance_m": rep["final_eye_distance_m"],
        "abs_final_pitch_deg": abs(rep["final_pitch_deg"]),
        "feet_off_fraction": g["feet_off_fraction"],
        "duty_factor_walking": min(g["duty_factor_walking"].values()),
    }
    for name, (lo, hi) in FIGURES[folder].items():
        v = values[name]
        assert v is not None, name
        assert lo is None or v >= lo, (name, v)
        assert hi is None or v <= hi, (name, v)


@pytest.mark.parametrize("folder", sorted(str(p.parent.relative_to(RESULTS))
                                          for p in RESULTS.glob("**/config.toml")))
def test_committed_run_folders_rerun_from_their_config(folder):
    """`trex evolve --config results/<run>/config.toml` is the run: its config loads, and the
    genome it wrote says the same model, steps and brain."""
    cfg = trex.config_from_dict(trex.load_config(RESULTS / folder / "config.toml"))
    g = trex.read_genome(RESULTS / folder / "best.npz")
    assert (g.model, g.steps, g.scale) == (cfg.model, cfg.steps, cfg.scale)
    assert g.brain == cfg.brain_config()
    assert g.physics == cfg.physics


def test_the_first_results_replay_bit_for_bit_on_their_own_physics():
    """results/first/: the first committed gaits, on the physics they were evolved under."""
    from sim.morphology import FIRST_PHYSICS

    for model in ("tail", "biped"):
        path = RESULTS / "first" / model / "best.npz"
        g = trex.read_genome(path, model=model)
        m = morphology(model).with_changes(**FIRST_PHYSICS)
        with PopulationEvaluator(build_spec(m, name=model), g.brain,
                                 EpisodeSpec(steps=g.steps, fall_rule="height")) as ev:
            r = ev.evaluate(g.vector[None])
        assert float(r.fitness[0]) == pytest.approx(g.meta.fitness, rel=SAME_E)


@pytest.mark.parametrize("stage", sorted(
    str(p.relative_to(RESULTS)) for p in RESULTS.glob("**/*.toml")
    if p.name != "config.toml" and p.with_suffix(".npz").is_file()))
def test_earlier_stages_rerun_from_their_config(stage):
    """An earlier stage kept beside a run folder (`init.toml` → `init.npz`, `stage4.toml`
    → `stage4.npz`) is a run as well: its config loads and names the genome's body."""
    cfg = trex.config_from_dict(trex.load_config(RESULTS / stage))
    g = trex.read_genome((RESULTS / stage).with_suffix(".npz"))
    assert (g.model, g.steps, g.scale) == (cfg.model, cfg.steps, cfg.scale)
    assert g.brain == cfg.brain_config()
    assert g.physics == cfg.physics
