"""`trex deploy`: run an evolved genome on a Dynamixel servo rig at 1/60 s.

Order of events (each refusal happens before any torque is enabled): calibration
validated → genome validated against the calibration's joints → port opened → every
servo pinged and its model checked → servos configured → torque on → ramp and run →
torque off (always, also on Ctrl-C, errors and safe stops).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import sys
import threading
import time


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("deploy", help="run a genome on the servo rig (or the virtual chain)")
    p.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0 or a pty")
    p.add_argument("--genome", required=True, help="genome file (.npz)")
    p.add_argument("--calibration", required=True, help="calibration file (.json)")
    p.add_argument("--baud", type=int, default=1_000_000)
    p.add_argument("--duration", type=float, default=10.0, help="seconds to run")
    p.add_argument("--body", default="static",
                   help="static (default), imu:PORT, or twin:PATH (the body line of "
                        "'trex emulate --plant twin')")
    p.add_argument("--dry-run", action="store_true", help="read and compute, never write goals")
    p.add_argument("--hold", action="store_true", help="keep torque on at the end")
    p.add_argument("--max-speed", type=float, default=3.0, help="goal slew limit, rad/s")
    p.add_argument("--json", action="store_true", help="last line: one JSON report")
    p.set_defaults(run=run)


def static_body_state(model: str, scale: float):
    """Eyes, destination and attitude of the model at its standing pose, at `scale`."""
    from sim.body import SimSensors, SimWorld
    from sim.variants import build_variant

    world = SimWorld(build_variant(model, scale=scale))
    return world, SimSensors(world).body_state()


def run(args: argparse.Namespace) -> int:
    from calibration.convert import JointConverter
    from calibration.record import Calibration
    from calibration.scaling import adapt_brain
    from controller import genome as genome_io
    from controller.brain import Controller
    from controller.errors import ConfigError
    from controller.realtime import LoopStats, RealtimeLoop
    from controller.static_body import AttitudeBody, StaticBody
    from hw.bus import DynamixelBus
    from hw.driver import DriverOptions, DynamixelJoints, SafeStop
    from sim.evolve import brain_from_dict

    if not (math.isfinite(args.duration) and 0 < args.duration <= 86400):
        raise ConfigError(f"--duration must be in (0, 86400] s, got {args.duration}")
    if not (math.isfinite(args.max_speed) and 0 < args.max_speed <= 20):
        raise ConfigError(f"--max-speed must be in (0, 20] rad/s, got {args.max_speed}")
    calib = Calibration.load(args.calibration)
    vec, meta = genome_io.load(args.genome)
    if list(meta.joint_names) != list(calib.joint_names):
        raise ConfigError(f"{args.genome} drives joints {meta.joint_names} but "
                          f"{args.calibration} calibrates {list(calib.joint_names)}; refusing "
                          f"before any torque is enabled")
    converter = JointConverter(calib)
    genome_scale = float(meta.extra.get("scale", 1.0))
    brain = adapt_brain(brain_from_dict(meta.extra.get("brain", {})), genome_scale,
                        calib.rig_scale)
    model_name = "rig" if meta.model == "rig" or args.body.startswith("twin") else meta.model
    world, start_body = static_body_state(model_name, calib.rig_scale)
    stance = world.data.ctrl.copy()

    source = None  # a body-state source with a port to close (IMU or twin link)
    if args.body == "static":
        body = StaticBody(start_body)
    elif args.body.startswith("imu:"):
        from hw.imu import SerialImu

        source = SerialImu(args.body[4:])
        body = AttitudeBody(start_body, source.attitude)
    elif args.body.startswith("twin"):
        from hw.body_link import BodyLink

        if not args.body.startswith("twin:"):
            raise ConfigError("--body twin needs the body link path: --body twin:/dev/pts/N "
                              "(the second line 'trex emulate --plant twin' prints)")
        source = body = BodyLink(args.body[5:], start_body)
    else:
        raise ConfigError(f"--body {args.body!r}: use static, imu:PORT or twin:PATH")

    bus = DynamixelBus(args.port, args.baud)
    bus.open()
    joints = None
    stats = LoopStats()
    outcome = "completed"
    try:
        models = bus.ping_all(list(calib.servo_ids))
        for j in calib.joints:
            if models[j.servo_id].name != j.servo_model:
                raise ConfigError(f"servo {j.servo_id} ({j.joint}) is an {models[j.servo_id].name}"
                                  f", the calibration says {j.servo_model}")
        joints = DynamixelJoints(bus, converter, models,
                                 DriverOptions(max_speed_rad_s=args.max_speed,
                                               hold_on_exit=args.hold, dry_run=args.dry_run))
        joints.configure()
        controller = Controller(vec, brain, joints.joint_names, joints.limits, stance)
        controller.reset(joints.read().positions)
        joints.enable()
        status = _Status(stats, joints)

        def step(k: int, now: float) -> None:
            state = joints.read()
            targets = controller.tick_to(k, body.body_state(), state.positions)
            joints.command(targets[0])
            status.maybe_print(now)

        # A full garbage collection can stall a tick for tens of milliseconds: collect
        # now, then keep the collector off while the loop runs (the tick allocates little).
        gc.collect()
        gc.disable()
        try:
            RealtimeLoop().run(step, duration_s=args.duration, stop=threading.Event(),
                               stats=stats)
        finally:
            gc.enable()
    except SafeStop as e:
        outcome = str(e)
        print(f"trex deploy: {e}", file=sys.stderr)
    except KeyboardInterrupt:
        outcome = "interrupted"
    finally:
        if joints is not None:
            try:
                joints.close()
                joints.health()
            except SafeStop as e:
                print(f"trex deploy: {e}", file=sys.stderr)
        bus.close()
        if source is not None:
            source.close()
    if stats.ticks >= 60:
        print(file=sys.stderr)  # end the live status line
    report = {**stats.summary(), "outcome": outcome,
              "bus_errors": dict(joints.bus_errors) if joints else {},
              "goals_outside_limits": joints.goals_outside_limits if joints else 0,
              "max_temperature_c": _num(joints.max_temperature_c) if joints else None,
              "min_voltage_v": _num(joints.min_voltage_v) if joints else None,
              "final_torque": joints.final_torque if joints else "off",
              "unreachable_servos": joints.unreachable if joints else [],
              "dry_run": args.dry_run,
              # On time.perf_counter (CLOCK_MONOTONIC on Linux: shared by every process).
              "overrun_log": [o._asdict() for o in stats.overrun_log]}
    print(f"ticks {report['ticks']}, overruns {report['overruns']}, lateness p50/p99/max "
          f"{report['lateness_p50_ms']:.3f}/{report['lateness_p99_ms']:.3f}/"
          f"{report['lateness_max_ms']:.3f} ms, bus errors {report['bus_errors']}, "
          f"torque {report['final_torque']}: {outcome}")
    if args.json:
        print(json.dumps(report))
    return 0 if outcome in ("completed", "interrupted") else 3


def _num(v: float) -> float | None:
    return v if math.isfinite(v) else None


class _Status:
    """Live status on stderr once a second: tick rate, lateness, bus errors."""

    def __init__(self, stats, joints):
        self.stats, self.joints = stats, joints
        self.last = time.perf_counter()
        self.last_ticks = 0

    def maybe_print(self, now: float) -> None:
        if now - self.last < 1.0:
            return
        rate = (self.stats.ticks - self.last_ticks) / (now - self.last)
        late = self.stats.lateness_s[-60:]
        errors = sum(self.joints.bus_errors.values())
        print(f"\r{rate:5.1f} Hz  lateness max {1e3 * max(late, default=0):.2f} ms  "
              f"bus errors {errors}  overruns {self.stats.overruns}", end="",
              file=sys.stderr, flush=True)
        self.last, self.last_ticks = now, self.stats.ticks
