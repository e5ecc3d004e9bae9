"""`trex deploy`: run an evolved genome on a Dynamixel servo rig at 1/60 s (trex.deploy)."""

from __future__ import annotations

import argparse
import json
import sys

FLAGS = {"duration_s": "--duration", "max_speed": "--max-speed", "baud": "--baud",
         "body": "--body", "hold and dry_run": "--hold and --dry-run", "tags": "--tags",
         "camera_calibration": "--camera-calibration", "imu": "--imu",
         "pose_stale_s": "--pose-stale",
         "tags, camera_calibration and imu": "--tags, --camera-calibration and --imu",
         "tags and camera_calibration": "--tags and --camera-calibration"}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("deploy", help="run a genome on the servo rig (or the virtual chain)")
    p.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0 or a pty")
    p.add_argument("--genome", required=True, help="genome file (.npz)")
    p.add_argument("--calibration", required=True, help="calibration file (.json)")
    p.add_argument("--baud", type=int, default=1_000_000,
                   help="bus speed, an X-series rate: 9600, 57600, 115200, 1000000 (default), "
                        "2000000, 3000000, 4000000 or 4500000")
    p.add_argument("--duration", type=float, default=10.0, help="seconds to run, (0, 86400]")
    p.add_argument("--body", default="static",
                   help="static (default), imu:PORT, twin:PATH (the body line of "
                        "'trex emulate --plant twin'), or camera:SOURCE (a device index, "
                        "/dev/videoN or an MJPEG/RTSP URL; with --tags and "
                        "--camera-calibration)")
    p.add_argument("--tags", metavar="TAGS.toml", help="with --body camera: the tags' IDs, "
                                                       "sizes, roles and places")
    p.add_argument("--camera-calibration", metavar="CAM.json",
                   help="with --body camera: the camera's intrinsics (trex calibrate --camera)")
    p.add_argument("--pose-stale", type=float, default=None, metavar="S",
                   help="with a live body (camera, imu, twin): a body state older than "
                        "this stops the run safely, (0, 10] s (default 0.5)")
    p.add_argument("--imu", metavar="PORT",
                   help="with --body camera: pitch and roll from this IMU, not the rig tag")
    p.add_argument("--dry-run", action="store_true", help="read and compute, never write goals")
    p.add_argument("--hold", action="store_true", help="keep torque on at the end")
    p.add_argument("--max-speed", type=float, default=3.0,
                   help="goal slew limit, rad/s, (0, 20]")
    p.add_argument("--json", action="store_true", help="last line: one JSON report")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from trex.deployment import deploy

    live = [False]

    def status(line: str) -> None:
        live[0] = True
        print(f"\r{line}", end="", file=sys.stderr, flush=True)

    def warn(line: str) -> None:
        print(f"trex deploy: warning: {line}", file=sys.stderr, flush=True)

    report = deploy(args.port, args.genome, args.calibration, baud=args.baud,
                    duration_s=args.duration, body=args.body, max_speed=args.max_speed,
                    dry_run=args.dry_run, hold=args.hold, status=status, tags=args.tags,
                    camera_calibration=args.camera_calibration, imu=args.imu,
                    pose_stale_s=args.pose_stale,
                    warn=warn)
    if live[0]:
        print(file=sys.stderr)  # end the live status line
    r = report.to_dict()
    if report.exit_code:
        print(f"trex deploy: {report.outcome}", file=sys.stderr)
    print(f"ticks {r['ticks']}, overruns {r['overruns']}, lateness p50/p99/max "
          f"{r['lateness_p50_ms']:.3f}/{r['lateness_p99_ms']:.3f}/{r['lateness_max_ms']:.3f} "
          f"ms, bus errors {r['bus_errors']}, torque {r['final_torque']}: {report.outcome}")
    if "camera_fps" in r:
        fps, age = r["camera_fps"], r["pose_age_p99_ms"]
        print(f"camera {fps or 0:.1f} frames/s, pose age p99 {age or 0:.0f} ms, "
              f"{r['frames_lost']} frames lost, {r['frames_late']} late")
    if args.json:
        print(json.dumps(r))
    return report.exit_code
