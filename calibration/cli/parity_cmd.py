"""`trex parity`: one genome on the rig model directly, and through the whole deployment path.

(a) the rig model stepped by `SimJoints`, the controller called every 1/60 s tick;
(b) the same genome through `trex deploy`'s path — dynamixel-sdk, a pseudo-terminal, the
Protocol 2.0 virtual servos — whose plant is the same rig model running in real time.
Reports the joint-trajectory difference tick by tick.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("parity", help="sim vs hardware-in-the-loop on the rig twin")
    p.add_argument("--genome", required=True)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--max-speed", type=float, default=6.0,
                   help="deployment slew limit, rad/s (XL430 no-load speed ≈ 6)")
    p.add_argument("--clock", choices=("wall", "loop"), default="wall",
                   help="the twin's time: the wall clock, as a rig would (default), or the "
                        "control loop's deadlines, which leaves the host's timing out")
    p.add_argument("--json", action="store_true")
    p.set_defaults(run=run)


class LoopClock:
    """The control loop's time for the twin: deadline k reads as k periods, however late
    the host really got there (a paused host then pauses the physics too)."""

    def __init__(self, period_s: float = 1 / 60):
        self.period, self.now = period_s, 0.0

    def __call__(self) -> float:
        return self.now

    def at_period(self, k: int) -> None:
        self.now = k * self.period


def rig_brain(meta, calib):
    from calibration.scaling import adapt_brain
    from sim.evolve import brain_from_dict

    return adapt_brain(brain_from_dict(meta.extra.get("brain", {})),
                       float(meta.extra.get("scale", 1.0)), calib.rig_scale)


def direct(built, vec, brain, ticks: int):
    import numpy as np

    from controller.brain import Controller
    from sim.body import SimJoints, SimSensors, SimWorld

    world = SimWorld(built)
    joints, sensors = SimJoints(world, lockstep=True), SimSensors(world)
    ctl = Controller(vec, brain, joints.joint_names, joints.limits, world.data.ctrl.copy())
    ctl.reset(joints.read().positions)
    traj = np.empty((ticks, 6))
    for k in range(ticks):
        q = joints.read().positions
        traj[k] = q
        joints.command(ctl.tick(sensors.body_state(), q)[0])
    return traj, world.torso_position()


def deployed(built, vec, brain, calib, ticks: int, max_speed: float, clock: str = "wall"):
    import numpy as np

    from calibration.convert import JointConverter
    from calibration.twin_plant import attach_twin
    from controller.brain import Controller
    from controller.realtime import RealtimeLoop
    from hw.bus import DynamixelBus
    from hw.control_table import MODELS
    from hw.driver import DriverOptions, DynamixelJoints
    from hw.virtual.bus import VirtualBus
    from hw.virtual.chain import VirtualChain

    loop_clock = LoopClock() if clock == "loop" else None
    chain = VirtualChain({j.servo_id: MODELS[j.servo_model] for j in calib.joints},
                         clock=loop_clock or time.monotonic)
    twin = attach_twin(chain, calib, built)
    # The host loop and the virtual servos' thread share this process's GIL; a short
    # switch interval hands it over within 0.1 ms instead of Python's default 5 ms.
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    traj = np.full((ticks, 6), np.nan)
    with VirtualBus(chain) as vbus:
        bus = DynamixelBus(vbus.path)
        bus.open()
        joints = DynamixelJoints(bus, JointConverter(calib), bus.ping_all(list(calib.servo_ids)),
                                 DriverOptions(max_speed_rad_s=max_speed))
        try:
            joints.configure()
            ctl = Controller(vec, brain, joints.joint_names, joints.limits,
                             twin.world.data.ctrl.copy())
            ctl.reset(joints.read().positions)
            joints.enable()

            def step(k: int, now: float) -> None:  # k: the deadline's index, k/60 s
                if loop_clock is not None:
                    loop_clock.at_period(k)
                q = joints.read().positions
                if k < ticks:
                    traj[k] = q
                with chain.lock:
                    body = twin.body_state()
                joints.command(ctl.tick_to(k, body, q)[0])

            stats = RealtimeLoop().run(step, duration_s=ticks / 60.0, stop=threading.Event())
            with chain.lock:
                torso = twin.world.torso_position()
        finally:
            joints.close()
            bus.close()
            sys.setswitchinterval(switch)
    return traj, torso, stats  # rows of skipped (overrun) ticks stay NaN


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from calibration.record import calibration_for_model
    from controller import genome as genome_io
    from controller.errors import ConfigError
    from sim.variants import build_variant

    if not (math.isfinite(args.seconds) and 0 < args.seconds <= 600):
        raise ConfigError(f"--seconds must be in (0, 600], got {args.seconds}")
    built = build_variant("rig")
    vec, meta = genome_io.load(args.genome, joint_names=built.joint_names)
    calib = calibration_for_model("rig")
    brain = rig_brain(meta, calib)
    ticks = round(args.seconds * 60)
    a, torso_a = direct(built, vec, brain, ticks)
    b, torso_b, stats = deployed(built, vec, brain, calib, ticks, args.max_speed, args.clock)
    seen = ~np.isnan(b).any(axis=1)  # ticks the deployment loop skipped are not compared
    diff = np.degrees(b[seen] - a[seen])
    n = int(seen.sum())
    out = {"seconds": args.seconds, "ticks_compared": int(n),
           "joint_rms_deg": float(np.sqrt(np.mean(diff**2))),
           "joint_max_deg": float(np.max(np.abs(diff))),
           "per_joint_rms_deg": dict(zip(built.joint_names,
                                         np.sqrt(np.mean(diff**2, axis=0)).tolist(), strict=True)),
           "final_body_difference_m": float(np.linalg.norm(torso_b - torso_a)),
           "deploy_overruns": stats.overruns, "clock": args.clock, "genome": args.genome}
    print(f"joint RMS difference {out['joint_rms_deg']:.2f}° (max {out['joint_max_deg']:.2f}°) "
          f"over {n} ticks; final torso positions {out['final_body_difference_m'] * 100:.1f} cm "
          f"apart")
    if args.json:
        print(json.dumps(out))
    return 0
