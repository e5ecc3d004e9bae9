"""`trex.replay`: re-simulate a genome file and report its episode (and render it)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

from controller.atomic import check_writable
from controller.errors import ConfigError
from trex.genomes import MAX_STEPS, read_genome

MAX_VIDEO_SIZE = (1920, 1080)
MAX_VIDEO_STEPS = 216_000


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
           size: tuple[int, int] | str = (640, 360)) -> ReplayReport:
    """Re-simulate `genome` through the evaluator evolution used (E matches bit for bit).

    `model` defaults to (and must equal) the genome's own; `steps` to its evolution's
    episode; `video` (.mp4 or .gif) renders the episode offscreen at `size`.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    from sim import replay as sim_replay
    from sim.variants import build_variant

    g = read_genome(genome)
    name = g.model if model is None else model
    if name != g.model:
        raise ConfigError(f"{genome}: genome was evolved for model {g.model!r}, not {name!r}; "
                          f"omit model or pass model={g.model!r}")
    built = build_variant(name, scale=g.scale)
    read_genome(genome, model=name, joint_names=built.joint_names)
    n = g.steps if steps is None else steps
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_STEPS:
        raise ConfigError(f"steps must be between 1 and {MAX_STEPS}, got {n}")
    width, height = parse_size(size) if isinstance(size, str) else size
    if video is not None:
        check_writable(video, "video", (".mp4", ".gif"))
        if n > MAX_VIDEO_STEPS:
            raise ConfigError(f"steps {n}: a video records every tick; at most "
                              f"{MAX_VIDEO_STEPS} (one hour)")
    result, rec = sim_replay.replay(built, g.vector, g.brain, n, record=video is not None)
    values = sim_replay.report(result, n)
    frames = None
    if video is not None and rec is not None:
        frames = sim_replay.render_video(built, rec, video, width, height)
    return ReplayReport(values, str(genome), name, None if video is None else str(video),
                        frames)
