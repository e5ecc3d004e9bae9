"""What a biomechanist asks of a gait, from the contacts of a recorded episode.

Each recorded tick is re-simulated from its state with its actuator inputs, physics step
by physics step, and every contact with the ground is read (`mj_contactForce`, rotated to
the world frame): impulses are forces × timestep over every step, so they add up to the
body's change of momentum. Body parts are named by their
geoms: `foot`/`toe` → feet, `tail` → tail, `head`/`skull`/`neck`/`torso` → head, neck and
torso, the rest (thighs, shins) → legs. This runs on a replay's recording, one episode at
a time (not in the evaluator's hot path), and costs about 1 ms a tick.

- a foot is *loaded* while its mean vertical ground force over a tick exceeds 5 % of
  body weight; a touchdown is a loading after at least 0.1 s off the ground (shorter gaps
  are bounces within a stance, counted apart); duty factor = loaded ticks ÷ all ticks;
- slip = the horizontal speed of the foot's material at its load centroid (the
  force-weighted mean of its contact points' velocities), integrated over the physics
  steps in which the foot is loaded (rolling is not slip, sliding is);
- arrival = the first tick an eye comes within 1.5 m of the destination (ground plane);
- mechanical cost of transport = positive actuator work ÷ (weight × distance travelled).
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from controller.brain import CONTROL_DT
from sim.builder import BuiltModel
from sim.contacts import GROUPS, LOADED_BW, SETTLE_TICKS, SWING_S, body_weight_n
from sim.gait import ARRIVAL_M, walking_window
from sim.readout import SensorLayout

PARTS = GROUPS  # the same definitions as the evaluator's (sim/contacts.py, sim/gait.py)


def _touchdowns(loaded: np.ndarray) -> np.ndarray:
    """Per tick, whether a loading follows at least SWING_S unloaded (a swing, not a
    bounce)."""
    swing = max(1, round(SWING_S / CONTROL_DT))
    down = np.zeros(len(loaded), dtype=bool)
    off = swing  # the start counts as after a swing
    for k, on in enumerate(loaded):
        if on:
            down[k] = off >= swing
            off = 0
        else:
            off += 1
    return down


def part_of(geom_name: str) -> str:
    n = geom_name.lower()
    if "foot" in n or "toe" in n:
        return "feet"
    if "tail" in n:
        return "tail"
    if any(k in n for k in ("head", "skull", "neck", "torso")):
        return "head_neck_torso"
    return "legs"


def gait_metrics(built: BuiltModel, states: np.ndarray, sensordata: np.ndarray,
                 targets: np.ndarray, state_spec: int,
                 fell_time_s: float | None = None) -> dict[str, Any]:
    """The gait of one recorded episode: `states` (T + 1, nstate), `sensordata` (T + 1, n),
    `targets` (T, nu), the actuator inputs of each tick; `fell_time_s`, when the evaluator
    found it fallen (the walking figures end there)."""
    m = built.model
    d = mujoco.MjData(m)
    substeps = round(CONTROL_DT / m.opt.timestep)
    ground = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(m.ngeom)]
    part = [part_of(n) for n in names]
    feet = sorted({g for g in range(m.ngeom) if part[g] == "feet"})
    weight = body_weight_n(m)
    ticks = min(len(states) - 1, len(targets))
    vertical = {p: 0.0 for p in PARTS}
    horizontal = {p: np.zeros(2) for p in PARTS}
    forward_tick = np.zeros((ticks, len(PARTS)))  # each tick's impulse along +x per part
    foot_force = np.zeros((ticks, len(feet)))  # mean over each tick's substeps
    touching = np.zeros(ticks, dtype=bool)  # anything on the ground in any substep
    slip = np.zeros(len(feet))
    peak, deepest = 0.0, 0.0
    f6, vel6 = np.zeros(6), np.zeros(6)
    step_fz, step_fv = np.zeros(len(feet)), np.zeros((len(feet), 2))
    h = m.opt.timestep
    for k in range(ticks):
        if not np.all(np.isfinite(states[k])):
            ticks = k
            break
        mujoco.mj_setState(m, d, states[k], state_spec)
        d.ctrl[:] = targets[k]
        for _ in range(substeps):
            # mj_step's contacts and forces are those of the state it stepped from.
            mujoco.mj_step(m, d)
            total = 0.0
            for i in range(d.ncon):
                c = d.contact[i]
                if ground not in (c.geom1, c.geom2):
                    continue
                other = c.geom2 if c.geom1 == ground else c.geom1
                touching[k] = True
                mujoco.mj_contactForce(m, d, i, f6)
                world = c.frame.reshape(3, 3).T @ f6[:3]  # on geom2, world axes
                on_body = world if c.geom1 == ground else -world
                fz = float(on_body[2])
                total += fz
                deepest = max(deepest, -float(c.dist))
                vertical[part[other]] += fz * h
                horizontal[part[other]] += on_body[:2] * h
                forward_tick[k, PARTS.index(part[other])] += on_body[0] * h
                if other in feet:
                    j = feet.index(other)
                    foot_force[k, j] += fz / substeps
                    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, other, vel6, 0)
                    v = vel6[3:] + np.cross(vel6[:3], c.pos - d.geom_xpos[other])
                    step_fz[j] += fz
                    step_fv[j] += fz * v[:2]
            if k >= SETTLE_TICKS:
                peak = max(peak, total)
            # The foot's slip speed: the force-weighted mean of its contact points'
            # velocities, which for a rigid foot is the velocity at its load centroid.
            for j in range(len(feet)):
                if step_fz[j] > LOADED_BW * weight:
                    slip[j] += float(np.hypot(*(step_fv[j] / step_fz[j]))) * h
            step_fz[:] = 0.0
            step_fv[:] = 0.0
    foot_force = foot_force[:ticks]
    touching = touching[:ticks]
    loaded = foot_force > LOADED_BW * weight
    contacts = np.count_nonzero(loaded[1:] & ~loaded[:-1], axis=0)
    down = np.stack([_touchdowns(loaded[:, j]) for j in range(len(feet))], axis=1)
    touchdowns = down.sum(axis=0)
    layout = SensorLayout.of(m, built.joint_names, built.destination)
    sd = sensordata[: ticks + 1]
    torso = sd[:, layout.slices["torso_pos"]]
    distance = float(np.hypot(*(torso[-1, :2] - torso[0, :2])))
    eyes = sd[:, layout.slices["eyes_pos"]].reshape(-1, 2, 3)
    eye_goal = np.hypot(eyes[..., 0] - built.destination[0],
                        eyes[..., 1] - built.destination[1]).min(axis=1)
    arrived = np.flatnonzero(eye_goal <= ARRIVAL_M * built.scale)
    arrival_tick = int(arrived[0]) if arrived.size else None
    seconds = ticks * CONTROL_DT
    force = sd[:-1, layout.slices["force"]]
    qvel = sd[:-1, layout.slices["qvel"]]
    work = float(np.sum(np.maximum(force * qvel, 0.0)) * CONTROL_DT)
    total_vertical = sum(vertical.values())

    def num(v: float) -> float | None:
        return float(v) if math.isfinite(v) else None

    until = arrival_tick if arrival_tick is not None else ticks
    # Walking: before arrival and the fall, and over the window ending with the tick the
    # torso moved more than walking_window's travel (from the start, for the first window).
    window, walking_travel = walking_window(built.scale)
    ref = np.maximum(0, np.arange(1, ticks + 1) - window)
    travel = np.hypot(*(torso[1: ticks + 1, :2] - torso[ref, :2]).T)
    walk_end = until if fell_time_s is None else min(until, round(fell_time_s / CONTROL_DT))
    walking = (travel > walking_travel) & (np.arange(ticks) < walk_end)
    on = loaded[walking]
    moved = np.hypot(*(torso[1: ticks + 1, :2] - torso[:ticks, :2]).T)
    walk_s = float(np.count_nonzero(walking)) * CONTROL_DT
    walk_m = float(moved[walking].sum())
    walk_downs = down[walking].sum(axis=0)
    walk_forward = forward_tick[:ticks][walking].sum(axis=0)

    def fraction(x: np.ndarray) -> float | None:
        return float(x.mean()) if x.size else None
    reach = float(np.hypot(*(torso[until, :2] - torso[0, :2])))
    foot_names = [names[g] for g in feet]
    return {
        "seconds": num(seconds),
        "mean_speed_m_s": num(distance / seconds) if seconds else None,
        "arrival_time_s": None if arrival_tick is None else arrival_tick * CONTROL_DT,
        "speed_until_arrival_m_s": num(reach / (until * CONTROL_DT)) if until else None,
        "cadence_steps_s": num(float(touchdowns.sum()) / seconds) if seconds else None,
        "stride_length_m": {n: num(distance / t) if t else None
                            for n, t in zip(foot_names, touchdowns.tolist(), strict=True)},
        "duty_factor": {n: float(f) for n, f in zip(foot_names, loaded.mean(axis=0),
                                                    strict=True)},
        # Loadings that follow less than SWING_S off the ground: bounces within a stance.
        "bounces_per_stance": {n: num((int(c) - int(t)) / t) if t else None
                               for n, c, t in zip(foot_names, contacts.tolist(),
                                                  touchdowns.tolist(), strict=True)},
        "foot_slip_m": {n: float(s) for n, s in zip(foot_names, slip, strict=True)},
        "foot_slip_per_stance_m": {
            n: num(float(s) / t) if t else None
            for n, s, t in zip(foot_names, slip, touchdowns.tolist(), strict=True)},
        "foot_slip_per_distance": num(float(slip.sum()) / distance) if distance else None,
        # ≈ seconds when the ground carries the weight and nothing else does (a check).
        "vertical_impulse_body_weight_s": num(total_vertical / weight),
        "vertical_impulse_share": {p: num(vertical[p] / total_vertical) if total_vertical
                                   else None for p in PARTS},
        # Along +x, towards the paper's destination: > 0 pushes forward, < 0 brakes.
        "net_horizontal_impulse_n_s": {p: float(horizontal[p][0]) for p in PARTS},
        "peak_ground_force_bw": num(peak / weight),
        "deepest_penetration_m": float(deepest),
        "mechanical_cost_of_transport": num(work / (weight * distance)) if distance else None,
        "duty_factor_walking": {n: fraction(on[:, j]) for j, n in enumerate(foot_names)},
        "double_support_fraction": fraction(on.all(axis=1)),
        "feet_off_fraction": fraction(~on.any(axis=1)),
        "airborne_fraction": fraction(~touching[walking]),
        "distance_m": distance,
        "walking_time_s": walk_s,
        "speed_walking_m_s": walk_m / walk_s if walk_s else None,
        "cadence_walking_steps_s": float(walk_downs.sum()) / walk_s if walk_s else None,
        "stride_length_walking_m": {n: walk_m / int(t) if t else None
                                    for n, t in zip(foot_names, walk_downs, strict=True)},
        "net_horizontal_impulse_walking_n_s": {p: float(walk_forward[i]) if walk_s else None
                                               for i, p in enumerate(PARTS)},
    }
