"""What moves a foot as it lands: an audit of issue 14's slip at touchdown.

    python bench/touchdown.py GENOME [GENOME …] [--markdown]

Replays each genome on the paper scenario (`trex.replay`, its trajectory written to a
temporary file) and, in the tick before each touchdown (a foot's vertical load rising past
sim/contacts.py's 5 % of body weight, after the 3 s start), splits the foot's horizontal
velocity (its centre of mass, forward along the world x) into what each degree of freedom
contributes: the Jacobian's column times that dof's velocity. A foot that lands still
slips little; one that lands moving skids until friction stops it, and the split says
whether the body's travel, its pitching, or a joint's swing set it moving.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from typing import NamedTuple

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

SETTLE_S = 3.0


class Touchdowns(NamedTuple):
    count: int
    foot_vx: np.ndarray  # (n,) m/s in the tick before each touchdown, both feet
    torso_vx: np.ndarray  # (n,)
    parts: dict[str, np.ndarray]  # contribution per part ("travel", "pitch", "hip", …)


def _dof_parts(m) -> list[str]:
    """Each dof's part: the free joint's translation ("travel"), its rotation about the
    torso's sideways axis ("pitch") and the rest ("roll/yaw"), then each hinge by role."""
    import mujoco

    parts: list[str] = []
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            parts += ["travel"] * 3 + ["roll/yaw", "pitch", "roll/yaw"]
            continue
        name = m.joint(j).name
        role = next((r for r in ("hip", "knee", "ankle") if name.endswith(r)), "other")
        parts += [role] * (3 if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL else 1)
    return parts


def touchdowns(trajectory: str) -> Touchdowns:
    import mujoco

    from sim.contacts import LOADED_BW

    with np.load(trajectory, allow_pickle=False) as d:
        time, qpos, qvel = d["time"], d["qpos"], d["qvel"]
        m = mujoco.MjModel.from_xml_string(str(d["model_xml"]))
    data = mujoco.MjData(m)
    weight = float(m.body_subtreemass[1] * -m.opt.gravity[2])
    feet = [m.body(f"{s}_foot").id for s in ("left", "right")]
    dofs = _dof_parts(m)
    load = np.zeros((len(time), 2))
    contrib = np.zeros((len(time), 2, m.nv))
    jac, f6 = np.zeros((3, m.nv)), np.zeros(6)
    for t in range(len(time)):
        data.qpos[:], data.qvel[:] = qpos[t], qvel[t]
        mujoco.mj_forward(m, data)
        for c in range(data.ncon):
            con = data.contact[c]
            bodies = (m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2])
            for k, foot in enumerate(feet):
                if foot in bodies:
                    mujoco.mj_contactForce(m, data, c, f6)
                    load[t, k] += f6[0] / weight
        for k, foot in enumerate(feet):
            mujoco.mj_jacBodyCom(m, data, jac, None, foot)
            contrib[t, k] = jac[0] * data.qvel
    on = load > LOADED_BW
    rows, which = [], []
    for k in range(2):
        before = np.flatnonzero(~on[:-1, k] & on[1:, k])
        before = before[time[before] > SETTLE_S]
        rows.append(contrib[before, k])
        which.append(before)
    c = np.concatenate(rows)
    ticks = np.concatenate(which)

    parts: dict[str, np.ndarray] = {}
    for i, p in enumerate(dofs):
        parts[p] = parts.get(p, np.zeros(len(c))) + c[:, i]
    return Touchdowns(len(c), c.sum(axis=1), qvel[ticks, 0], parts)


def audit(genome: str) -> Touchdowns:
    import trex

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "trajectory.npz")
        trex.replay(genome, trajectory=path)
        return touchdowns(path)


ORDER = ("travel", "pitch", "hip", "knee", "ankle", "roll/yaw", "other")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("genomes", nargs="+")
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args()
    head = ("| genome | touchdowns | foot speed forward before touchdown, p10 / median / p90 "
            "(m/s) | median contribution: travel / pitch / hip / knee / ankle (m/s) | "
            "median abs: hip / knee (m/s) |")
    print(head if a.markdown else head.replace("|", " ").strip())
    if a.markdown:
        print("|---" * 5 + "|")
    for g in a.genomes:
        t = audit(g)
        q = np.percentile(t.foot_vx, [10, 50, 90])
        med = " / ".join(f"{np.median(t.parts.get(p, [0.0])):+.2f}" for p in ORDER[:5])
        mabs = " / ".join(f"{np.median(np.abs(t.parts.get(p, [0.0]))):.2f}"
                          for p in ("hip", "knee"))
        row = f"| {g} | {t.count} | {q[0]:+.2f} / {q[1]:+.2f} / {q[2]:+.2f} | {med} | {mabs} |"
        print(row if a.markdown else row.replace("|", " ").strip())


if __name__ == "__main__":
    main()
