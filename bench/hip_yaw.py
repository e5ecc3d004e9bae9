"""What a hip yaw joint gives a gait evolved without one: an experiment for issue 15.

    python bench/hip_yaw.py GENOME [--skews=0,1,-1] [--rule hip|cpg] [--gain K] [--seconds S]

A body with sagittal joints only (hip, knee, ankle per leg) can turn on a planted foot only
by twisting that foot on the ground (docs/controller.md, "The hip yaw"). This script builds
the genome's own body and physics with the hip yaw switched on (`hip_yaw`, sim/builder.py:
a vertical hinge between the torso and each thigh, with the hip's stiffness, damping and
torque limit). The genome's controller drives the six leg joints as always, without its
arrival reflex, so that a gait near the goal does not slow and stop turning. The yaws get
a fixed turn instead of the brain's reflex, every tick, through the controller's start
ramp:

    yaw target = gain · skew · signal, where signal is either
      `hip`: the hip's measured angle less the swing's centre (stance + the ANN's hip
             offset), or
      `cpg`: the hip's commanded swing, hip_gain · (y_ext − y_flex), rad, the signal the
             brain's own hip yaw reflex uses (brain.yaw_gain).

The skew is fixed per row, +1 or −1. Skew 0 holds the yaws straight: the gait's own change
from the extra joints. The goal stays where the genome's model puts it (15 m ahead), so a
gait that turns walks past it.

Prints a Markdown table per genome: heading every 5 s (+ is to the left), slip ÷ distance,
peak ground force (body weights), the closest eye distance to the goal, and the first touch
of the head, neck or torso (or of the tail, for a model whose tail may not touch).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

if TYPE_CHECKING:
    from sim.readout import SensorLayout


class Outcome(NamedTuple):
    headings_deg: list[float]  # every 5 s from the start
    slip_per_distance: float
    peak_bw: float
    closest_m: float
    fell_s: float | None


def run(genome_path: str, skew: float, rule: str, gain: float, seconds: float) -> Outcome:
    import dataclasses

    import mujoco

    from controller.brain import CONTROL_DT, Controller
    from controller.observation import eye_geometry
    from sim.builder import (
        SIDES,
        STAND_KEY,
        YAW_RANGE_RAD,
        build_spec,
        joint_limits,
        yaw_actuators,
    )
    from sim.contacts import ContactAccumulator, body_weight_n
    from sim.readout import SensorLayout
    from trex.genomes import read_genome

    g = read_genome(genome_path)
    built = build_spec(g.morphology().with_changes(hip_yaw=True), scale=g.scale, name=g.model)
    # Without the arrival reflex: a gait slowing near the goal would stop turning too.
    brain = dataclasses.replace(g.brain, stop_radius_m=0.0, yaw_gain=0.0)
    model, data = built.model, mujoco.MjData(built.model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(STAND_KEY).id)
    mujoco.mj_forward(model, data)
    names = built.joint_names
    layout = SensorLayout.of(model, names, built.destination)
    legs = np.array([model.actuator(n).id for n in names])
    yaws = yaw_actuators(model)
    hips = [names.index(f"{s}_hip") for s in SIDES]
    stance = np.asarray(model.key(STAND_KEY).ctrl)[legs]
    ctl = Controller(g.vector[None], brain, names, joint_limits(model, names), stance)
    ctl.reset(layout.joint_state(data.sensordata, 0.0).positions)
    substeps = round(CONTROL_DT / model.opt.timestep)
    weight = body_weight_n(model)
    acc = ContactAccumulator(layout, 1, model.opt.timestep, weight)
    sd = np.empty((1, substeps, model.nsensordata))
    start = layout.torso_position(data.sensordata).copy()
    headings, closest = [], math.inf
    fell: float | None = None
    ticks = round(seconds / CONTROL_DT)
    every = round(5.0 / CONTROL_DT)
    for t in range(ticks):
        if t % every == 0:
            headings.append(_heading_deg(data.sensordata, layout))
        body = layout.body_state(data.sensordata.copy())
        geometry = eye_geometry(body)
        q = layout.joint_state(data.sensordata, 0.0).positions
        data.ctrl[legs] = ctl.tick(body, q[None], geometry)[0]
        if rule == "hip":  # about the swing's centre: the stance plus the hip offset
            signal = q[hips] - ctl.stance[hips] - ctl.parameter("hip_offset")[0]
        else:
            y = np.maximum(ctl.cpg.x_block[:, 0], 0.0)
            signal = brain.hip_gain * (y[0::2] - y[1::2])
        w = min(1.0, ctl.time / brain.ramp_s) if brain.ramp_s else 1.0
        ramp = w * w * (3.0 - 2.0 * w)  # the controller's own start ramp
        data.ctrl[yaws] = np.clip(ramp * gain * skew * signal, -YAW_RANGE_RAD, YAW_RANGE_RAD)
        for k in range(substeps):
            mujoco.mj_step(model, data)
            sd[0, k] = data.sensordata
        body_touch, tail_touch = acc.add(sd, slice(None), t)
        eyes = data.sensordata[layout.slices["eyes_pos"]].reshape(2, 3)
        closest = min(closest, float(np.hypot(*(eyes[:, :2] - built.destination[:2]).T).min()))
        if body_touch[0] or (tail_touch[0] and not built.morphology.tail_may_touch):
            fell = (t + 1) * CONTROL_DT
            break
    torso = layout.torso_position(data.sensordata)
    travel = max(float(np.hypot(*(torso[:2] - start[:2]))), 1e-9)
    return Outcome(headings + [_heading_deg(data.sensordata, layout)],
                   float(acc.slip[0].sum()) / travel, float(acc.peak[0]) / weight, closest,
                   fell)


def _heading_deg(sensordata: np.ndarray, layout: SensorLayout) -> float:
    d = sensordata[layout.slices["eyes_dir"]].reshape(2, 3).mean(axis=0)
    return math.degrees(math.atan2(d[1], d[0]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("genomes", nargs="+")
    ap.add_argument("--skews", default="0,1,-1")
    ap.add_argument("--rule", choices=("hip", "cpg"), default="hip")
    ap.add_argument("--gain", type=float, default=1.0)
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    skews = [float(s) for s in args.skews.split(",")]
    for genome in args.genomes:
        print(f"\n{genome}, rule {args.rule}, gain {args.gain:g}, {args.seconds:g} s\n")
        print("| skew | heading every 5 s (°) | slip ÷ distance | peak (BW) | closest (m) "
              "| fell |")
        print("|---|---|---|---|---|---|")
        for skew in skews:
            o = run(genome, skew, args.rule, args.gain, args.seconds)
            path = " / ".join(f"{h:+.1f}" for h in o.headings_deg)
            fell = "—" if o.fell_s is None else f"{o.fell_s:.1f} s"
            print(f"| {skew:+g} | {path} | {o.slip_per_distance:.3f} | {o.peak_bw:.2f} | "
                  f"{o.closest_m:.2f} | {fell} |", flush=True)


if __name__ == "__main__":
    main()
