"""`trex emulate`: serve virtual Dynamixel servos on a pseudo-terminal until interrupted.

The first line printed is the pty path (pass it to `trex deploy --port` or any
dynamixel-sdk program); with `--plant twin` the second is `body: PATH`.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import math
import signal
import sys
import threading

from controller.errors import ConfigError

FLAGS = {"servos": "--servos", "ids": "--ids", "servo_model": "--servo-model",
         "model": "--model", "plant": "--plant", "faults": "--faults",
         "fault_seed": "--fault-seed", "baud": "--baud", "seconds": "--seconds",
         "calibration_path": "--write-calibration", "arm_mass_kg": "--arm-mass",
         "arm_length_m": "--arm-length", "servo_params": "--servo-params",
         "camera": "--camera",
         "arm_mass_kg and arm_length_m": "--arm-mass and --arm-length"}
MAX_SECONDS = 1e7  # about 16 weeks


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("emulate", help="virtual Dynamixel servos on a pseudo-terminal")
    p.add_argument("--servos", type=int, help="how many servos, 1–252 (IDs 1..N unless --ids)")
    p.add_argument("--ids", help="servo IDs, e.g. 1,2,3")
    p.add_argument("--servo-model", choices=("xl430", "xm430"), default="xl430")
    p.add_argument("--model", help="one servo per actuated joint of this model (tail, biped, "
                                   "anatomical, rig)")
    p.add_argument("--write-calibration", metavar="FILE",
                   help="with --model: write a calibration file (.json) that matches the servos")
    p.add_argument("--plant", choices=("servo", "pendulum", "twin"), default="servo",
                   help="what moves the shafts: the physical servo model (servo), the model "
                        "with a bench arm (pendulum, with --arm-mass and --arm-length), or "
                        "the MuJoCo rig twin")
    p.add_argument("--camera", nargs="?", const="960x720@10", metavar="WxH@FPS",
                   help="with --plant twin: AprilTags on the twin and an overhead camera "
                        "served as MJPEG on 127.0.0.1 (a third line, camera: URL; default "
                        "960x720@10); its tags.toml and camera.json are written beside the "
                        "calibration")
    p.add_argument("--arm-mass", type=float, metavar="KG",
                   help="with --plant pendulum: the arm's mass at its end, (0, 100] kg")
    p.add_argument("--arm-length", type=float, metavar="M",
                   help="with --plant pendulum: from the shaft to the mass, (0, 10] m")
    p.add_argument("--servo-params", metavar="FILE.json",
                   help="the servos' physical parameters (trex identify --print-defaults "
                        "writes the format); default: the model's datasheet values. With "
                        "--plant twin the twin's joints run the exact servo model on them "
                        "(without it, the rig model's linearised actuators)")
    p.add_argument("--faults", default="", help="fault spec, e.g. drop:0.05@2,overload=100@3")
    p.add_argument("--fault-seed", type=int, default=0, help="seed of the faults, 0 or more")
    p.add_argument("--baud", type=int,
                   help="the servos' Baud Rate, and the only speed they answer at: 9600, "
                        "57600, 115200, 1000000, 2000000, 3000000, 4000000 or 4500000 "
                        "(default: 1000000 with --model, a rig set up for trex deploy; "
                        "57600, the factory setting, with --servos/--ids)")
    p.add_argument("--wire-accurate", action="store_true",
                   help="delay replies by the byte time at --baud plus Return Delay Time")
    p.add_argument("--list-items", action="store_true",
                   help="print the control table the emulator implements (address, size, "
                        "access, area, default, range) and exit")
    p.add_argument("--json", action="store_true", help="with --list-items: one JSON list")
    p.add_argument("--seconds", type=float,
                   help="stop after this long, (0, 1e7] (default: until Ctrl-C)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from hw.ids import parse_ids
    from trex.emulation import Emulation, EmulationSpec, control_table

    if args.list_items:
        rows = control_table(args.servo_model)
        if args.json:
            print(json.dumps(rows))
        else:
            print(f"{'address':>7} {'size':>4} {'access':<6} {'area':<6} {'default':>8}  "
                  f"range{'':<20} item")
            for r in rows:
                lo, hi = r["range"]
                print(f"{r['address']:>7} {r['size']:>4} {r['access']:<6} {r['area']:<6} "
                      f"{r['default']:>8}  {f'{lo} … {hi}':<25} {r['name']}")
        return 0
    if args.seconds is not None and not (math.isfinite(args.seconds)
                                         and 0 < args.seconds <= MAX_SECONDS):
        raise ConfigError(f"--seconds must be in (0, {MAX_SECONDS:g}], got {args.seconds}")
    ids = tuple(parse_ids(args.ids, "--ids")) if args.ids else None
    if ids is not None and args.servos is not None and len(ids) != args.servos:
        raise ConfigError(f"--servos {args.servos} but --ids names {len(ids)}; give one of "
                          f"them, or as many IDs as servos")
    spec = EmulationSpec(servos=None if ids else args.servos, ids=ids,
                         servo_model=args.servo_model, model=args.model, plant=args.plant,
                         faults=args.faults, fault_seed=args.fault_seed, baud=args.baud,
                         wire_accurate=args.wire_accurate, arm_mass_kg=args.arm_mass,
                         arm_length_m=args.arm_length, servo_params=args.servo_params,
                         camera=args.camera)
    emulation = Emulation(spec, args.write_calibration)
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    # The servos answer within microseconds; a full garbage collection would stall a
    # reply past the host's timeout. Replies free themselves by reference counting.
    gc.collect()
    gc.disable()
    try:
        with emulation:
            print(emulation.port, flush=True)
            if emulation.body_path is not None:
                print(f"body: {emulation.body_path}", flush=True)  # deploy --body twin:PATH
            if emulation.camera_url is not None:
                print(f"camera: {emulation.camera_url}", flush=True)  # --body camera:URL
                print(f"trex emulate: camera tags in {emulation.tags_path}, its calibration "
                      f"in {emulation.camera_calibration_path}", file=sys.stderr, flush=True)
            chain = emulation.chain
            listed = ", ".join(str(s.dxl_id) for s in chain.servos)
            print(f"trex emulate: {len(chain.servos)} virtual {chain.servos[0].model.name} "
                  f"servos (IDs {listed}) on {emulation.port}; Ctrl-C stops", file=sys.stderr,
                  flush=True)
            with contextlib.suppress(KeyboardInterrupt):
                stop.wait(args.seconds)
    finally:
        gc.enable()
        signal.signal(signal.SIGTERM, previous)
    print(f"trex emulate: served {emulation.bus.packets} packets", file=sys.stderr)
    return 0
