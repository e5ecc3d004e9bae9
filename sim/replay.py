"""Re-simulate one genome, report its episode, and render it to a video."""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np

from controller.brain import CONTROL_DT, BrainConfig
from controller.errors import ConfigError
from sim.builder import BuiltModel
from sim.contacts import GROUPS
from sim.evaluator import STATE_SPEC, EpisodeResult, EpisodeSpec, PopulationEvaluator, Recording

VIDEO_FPS = 30


def replay(built: BuiltModel, genome: np.ndarray, brain: BrainConfig, steps: int,
           record: bool = False, fall_rule: str = "contact"
           ) -> tuple[EpisodeResult, Recording | None]:
    """One genome through the very evaluator evolution used, so E matches bit for bit."""
    spec = EpisodeSpec(steps=steps, record=record, fall_rule=fall_rule)
    with PopulationEvaluator(built, brain, spec) as ev:
        result = ev.evaluate(np.asarray(genome, dtype=float)[None, :])
        return result, ev.last_recording


def report(result: EpisodeResult, steps: int, i: int = 0) -> dict:
    """The JSON report of one replayed individual (row `i` of `result`)."""
    def num(v) -> float | None:
        v = float(v)
        return v if math.isfinite(v) else None

    out = {
        "steps": steps,
        "seconds": steps * CONTROL_DT,
        "fitness": num(result.fitness[i]),
        "forward_distance_m": num(result.forward_distance_m[i]),
        "min_eye_distance_m": num(result.min_eye_distance_m[i]),
        "final_eye_distance_m": num(result.final_eye_distance_m[i]),
        "in_band_fraction": num(result.in_band_fraction[i]),
        "fell": bool(result.fell[i]),
        "fell_time_s": num(result.fell_time_s[i]),
        "final_pitch_deg": num(np.degrees(result.final_pitch_rad[i])),
        "max_abs_pitch_deg": num(np.degrees(result.max_abs_pitch_rad[i])),
    }
    out.update({f"term_{k}": num(v[i]) for k, v in result.terms.items()})
    c = result.contacts
    total = float(c.vertical_impulse_n_s[i].sum())
    out["contacts"] = {
        "weight_share": {g: num(v / total) if total else None
                         for g, v in zip(GROUPS, c.vertical_impulse_n_s[i], strict=True)},
        "forward_impulse_n_s": {g: num(v) for g, v in zip(GROUPS, c.forward_impulse_n_s[i],
                                                            strict=True)},
        "peak_ground_force_n": num(c.peak_ground_force_n[i]),
        "body_touch_time_s": num(c.body_touch_time_s[i]),
        "tail_touch_time_s": num(c.tail_touch_time_s[i]),
    }
    out["gait"] = result.gait.row(i)
    return out


def render_video(built: BuiltModel, recording: Recording, path: str | os.PathLike[str],
                 width: int = 640, height: int = 360, camera: str = "track") -> int:
    """Render the recorded episode with MuJoCo's offscreen renderer; returns frame count."""
    import imageio.v2 as imageio

    from controller.atomic import atomic_path

    suffix = os.path.splitext(str(path))[1].lower()
    if suffix not in (".mp4", ".gif"):
        raise ConfigError(f"video {path}: use a .mp4 or .gif file name")
    model = built.model
    data = mujoco.MjData(model)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as e:  # no GL context: say how to get one
        raise ConfigError(f"cannot render offscreen ({e}); set MUJOCO_GL=egl (Mesa) or "
                          f"MUJOCO_GL=osmesa") from None
    every = max(1, round(60 / VIDEO_FPS))
    frames = []
    try:
        for state in recording.states[::every, 0]:
            if not np.all(np.isfinite(state)):
                break
            mujoco.mj_setState(model, data, state, STATE_SPEC)
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            frames.append(renderer.render().copy())
    finally:
        renderer.close()
    with atomic_path(path, suffix=suffix) as tmp:
        if suffix == ".gif":
            imageio.mimsave(tmp, frames, duration=1000 / VIDEO_FPS, loop=0)
        else:
            imageio.mimsave(tmp, frames, fps=VIDEO_FPS, macro_block_size=8)
    return len(frames)
