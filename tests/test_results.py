"""The committed results still hold with the current code (issue 9).

Each committed best genome is replayed for its full 50 s episode; it must come within
1.5 m of the destination (closest eye, in the ground plane), never fall, and end inside
its height band. A change to the model, controller or evaluator that breaks a result
fails here instead of silently.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from controller import genome as genome_io
from sim.evolve import brain_from_dict
from sim.replay import replay, report
from sim.variants import build_variant

RESULTS = Path(__file__).resolve().parents[1] / "results"
REACH_M = 1.5


@pytest.mark.parametrize("model", ["tail", "biped"])
def test_committed_genome_reaches_the_destination_upright(model):
    path = RESULTS / model / "best.npz"
    if not path.exists():
        pytest.skip(f"{path} is not committed yet")
    vec, meta = genome_io.load(path, model=model)
    built = build_variant(model)
    steps = int(meta.extra["steps"])
    assert steps == 3000  # the paper's 50 s episode
    result, _ = replay(built, vec, brain_from_dict(meta.extra["brain"]), steps)
    rep = report(result, steps)
    assert rep["min_eye_distance_m"] <= REACH_M, rep
    assert not rep["fell"], rep
    assert rep["in_band_fraction"] >= 0.99, rep
    assert rep["fitness"] == pytest.approx(meta.fitness, rel=1e-9)  # bit-exact replay
