"""`trex model`: describe a variant as JSON, or export it as MJCF (trex.describe_model)."""

from __future__ import annotations

import argparse
import json

FLAGS = {"scale": "--scale", "export": "--export", "model": "--model", "physics": "--physics"}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model", help="describe or export a T. rex model variant")
    p.add_argument("--model", required=True, help="variant name: tail, biped, anatomical, rig")
    p.add_argument("--scale", type=float,
                   help="length scale, [0.001, 10] (default: the variant's own; 1.0 = full size)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--export", metavar="FILE.xml", help="write the compiled model as MJCF")
    p.add_argument("--physics", action="append", metavar="FIELD=VALUE",
                   help="a physics field set apart from the model's own, as trex evolve "
                        "takes it (e.g. hip_yaw=true, impratio=10); repeatable")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from sim.physics import parse_setting
    from trex.models import describe_model

    physics = dict(parse_setting(a) for a in args.physics or [])
    info = describe_model(args.model, scale=args.scale, export=args.export, physics=physics)
    if args.json:
        print(json.dumps(info))
    elif args.export is None:
        print(f"{info['model']}: {info['description']}")
        print(f"  mass {info['mass_kg']:.0f} kg, torso height {info['torso_height_m']:.2f} m "
              f"(band {info['height_band_m'][0]}-{info['height_band_m'][1]} m)")
        print(f"  timestep {info['timestep_s']:.6f} s, destination {info['destination']}")
        for j in info["joints"]:
            print(f"  {j['name']:<12} range [{j['range'][0]:+.2f}, {j['range'][1]:+.2f}] rad, "
                  f"limit {j['torque_limit_nm']:.3g} N·m")
    if args.export is not None and not args.json:
        print(f"wrote {args.export}")
    return 0
