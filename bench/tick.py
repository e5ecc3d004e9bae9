"""Benchmark one control tick (observation → ANN → CPG → joint targets).

    python bench/tick.py            # population 200 and a single controller

Targets (issue 3): ≤ 100 µs for 200 controllers, ≤ 30 µs for one, on one core.
Prints the median of several repeats of many ticks each, in µs per tick.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import timeit

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the target says
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from controller.brain import BrainConfig, Controller
from controller.genome import N_GENES
from controller.interfaces import BodyState, JointLimits
from trex.genomes import read_genome

JOINTS = ("left_hip", "left_knee", "left_ankle", "right_hip", "right_knee", "right_ankle")


# The steering tail gait's brain (results/steering/tail/mirrored.npz, the committed tail
# until 2026-12-23): swing-skew steering, arrival and mirrored-turn reflexes on.
REFLEXES = BrainConfig(steer_gain=-4.0, steer_max=1.3, stop_radius_m=1.0,
                       mirror_right_turns=True)
KNEE_LEAD = BrainConfig(knee_lead=1.0)  # the knee lead alone
COMMITTED_TAIL = "results/tail/best.npz"  # its brain as committed: read, not copied here


def tick_us(population: int, ticks: int = 4000, repeats: int = 7,
            brain: BrainConfig | None = None) -> float:
    rng = np.random.default_rng(0)
    limits = JointLimits(np.array([-1.2, -0.2, -1.4] * 2), np.array([1.0, 2.0, 1.0] * 2))
    stance = np.array([-0.35, 0.7, -0.35] * 2)
    genomes = rng.uniform(-4, 4, (population, N_GENES))
    c = Controller(genomes, brain or BrainConfig(), JOINTS, limits, stance)
    lead = (population,) if population > 1 else ()
    d = rng.normal(size=(*lead, 2, 3))
    body = BodyState(
        eye_pos=rng.normal(0, 1, (*lead, 2, 3)) + [0, 0, 4],
        eye_dir=d / np.linalg.norm(d, axis=-1, keepdims=True),
        destination=np.broadcast_to([15.0, 0.0, 0.0], (*lead, 3)),
        pitch=rng.normal(0, 0.1, lead), roll=rng.normal(0, 0.1, lead),
        torso_height=np.full(lead, 4.7),
    )
    q = np.tile(stance, (population, 1))
    c.reset(q)
    for _ in range(120):  # past the start ramp: measure the steady tick
        c.tick(body, q)
    times = timeit.repeat(lambda: c.tick(body, q), number=ticks, repeat=repeats)
    return float(np.median(times) / ticks * 1e6)


def main() -> None:
    result = {"tick_us_population_200": tick_us(200), "tick_us_single": tick_us(1),
              "reflexes_tick_us_population_200": tick_us(200, brain=REFLEXES),
              "reflexes_tick_us_single": tick_us(1, brain=REFLEXES),
              "knee_lead_tick_us_population_200": tick_us(200, brain=KNEE_LEAD),
              "knee_lead_tick_us_single": tick_us(1, brain=KNEE_LEAD)}
    # The committed tail's brain (knee lead, hip yaw, arrival, mirror, sight filter), and
    # the same without the sight filter: what filtering the eyes costs in the tick.
    tail = read_genome(COMMITTED_TAIL).brain
    unfiltered = dataclasses.replace(tail, eye_distance_filter_s=0.0)
    result.update({"committed_tail_tick_us_population_200": tick_us(200, brain=tail),
                   "committed_tail_tick_us_single": tick_us(1, brain=tail),
                   "unfiltered_tail_tick_us_population_200": tick_us(200, brain=unfiltered),
                   "unfiltered_tail_tick_us_single": tick_us(1, brain=unfiltered)})
    print(f"one tick, population 200: {result['tick_us_population_200']:.1f} µs (target ≤ 100)")
    print(f"one tick, single:         {result['tick_us_single']:.1f} µs (target ≤ 30)")
    print(f"with the steering tail's reflexes (steering, arrival, mirror; about half the "
          f"rows mirrored): {result['reflexes_tick_us_population_200']:.1f} µs for 200, "
          f"{result['reflexes_tick_us_single']:.1f} µs for one")
    print(f"with the knee lead: {result['knee_lead_tick_us_population_200']:.1f} "
          f"µs for 200, {result['knee_lead_tick_us_single']:.1f} µs for one")
    print(f"with the committed tail's brain ({COMMITTED_TAIL}): "
          f"{result['committed_tail_tick_us_population_200']:.1f} µs for 200, "
          f"{result['committed_tail_tick_us_single']:.1f} µs for one; without its sight "
          f"filter {result['unfiltered_tail_tick_us_population_200']:.1f} / "
          f"{result['unfiltered_tail_tick_us_single']:.1f} µs")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
