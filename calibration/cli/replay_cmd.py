"""`trex replay`: re-simulate one genome; report it, optionally as a video."""

from __future__ import annotations

import argparse
import json


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="re-simulate a genome and report its episode")
    p.add_argument("genome", help="a genome file (.npz), e.g. runs/…/best.npz")
    p.add_argument("--model", help="variant (default: the model the genome was evolved for)")
    p.add_argument("--steps", type=int, help="1/60 s steps (default: the evolution's episode)")
    p.add_argument("--video", metavar="FILE.mp4|.gif", help="render the episode offscreen")
    p.add_argument("--size", default="640x360", help="video frame size WxH")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from controller import genome as genome_io
    from controller.errors import ConfigError
    from sim.evolve import brain_from_dict
    from sim.replay import render_video, replay, report
    from sim.variants import build_variant

    vec, meta = genome_io.load(args.genome)
    model = args.model or meta.model
    if model != meta.model:
        raise ConfigError(f"{args.genome}: genome was evolved for model {meta.model!r}, not "
                          f"{model!r}; omit --model or pass --model {meta.model}")
    scale = float(meta.extra.get("scale", 1.0))
    built = build_variant(model, scale=scale)
    genome_io.load(args.genome, model=model, joint_names=built.joint_names)
    steps = args.steps if args.steps is not None else int(meta.extra.get("steps", 3000))
    if not 1 <= steps <= 10_000_000:
        raise ConfigError(f"--steps must be between 1 and 10000000, got {steps}")
    brain = brain_from_dict(meta.extra.get("brain", {}))
    result, rec = replay(built, vec, brain, steps, record=bool(args.video))
    out = report(result, steps)
    out["genome"] = args.genome
    out["model"] = model
    if args.video:
        try:
            width, height = (int(v) for v in args.size.lower().split("x"))
        except ValueError:
            raise ConfigError(f"--size {args.size!r}: use WIDTHxHEIGHT, e.g. 640x360") from None
        if not (16 <= width <= 1920 and 16 <= height <= 1080):
            raise ConfigError(f"--size {args.size}: width 16–1920 and height 16–1080")
        out["video_frames"] = render_video(built, rec, args.video, width, height)
        out["video"] = args.video
    if args.json:
        print(json.dumps(out))
    else:
        fell = f"fell at {out['fell_time_s']:.1f} s" if out["fell"] else "did not fall"
        print(f"{model}: E = {out['fitness']:.1f}; forward {out['forward_distance_m']:.2f} m; "
              f"closest eye-to-goal {out['min_eye_distance_m']:.2f} m, final "
              f"{out['final_eye_distance_m']:.2f} m; in band "
              f"{100 * out['in_band_fraction']:.1f} %; {fell}; torso pitch at the end "
              f"{out['final_pitch_deg']:.0f}° (max {out['max_abs_pitch_deg']:.0f}°)")
    return 0
