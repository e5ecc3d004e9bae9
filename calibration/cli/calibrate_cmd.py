"""`trex calibrate`: check a calibration file, or make one with a guided procedure."""

from __future__ import annotations

import argparse
import sys

DEFAULT_JOINTS = "left_hip,left_knee,left_ankle,right_hip,right_knee,right_ankle"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="check or make a servo calibration file")
    p.add_argument("--check", metavar="FILE", help="validate FILE (with --port: against servos)")
    p.add_argument("--port", help="serial port of the servo bus")
    p.add_argument("--baud", type=int, default=1_000_000)
    p.add_argument("--out", metavar="FILE", help="where the guided procedure writes")
    p.add_argument("--joints", default=DEFAULT_JOINTS, help="joint names, in servo order")
    p.add_argument("--ids", help="servo IDs for the joints (default 1..n)")
    p.add_argument("--write-eeprom", action="store_true",
                   help="also write Homing Offset and position limits to the servos")
    p.add_argument("--rig-scale", type=float, default=None, help="length scale of the rig")
    p.add_argument("--torque-report", metavar="GENOME",
                   help="scaled peak joint torques of a full-size genome vs the servo's stall")
    p.set_defaults(run=run)


def run(args: argparse.Namespace, prompts=None) -> int:
    from calibration.record import DEFAULT_RIG_SCALE, Calibration
    from controller.errors import ConfigError
    from hw.bus import DynamixelBus

    if args.torque_report:
        return torque_report(args)
    if args.check:
        calib = Calibration.load(args.check)
        if args.port:
            from calibration.procedure import check_against_servos

            bus = DynamixelBus(args.port, args.baud)
            bus.open()
            try:
                problems = check_against_servos(calib, bus, args.check)
            finally:
                bus.close()
            if problems:
                print(f"trex calibrate: {args.check}: {problems[0]}"
                      + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""),
                      file=sys.stderr)
                return 2
        print(f"{args.check}: valid calibration for {len(calib.joints)} joints "
              f"({', '.join(calib.joint_names)}), rig scale {calib.rig_scale:g}"
              + (f"; matches the servos on {args.port}" if args.port else ""))
        return 0
    if not (args.port and args.out):
        raise ConfigError("say what to do: --check FILE, or --port PORT --out FILE for the "
                          "guided procedure")
    from calibration.procedure import run_procedure
    from calibration.prompts import TerminalPrompts
    from hw.virtual.servo import parse_ids

    joints = [j.strip() for j in args.joints.split(",") if j.strip()]
    ids = parse_ids(args.ids) if args.ids else list(range(1, len(joints) + 1))
    if len(ids) != len(joints):
        raise ConfigError(f"{len(joints)} joints but {len(ids)} IDs; give one ID per joint")
    bus = DynamixelBus(args.port, args.baud)
    bus.open()
    try:
        calib = run_procedure(bus, joints, ids, prompts or TerminalPrompts(),
                              args.write_eeprom, args.rig_scale or DEFAULT_RIG_SCALE)
    finally:
        bus.close()
    calib.save(args.out)
    print(f"wrote {args.out}")
    return 0


def torque_report(args: argparse.Namespace) -> int:
    """Replay a full-size genome, scale its peak joint torques by s⁴, compare to stall."""
    import json

    import numpy as np

    from calibration.record import DEFAULT_RIG_SCALE
    from calibration.scaling import scale_torque
    from controller import genome as genome_io
    from hw.control_table import XL430_W250
    from sim.evolve import brain_from_dict
    from sim.replay import replay
    from sim.variants import build_variant

    vec, meta = genome_io.load(args.torque_report)
    built = build_variant(meta.model)
    s = args.rig_scale or DEFAULT_RIG_SCALE
    steps = int(meta.extra.get("steps", 3000))
    _result, rec = replay(built, vec, brain_from_dict(meta.extra.get("brain", {})), steps,
                         record=True)
    from sim.readout import SensorLayout

    layout = SensorLayout.of(built.model, built.joint_names, built.destination)
    forces = np.abs(rec.sensordata[:, 0, layout.slices["force"]])
    peak = np.nanmax(forces, axis=0)
    rows = [{"joint": n, "full_size_peak_nm": float(f), "rig_peak_nm": scale_torque(f, s),
             "stall_nm": XL430_W250.stall_torque_nm,
             "fraction_of_stall": scale_torque(f, s) / XL430_W250.stall_torque_nm}
            for n, f in zip(built.joint_names, peak, strict=True)]
    for r in rows:
        print(f"{r['joint']:<12} full size {r['full_size_peak_nm'] / 1e3:8.1f} kN·m → rig "
              f"{r['rig_peak_nm']:.3f} N·m = {100 * r['fraction_of_stall']:.0f} % of "
              f"XL430 stall ({r['stall_nm']} N·m)")
    print(json.dumps({"scale": s, "joints": rows}))
    return 0
