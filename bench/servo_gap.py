"""Parity across a servo gap on one rig genome: the table in docs/servo-model.md (issue 16).

    python bench/servo_gap.py results/robust/rig/best.npz [--seconds 10]

T, the "true" servo: the XL430 defaults with the identification test's changes (20–50 %
off: friction, armature, kt, R, gearbox efficiency). FIT: what `trex identify` fits to T
on the virtual bench pendulum (0.2 kg at 0.1 m). Then `trex parity --clock loop` five ways
(direct simulation's servos against the twin's), each with the joint RMS, how far apart
the torsos end, and how far each travelled.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import trex
from trex.servos import servo_defaults

# The identification test's "true" servo (tests/test_servo_physics.py)
CHANGES = {"friction_coulomb_nm": 1.4, "friction_stribeck_nm": 0.7,
           "friction_viscous_nms": 1.5, "armature_kgm2": 1.3, "kt_nm_per_a": 0.8,
           "resistance_ohm": 1.25, "gearbox_efficiency": 0.8}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("genome")
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        defaults, truth, fit = (os.path.join(tmp, f"{n}.json") for n in ("d", "t", "fit"))
        doc = servo_defaults("xl430")
        with open(defaults, "w") as f:
            json.dump(doc, f)
        for k, factor in CHANGES.items():
            doc["parameters"][k] *= factor
        with open(truth, "w") as f:
            json.dump(doc, f)
        with trex.emulate(servos=1, plant="pendulum", arm_mass_kg=0.2, arm_length_m=0.1,
                          servo_params=truth, baud=1_000_000) as chain:
            r = trex.identify(chain.port, 1, 0.2, 0.1, fit)
        print(f"identified: held-out RMS {r.held_out_rms_deg_defaults:.2f}° with the "
              f"defaults, {r.held_out_rms_deg_fitted:.2f}° fitted")
        rows = [("defaults, linearised", "defaults, linearised (no gap)", None, None),
                ("defaults, linearised", "defaults, exact model", None, defaults),
                ("defaults, linearised", "T, exact model", None, truth),
                ("identified from T, linearised", "T, exact model", fit, truth),
                ("T itself, linearised", "T, exact model", truth, truth)]
        print("| direct simulation's servos | twin's servos | joint RMS (max) | torsos apart "
              f"at {args.seconds:g} s | travel: direct / twin |")
        print("|---|---|---|---|---|")
        for sim, twin, servo_params, truth_params in rows:
            p = trex.parity(args.genome, seconds=args.seconds, clock="loop",
                            servo_params=servo_params, truth_params=truth_params)
            print(f"| {sim} | {twin} | {p.joint_rms_deg:.2f}° ({p.joint_max_deg:.2f}°) | "
                  f"{100 * p.final_body_difference_m:.1f} cm | "
                  f"{100 * p.direct_travel_m:.1f} / {100 * p.twin_travel_m:.1f} cm |",
                  flush=True)


if __name__ == "__main__":
    main()
