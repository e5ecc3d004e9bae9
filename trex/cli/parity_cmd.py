"""`trex parity`: sim vs hardware-in-the-loop on the rig twin (trex.parity)."""

from __future__ import annotations

import argparse
import json

FLAGS = {"seconds": "--seconds", "max_speed": "--max-speed", "clock": "--clock",
         "servo_params": "--servo-params", "truth_params": "--truth-params",
         "body": "--body", "camera": "--camera", "pose_stale_s": "--pose-stale"}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("parity", help="sim vs hardware-in-the-loop on the rig twin")
    p.add_argument("--genome", required=True)
    p.add_argument("--seconds", type=float, default=10.0, help="simulated time, [0.5, 600]")
    p.add_argument("--max-speed", type=float, default=6.0,
                   help="deployment slew limit, rad/s, (0, 20] (XL430 no-load speed ≈ 6)")
    p.add_argument("--clock", choices=("wall", "loop"), default="wall",
                   help="the twin's time: the wall clock, as a rig would (default), or the "
                        "control loop's deadlines, which leaves the host's timing out")
    p.add_argument("--servo-params", metavar="FILE.json",
                   help="the direct simulation's servos (default: the datasheet file)")
    p.add_argument("--truth-params", metavar="FILE.json",
                   help="the twin's servos, the stand-in for the real ones (default: the "
                        "same as the direct simulation's)")
    p.add_argument("--body", choices=("twin", "camera"), default="twin",
                   help="what the deployed controller sees: the twin's state (default) or "
                        "its rendered camera and AprilTags (adds localization figures)")
    p.add_argument("--camera", default="960x720@10", metavar="WxH@FPS",
                   help="with --body camera: the rendered camera (default 960x720@10)")
    p.add_argument("--pose-stale", type=float, default=None, metavar="S",
                   help="with --body camera: a pose older than S seconds is a safe stop, "
                        "as in deploy (default 0.5)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from trex.parity import parity

    r = parity(args.genome, seconds=args.seconds, max_speed=args.max_speed, clock=args.clock,
               servo_params=args.servo_params, truth_params=args.truth_params,
               body=args.body, camera=args.camera, pose_stale_s=args.pose_stale)
    print(f"joint RMS difference {r.joint_rms_deg:.2f}° (max {r.joint_max_deg:.2f}°) over "
          f"{r.ticks_compared} ticks; final torso positions "
          f"{r.final_body_difference_m * 100:.1f} cm apart")
    print(f"travelled {r.direct_travel_m * 100:.1f} cm directly, {r.twin_travel_m * 100:.1f} cm "
          f"on the twin; nearer eye ends {r.direct_final_eye_distance_m * 100:.1f} / "
          f"{r.twin_final_eye_distance_m * 100:.1f} cm from the destination")
    if r.localization_rms_m is not None:
        print(f"camera: localization RMS {r.localization_rms_m * 1000:.1f} mm (max "
              f"{(r.localization_max_m or 0) * 1000:.1f} mm), pose age p99 "
              f"{r.pose_age_p99_ms or 0:.0f} ms, {r.camera_fps or 0:.1f} frames/s")
    if args.json:
        print(json.dumps(r.to_dict()))
    return 0
