"""`trex model`: describe a variant as JSON, or export it as MJCF."""

from __future__ import annotations

import argparse
import json
import math


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model", help="describe or export a T. rex model variant")
    p.add_argument("--model", required=True, help="variant name: tail, biped")
    p.add_argument("--scale", type=float,
                   help="length scale (default: the variant's own; 1.0 = full size)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--export", metavar="FILE.xml", help="write the compiled model as MJCF")
    p.set_defaults(run=run)


def describe(built) -> dict:
    import mujoco

    from sim.body import SimWorld
    from sim.builder import TORSO_BODY

    world = SimWorld(built)
    m = world.model
    torso = world.layout.body_state(world.data.sensordata)
    joints = []
    for name in built.joint_names:
        j = m.joint(name)
        a = m.actuator(name)
        joints.append({
            "name": name,
            "range": [float(j.range[0]), float(j.range[1])],
            "stand": float(world.data.qpos[j.qposadr[0]]),
            "torque_limit_nm": float(a.forcerange[1]),
            "kp": float(a.gainprm[0]),
        })
    return {
        "model": built.morphology.name,
        "description": built.morphology.description,
        "scale": built.scale,
        "mass_kg": float(m.body_subtreemass[0]),
        "torso_body": TORSO_BODY,
        "torso_height_m": float(torso.torso_height),
        "height_band_m": list(built.height_band_m),
        "fitness_weights": list(built.morphology.fitness_weights),
        "timestep_s": float(m.opt.timestep),
        "physics_substeps": world.substeps,
        "joints": joints,
        "destination": [float(v) for v in built.destination],
        "nbody": int(m.nbody),
        "njnt": int(m.njnt),
        "nu": int(m.nu),
        "mujoco_version": mujoco.__version__,
    }


def run(args: argparse.Namespace) -> int:
    from controller.atomic import write_text_atomic
    from controller.errors import ConfigError
    from sim.variants import build_variant

    if args.scale is not None and not (math.isfinite(args.scale) and 0 < args.scale <= 10):
        raise ConfigError(f"--scale must be in (0, 10], got {args.scale}")
    built = build_variant(args.model, scale=args.scale)
    if args.export:
        write_text_atomic(args.export, built.spec.to_xml())
    info = describe(built)
    if args.json:
        print(json.dumps(info))
    elif not args.export:
        print(f"{info['model']}: {info['description']}")
        print(f"  mass {info['mass_kg']:.0f} kg, torso height {info['torso_height_m']:.2f} m "
              f"(band {info['height_band_m'][0]}-{info['height_band_m'][1]} m)")
        print(f"  timestep {info['timestep_s']:.6f} s, destination {info['destination']}")
        for j in info["joints"]:
            print(f"  {j['name']:<12} range [{j['range'][0]:+.2f}, {j['range'][1]:+.2f}] rad, "
                  f"limit {j['torque_limit_nm']:.3g} N·m")
    if args.export and not args.json:
        print(f"wrote {args.export}")
    return 0
