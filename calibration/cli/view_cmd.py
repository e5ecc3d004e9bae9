"""`trex view`: MuJoCo's interactive viewer on a variant (needs a display)."""

from __future__ import annotations

import argparse
import os
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("view", help="open MuJoCo's interactive viewer on a model")
    p.add_argument("--model", required=True, help="variant name: tail, biped")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from sim.variants import build_variant

    built = build_variant(args.model)
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        print("trex view: no display found (DISPLAY is not set); run it on a desktop, or "
              "use 'trex model --export FILE.xml' and open the file elsewhere", file=sys.stderr)
        return 2
    import mujoco
    import mujoco.viewer

    from sim.body import SimWorld

    world = SimWorld(built)
    mujoco.viewer.launch(world.model, world.data)
    return 0
