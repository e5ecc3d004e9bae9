"""`trex genome`: what a genome file holds, and a copy with brain or physics settings
changed."""

from __future__ import annotations

import argparse
import json

from controller.errors import ConfigError
from controller.toml_value import parse_toml_value

FLAGS = {"out": "--out"}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("genome", help="show a genome file's model, episode and brain, or "
                                      "copy it with brain settings changed")
    p.add_argument("genome", help="a genome file (.npz)")
    p.add_argument("--set", action="append", default=[], metavar="brain.FIELD=VALUE",
                   help="a brain setting for the copy, VALUE in TOML (-4.0, true, [1, 2]); "
                        "brain.ranges.NAME=[LOW, HIGH] for one range; repeatable")
    p.add_argument("--physics", action="append", default=[], metavar="FIELD=VALUE",
                   help="a physics setting for the copy, as trex evolve --physics takes it "
                        "(e.g. actuator_stiffness_scale=0.7); repeatable")
    p.add_argument("--out", metavar="NEW.npz",
                   help="where the copy goes (needed with --set or --physics; never the "
                        "genome itself)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=run)


def parse_setting(text: str) -> dict[str, object]:
    """'brain.steer_gain=-4' -> {'steer_gain': -4}; 'brain.ranges.u_left=[0.2, 1]' ->
    {'ranges': {'u_left': [0.2, 1]}}."""
    key, eq, value = text.partition("=")
    parts = key.strip().split(".")
    if not eq or parts[0] != "brain" or len(parts) not in (2, 3) or not all(parts) or (
            len(parts) == 3 and parts[1] != "ranges"):
        raise ConfigError(f"--set {text!r}: write brain.FIELD=VALUE or "
                          f"brain.ranges.NAME=[LOW, HIGH] (only the brain can be set; the "
                          f"genes are evolution's)")
    ok, parsed = parse_toml_value(value)
    if not ok:
        raise ConfigError(f"--set {text!r}: {value.strip()!r} is not one TOML value (a "
                          f"number, true or false, or [low, high])")
    return {parts[1]: parsed} if len(parts) == 2 else {"ranges": {parts[2]: parsed}}


def run(args: argparse.Namespace) -> int:
    from sim.physics import parse_setting as parse_physics
    from trex.genomes import describe_genome, edit_genome, merge_brain_fields

    edits = args.set or args.physics
    if edits and args.out is None:
        flag = "--set" if args.set else "--physics"
        raise ConfigError(f"{flag} needs --out NEW.npz: the copy goes there, and the genome "
                          f"file itself is left as it is")
    if args.out is not None and not edits:
        raise ConfigError("--out is where the copy goes; give --set brain.FIELD=VALUE or "
                          "--physics FIELD=VALUE")
    path = args.genome
    if edits:
        changes: dict = {}
        for text in args.set:
            changes = merge_brain_fields(changes, parse_setting(text))
        settings = dict(parse_physics(text) for text in args.physics)
        path = edit_genome(args.genome, changes, args.out, settings).path
    d = describe_genome(path)
    if args.json:
        print(json.dumps(d))
        return 0
    score = "none recorded" if d["fitness"] is None else f"{d['fitness']:.1f}"
    print(f"{d['path']}: model {d['model']} (scale {d['scale']:g}), {d['steps']}-tick "
          f"episodes, seed {d['seed']}, evolution's selection score {score}")
    brain = ", ".join(f"{k} {json.dumps(v)}" for k, v in d["brain_set"].items())
    print(f"brain: {brain or 'the defaults (the paper brain)'}")
    physics = ", ".join(f"{k} {json.dumps(v)}" for k, v in d["physics"].items())
    print("physics: " + (physics or "the model's own"))
    return 0
