"""`trex.replay`: re-simulate a genome file and report its episode (and render it)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

from controller.atomic import check_writable
from controller.errors import ConfigError
from trex.genomes import MAX_RECORDED_STEPS, MAX_STEPS, read_genome

MAX_VIDEO_SIZE = (1920, 1080)


@dataclass(frozen=True)
class ReplayReport:
    """One replayed episode; `to_dict()` is `trex replay --json`'s object."""

    values: dict[str, Any]  # the figures, by their JSON names (sim.replay.report)
    genome: str
    model: str
    video: str | None = None
    video_frames: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str) -> Any:
        # r.fitness, r.fell, r.min_eye_distance_m … read the figures directly.
        values = self.__dict__.get("values", {})
        if name in values:
            return values[name]
        raise AttributeError(name)

    def to_dict(self) -> dict[str, Any]:
        d = {**self.values, "genome": self.genome, "model": self.model, **self.extra}
        if self.video is not None:
            d["video_frames"], d["video"] = self.video_frames, self.video
        return d


def parse_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"size {text!r}: use WIDTHxHEIGHT, e.g. 640x360") from None
    if not (16 <= width <= MAX_VIDEO_SIZE[0] and 16 <= height <= MAX_VIDEO_SIZE[1]):
        raise ConfigError(f"size {text}: width 16–{MAX_VIDEO_SIZE[0]} and height "
                          f"16–{MAX_VIDEO_SIZE[1]}")
    return width, height


def replay(genome: str | os.PathLike[str], model: str | None = None, steps: int | None = None,
           video: str | os.PathLike[str] | None = None,
           size: tuple[int, int] | str = (640, 360),
           trajectory: str | os.PathLike[str] | None = None,
           model_file: str | os.PathLike[str] | None = None, audit: bool = False,
           fall_rule: str = "contact",
           gait_diagram: str | os.PathLike[str] | None = None,
           servo_params: str | os.PathLike[str] | None = None) -> ReplayReport:
    """Re-simulate `genome` through the evaluator evolution used (E matches bit for bit).

    `model` defaults to (and must equal) the genome's own; `model_file` replays on a
    user's MJCF instead (as `trex model --export` writes it: destination, timestep and all
    from the file, the band and weights from the genome's model); `steps` defaults to its
    evolution's episode; `video` (.mp4 or .gif) renders the episode offscreen at `size`;
    `trajectory` (.npz) writes every tick's state (`write_trajectory`). The report's
    "gait" holds the evaluator's gait figures (sim/gait.py); `audit` adds "gait_audit", the
    same figures re-computed contact by contact from the recording (sim/gait_metrics.py,
    about 1 ms a tick). `fall_rule` is the evaluator's ("contact", or "height", the
    paper's reading). `gait_diagram` (.png) draws when each foot carries weight and each
    sole's path (sim/gait_plot.py). `servo_params` (a rig genome only) sets the rig's servos
    from a parameter file (trex identify).
    """
    if fall_rule not in ("height", "contact"):
        raise ConfigError(f"fall_rule must be height or contact, got {fall_rule!r}")
    os.environ.setdefault("MUJOCO_GL", "egl")
    from sim import replay as sim_replay
    from sim.model_file import load_model_file

    g = read_genome(genome)
    name = g.model if model is None else model
    if name != g.model:
        raise ConfigError(f"{genome}: genome was evolved for model {g.model!r}, not {name!r}; "
                          f"omit model or pass model={g.model!r}")
    if servo_params is not None:
        if name != "rig" or model_file is not None:
            raise ConfigError("servo_params sets the rig's servos: a rig genome, no model_file")
        g.require_own_physics("servo_params")
        from trex.servos import rig_model

        built = rig_model(servo_params)
    elif model_file is not None:
        built = load_model_file(model_file, g.morphology(name), g.scale)
    else:
        built = g.build(name)
    g.require_joints(built.joint_names)
    n = g.steps if steps is None else steps
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_STEPS:
        raise ConfigError(f"steps must be between 1 and {MAX_STEPS}, got {n}")
    width, height = parse_size(size) if isinstance(size, str) else size
    for path, parameter, suffixes in ((video, "video", (".mp4", ".gif")),
                                      (trajectory, "trajectory", (".npz",)),
                                      (gait_diagram, "gait_diagram", (".png",))):
        if path is not None:
            check_writable(path, parameter, suffixes)
            if n > MAX_RECORDED_STEPS:
                raise ConfigError(f"steps {n}: a {parameter} records every tick; at most "
                                  f"{MAX_RECORDED_STEPS} (one hour)")
    record = audit or any(p is not None for p in (video, trajectory, gait_diagram))
    result, rec = sim_replay.replay(built, g.vector, g.brain, n, record=record,
                                    fall_rule=fall_rule)
    values = sim_replay.report(result, n)
    values["fall_rule"] = fall_rule
    # the physics it ran on: a genome's own (trex genome shows it) or a model file's
    values["timestep_s"] = float(built.model.opt.timestep)
    values["impratio"] = float(built.model.opt.impratio)
    frames = None
    extra: dict[str, Any] = {}
    if video is not None and rec is not None:
        frames = sim_replay.render_video(built, rec, video, width, height)
    if trajectory is not None and rec is not None:
        from pathlib import Path

        xml = (Path(model_file).read_text() if model_file is not None  # verbatim: what ran
               else built.spec.to_xml())
        write_trajectory(trajectory, built, rec, xml)
        extra["trajectory"] = str(trajectory)
    if gait_diagram is not None and rec is not None:
        from sim.gait_plot import gait_diagram as draw

        draw(built, rec.sensordata[:, 0], gait_diagram, title=f"{name}: {genome}")
        extra["gait_diagram"] = str(gait_diagram)
    if model_file is not None:
        extra["model_file"] = str(model_file)
    if audit and rec is not None:
        from sim.evaluator import STATE_SPEC
        from sim.gait_metrics import gait_metrics

        extra["gait_audit"] = gait_metrics(
            built, rec.states[:, 0], rec.sensordata[:, 0], rec.targets[:, 0], STATE_SPEC,
            fell_time_s=values["fell_time_s"])
    return ReplayReport(values, str(genome), name, None if video is None else str(video),
                        frames, extra)


