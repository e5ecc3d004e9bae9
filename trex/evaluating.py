"""`trex evaluate`: a genome on many scenarios it never saw; its success rate (issue 15).

Success (issue 15, item 4): the final eye distance within 1.5 m (× the model's scale) of
that scenario's destination, never fallen by the contact rule, the torso centre inside its
height band for ≥ 95 % of the ticks, and a final |pitch| ≤ 20°. The rate comes with a 95 %
Wilson interval. Each scenario is its own model (sim/builder.py with the scenario's body,
ground and destination); scenarios run two at a time on threads (MuJoCo steps without the
GIL).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from controller.errors import ConfigError
from trex.genomes import MAX_RECORDED_STEPS, read_genome
from trex.scenarios import Scenario, scenarios

ARRIVAL_M = 1.5
IN_BAND = 0.95
PITCH_DEG = 20.0
MAX_EPISODES = 100_000


@dataclass
class EvaluationReport:
    genome: str
    model: str
    scenarios: str
    seed: int
    episodes: int
    successes: int
    success_rate: float
    success_interval_95: tuple[float, float]
    median_arrival_s: float | None
    rows: list[dict[str, Any]] = field(default_factory=list)
    steps: int | None = None  # each episode's ticks
    model_file: str | None = None  # the user's MJCF it ran on, if not the built-in model

    def to_dict(self) -> dict[str, Any]:
        return {"genome": self.genome, "model": self.model, "scenarios": self.scenarios,
                "seed": self.seed, "episodes": self.episodes, "successes": self.successes,
                "success_rate": self.success_rate,
                "success_interval_95": list(self.success_interval_95),
                "median_arrival_s": self.median_arrival_s, "steps": self.steps,
                "model_file": self.model_file,
                "by_side": self.by_side(), "rows": self.rows}

    def by_side(self) -> dict[str, dict[str, int]]:
        """Episodes, successes and falls by where the goal lay from the start's facing:
        `left`, `ahead` (within ±AHEAD_DEG) or `right`. A gait that steers one way better
        than the other shows here first (docs/controller.md, "Mirrored turns")."""
        out = {side: {"episodes": 0, "successes": 0, "fell": 0}
               for side in ("left", "ahead", "right")}
        for r in self.rows:
            s = r["scenario"]
            side = goal_side(float(s["bearing_deg"]) - float(s["start_heading_deg"]))
            out[side]["episodes"] += 1
            out[side]["successes"] += bool(r["success"])
            out[side]["fell"] += bool(r["fell"])
        return out


AHEAD_DEG = 5.0


def goal_side(relative_bearing_deg: float) -> str:
    """`left`, `ahead` or `right`: a bearing from the facing, degrees, + to the left."""
    b = (relative_bearing_deg + 180.0) % 360.0 - 180.0
    return "ahead" if abs(b) <= AHEAD_DEG else "left" if b > 0 else "right"


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def _rows(r, steps: int, scale: float, chosen: list[Scenario]) -> list[dict[str, Any]]:
    from sim.replay import report

    keys = ("fitness", "forward_distance_m", "min_eye_distance_m", "final_eye_distance_m",
            "in_band_fraction", "fell", "fell_time_s", "final_pitch_deg")
    out = []
    for i, s in enumerate(chosen):
        rep = report(r, steps, i)
        success = (rep["final_eye_distance_m"] is not None
                   and rep["final_eye_distance_m"] <= ARRIVAL_M * scale
                   and not rep["fell"] and rep["in_band_fraction"] >= IN_BAND
                   and abs(rep["final_pitch_deg"] or 180.0) <= PITCH_DEG)
        out.append({"scenario": s.to_dict(), "success": bool(success),
                    **{k: rep[k] for k in keys},
                    "arrival_time_s": rep["gait"]["arrival_time_s"],
                    "distance_m": float(r.gait.distance_m[i]),
                    # What touched the ground first, and when (None: never): a fall's cause.
                    "body_touch_time_s": rep["contacts"]["body_touch_time_s"],
                    "tail_touch_time_s": rep["contacts"]["tail_touch_time_s"],
                    # the gait's figures in this world, as `trex replay --json` gives them
                    "gait": rep["gait"]})
    return out


def evaluate(genome: str | os.PathLike[str], model: str | None = None,
             scenarios_spec: str = "paper", episodes: int = 100, seed: int = 0,
             workers: int = 2, servo_params: str | os.PathLike[str] | None = None,
             plot: str | os.PathLike[str] | None = None,
             steps: int | None = None,
             model_file: str | os.PathLike[str] | None = None) -> EvaluationReport:
    """Run `genome` on `episodes` scenarios of `scenarios_spec` (a set name or a TOML file)
    drawn with `seed`; the success rate and one row per scenario. `servo_params` (a rig
    genome): the rig's servos from that parameter file. `plot`: a PNG of the first 20
    episodes' paths seen from above (trex/path_plot.py). `steps`: each episode's length in
    ticks (default: the genome's own, the episode it was evolved on). `model_file`: a user's
    MJCF (as `trex model --export` writes it) instead of the built-in model, each scenario
    applied to the file's own numbers (sim/file_scenario.py)."""
    from sim.builder import build_spec
    from sim.variants import morphology

    g = read_genome(genome)
    if model is not None:
        morphology(model)  # an unknown model is named as such
    name = g.model if model is None else model
    if name != g.model:
        raise ConfigError(f"{genome}: genome was evolved for model {g.model!r}, not {name!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be a whole number ≥ 0, got {seed!r}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not \
            1 <= episodes <= MAX_EPISODES:
        raise ConfigError(f"episodes must be a whole number from 1 to {MAX_EPISODES}, got "
                          f"{episodes!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 64:
        raise ConfigError(f"workers must be a whole number from 1 to 64, got {workers!r}")
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int)
                              or not 1 <= steps <= MAX_RECORDED_STEPS):
        raise ConfigError(f"steps must be a whole number of ticks from 1 to "
                          f"{MAX_RECORDED_STEPS}, got {steps!r}")
    if plot is not None and not str(plot).lower().endswith(".png"):
        raise ConfigError(f"plot {plot}: give a .png file name")
    if model_file is not None and servo_params is not None:
        raise ConfigError("servo_params sets the rig's servos: a rig genome, no model_file")
    chosen = scenarios(scenarios_spec, episodes, seed, "evaluate")
    base = g.morphology(name)
    if servo_params is not None:
        from trex.servos import read_parameters, rig_actuator

        if name != "rig":
            raise ConfigError(f"servo_params sets the rig's servos; the genome is for {name!r}")
        g.require_own_physics("servo_params")
        servo_model, params = read_parameters(servo_params)
        base = base.with_changes(servo=rig_actuator(servo_model, params))
    if steps is not None:
        g = replace(g, steps=steps)
    if model_file is not None:
        from sim.file_scenario import file_worlds
        from sim.model_file import load_model_file

        built = load_model_file(model_file, base, g.scale)
        worlds = file_worlds(model_file, built, chosen, g.steps)
    else:
        built = build_spec(base, scale=g.scale, name=name)
        worlds = None
    worlds, rows = episodes_on(built, g.vector, g.brain, g.steps, chosen, workers, worlds)
    if plot is not None:
        _plot(built, g, worlds, rows, f"{name}: {scenarios_spec} scenarios, seed {seed}", plot,
              workers)
    report = summarise(str(genome), name, scenarios_spec, seed, rows, g.steps)
    return report if model_file is None else replace(report, model_file=str(model_file))


def episodes_on(built, vector: np.ndarray, brain, steps: int, chosen: list[Scenario],
                workers: int = 2, worlds: list | None = None
                ) -> tuple[list, list[dict[str, Any]]]:
    """One genome (`vector`, driven by `brain`) on each scenario, on `built`'s body plan
    (or on `worlds`, the scenarios already built): the worlds and one row per scenario (its
    parameters, figures and success)."""
    from sim.evaluator import EpisodeSpec, PopulationEvaluator
    from sim.scenario import build_worlds

    if worlds is None:
        worlds = build_worlds(built.morphology, chosen, built.scale, built.spec.modelname,
                              steps)
    with PopulationEvaluator(built, brain, EpisodeSpec(steps=steps), workers) as ev:
        r = ev.evaluate(np.asarray(vector)[None], worlds)
    return worlds, _rows(r, steps, built.scale, chosen)


def summarise(genome: str, model: str, spec: str, seed: int, rows: list[dict[str, Any]],
              steps: int | None = None) -> EvaluationReport:
    k = sum(r["success"] for r in rows)
    arrivals = [r["arrival_time_s"] for r in rows if r["arrival_time_s"] is not None]
    return EvaluationReport(genome, model, spec, seed, len(rows), k, k / len(rows),
                            wilson(k, len(rows)),
                            float(np.median(arrivals)) if arrivals else None, rows, steps)


def _plot(built, g, worlds, rows, title: str, out, workers: int) -> None:
    """The first MAX_PATHS episodes again, recorded, drawn from above."""
    from sim.evaluator import EpisodeSpec, PopulationEvaluator
    from sim.readout import SensorLayout
    from trex.path_plot import MAX_PATHS, plot_paths

    n = min(MAX_PATHS, len(worlds))
    with PopulationEvaluator(built, g.brain, EpisodeSpec(steps=g.steps, record=True),
                             workers) as ev:
        ev.evaluate(g.vector[None], worlds[:n])
        rec = ev.last_recording
        assert rec is not None  # record=True
        sd = rec.sensordata  # (T + 1, n, nsd)
    eyes = SensorLayout.of(built.model, built.joint_names, built.destination).slices[
        "eyes_pos"]
    # the head: midway between the eyes, whose distance to the goal success is judged by
    paths = [sd[:, i, eyes].reshape(-1, 2, 3)[:, :, :2].mean(axis=1) for i in range(n)]
    paths = [p[np.all(np.isfinite(p), axis=1)] for p in paths]
    goals = np.array([w.built.destination[:2] for w in worlds[:n]])
    plot_paths(paths, goals, [r["success"] for r in rows[:n]], [r["fell"] for r in rows[:n]],
               ARRIVAL_M * built.scale, title, out)
