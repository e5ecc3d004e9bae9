"""What a hip yaw joint would buy a committed gait: an experiment for issue 15's steering.

    python bench/hip_yaw.py GENOME [--skews=0,1,-1] [--rule hip|cpg] [--gain K] [--seconds S]

The body plan has sagittal joints only (hip, knee, ankle per leg), so a gripping foot can
turn the body only by pivoting on the ground, which is slip (docs/controller.md, "A hip
yaw, tried on evolved gaits"). This script builds the genome's own body and physics with
one more hinge per leg, a yaw about the vertical between the torso and the thigh (first in
the thigh's joint list, so it turns the whole leg), position-controlled with the hip's
stiffness, damping and torque limit. The genome's controller drives the six leg joints as
always; the yaw joints get, every tick and with the controller's start ramp,

    yaw target = gain · skew · signal,   signal = the hip's angle less its stance (`hip`),
                                         or the hip's CPG swing, y_ext − y_flex (`cpg`)

with a fixed skew per row (+1 is the sign of a goal on the left). With `hip`, a leg's yaw
sweeps with its hip through the stance, so the pelvis turns against the planted foot and
the swing brings the leg back; with `cpg`, the yaw flips with the CPG's near-square swing,
mostly around the double support. Skew 0 holds the yaws at 0: the gait's own change from a
stiff extra joint. The goal stays where the genome's model puts it (15 m ahead), so a
gait that turns misses it.

Prints a Markdown table per genome: heading every 5 s, slip ÷ distance, peak ground force
(body weights), closest eye distance to the goal, and the first touch of the head, neck
or torso (or of the tail, for a model whose tail may not touch).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

if TYPE_CHECKING:
    from sim.readout import SensorLayout

YAW_RANGE_RAD = 0.6
SIDES = ("left", "right")


class Outcome(NamedTuple):
    headings_deg: list[float]  # every 5 s from the start
    slip_per_distance: float
    peak_bw: float
    closest_m: float
    fell_s: float | None


@contextlib.contextmanager
def hip_yaw_builder(stiffness_scale: float = 1.0) -> Iterator[None]:
    """sim.builder with a yaw hinge and its actuator per leg, for the `with` block only."""
    import mujoco

    import sim.builder as builder

    add_joint, add_actuators = builder._add_leg_joint, builder._add_actuators_and_sensors

    def joint(body, side, leg_joint, k, servo=None, friction=0.0, axis=None):
        if leg_joint.name == "hip":  # before the hip's own hinge: it turns the whole leg
            body.add_joint(name=f"{side}_hip_yaw", type=mujoco.mjtJoint.mjJNT_HINGE,
                           axis=[0, 0, 1], range=[-YAW_RANGE_RAD, YAW_RANGE_RAD],
                           armature=k.inertia(2.0))
        add_joint(body, side, leg_joint, k, servo, friction, axis)

    def actuators(spec, m, k):
        add_actuators(spec, m, k)
        hip = m.joints[0]
        limit = k.torque(hip.torque_limit_nm)
        for side in SIDES:
            a = spec.add_actuator(name=f"{side}_hip_yaw", target=f"{side}_hip_yaw",
                                  trntype=mujoco.mjtTrn.mjTRN_JOINT)
            a.set_to_position(kp=k.torque(hip.kp_nm_per_rad) * stiffness_scale,
                              kv=k.damping(hip.damping_nms_per_rad),
                              timeconst=k.time(m.target_timeconst_s))
            a.forcerange, a.forcelimited = [-limit, limit], 1
            a.ctrlrange, a.ctrllimited = [-YAW_RANGE_RAD, YAW_RANGE_RAD], 1

    builder._add_leg_joint, builder._add_actuators_and_sensors = joint, actuators
    try:
        yield
    finally:
        builder._add_leg_joint, builder._add_actuators_and_sensors = add_joint, add_actuators


def run(genome_path: str, skew: float, rule: str, gain: float, seconds: float) -> Outcome:
    import mujoco

    from controller.brain import CONTROL_DT, Controller
    from controller.observation import eye_geometry
    from sim.builder import STAND_KEY, build_spec, joint_limits
    from sim.contacts import ContactAccumulator, body_weight_n
    from sim.readout import SensorLayout
    from trex.genomes import read_genome

    g = read_genome(genome_path)
    with hip_yaw_builder():
        built = build_spec(g.morphology(), scale=g.scale, name=g.model)
    model, data = built.model, mujoco.MjData(built.model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(STAND_KEY).id)
    mujoco.mj_forward(model, data)
    names = built.joint_names
    layout = SensorLayout.of(model, names, built.destination)
    legs = np.array([model.actuator(n).id for n in names])
    yaws = np.array([model.actuator(f"{s}_hip_yaw").id for s in SIDES])
    hips = [names.index(f"{s}_hip") for s in SIDES]
    stance = np.asarray(model.key(STAND_KEY).ctrl)[legs]
    ctl = Controller(g.vector[None], g.brain, names, joint_limits(model, names), stance)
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
        if rule == "hip":
            signal = q[hips] - ctl.stance[hips]
        else:
            y = np.maximum(ctl.cpg.x_block[:, 0], 0.0)
            signal = y[0::2] - y[1::2]
        ramp = min(1.0, ctl.time / g.brain.ramp_s) if g.brain.ramp_s else 1.0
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