def write_trajectory(path: str | os.PathLike[str], built: Any, rec: Any, xml: str) -> None:
    """Every tick's state as plain arrays (loadable with allow_pickle=False):

    time (T,), qpos (T, nq), qvel (T, nv), ctrl (T, nu) — the actuator inputs in force
    during the tick that starts at that row (the last row starts no tick: NaN) — with
    joint_names (the controller's leg joints), actuator_names (ctrl's columns: the leg
    joints', then the hip yaws' on a body with them), body_names and model_xml, the MJCF the
    replay ran:
    a --model-file verbatim, a built-in model as MuJoCo writes it (its writer rounds numbers
    to 6 significant digits, so a re-simulation from it agrees to about 1e-6, not bit for
    bit). T = ticks + 1: row 0 is the start, row k the state after k ticks.
    """
    import mujoco
    import numpy as np

    from controller.atomic import atomic_path

    m = built.model
    states = rec.states[:, 0, :]
    nq, nv = m.nq, m.nv
    ctrl = np.full((states.shape[0], m.nu), np.nan)
    ctrl[:-1] = rec.targets[:, 0, :]
    bodies = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) or f"body{i}"
              for i in range(m.nbody)]
    with atomic_path(path, suffix=".npz") as tmp, open(tmp, "wb") as f:
        np.savez(f, time=states[:, 0].copy(), qpos=states[:, 1:1 + nq].copy(),
                 qvel=states[:, 1 + nq:1 + nq + nv].copy(), ctrl=ctrl,
                 joint_names=np.array(built.joint_names), body_names=np.array(bodies),
                 actuator_names=np.array([m.actuator(i).name for i in range(m.nu)]),
                 model_xml=np.array(xml))
