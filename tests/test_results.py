"""The committed results still hold with the current code (issue 9).

Each committed best genome is replayed for its full 50 s episode; it must come within
1.5 m of the destination (closest eye, in the ground plane), never fall, and end inside
its height band. A change to the model, controller or evaluator that breaks a result
fails here instead of silently.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import trex

RESULTS = Path(__file__).resolve().parents[1] / "results"
REACH_M = 1.5


@pytest.mark.parametrize("model", ["tail", "biped"])
def test_committed_genome_reaches_the_destination_upright(model):
    path = RESULTS / model / "best.npz"
    if not path.exists():
        pytest.skip(f"{path} is not committed yet")
    g = trex.read_genome(path, model=model)
    assert g.steps == 3000  # the paper's 50 s episode
    rep = trex.replay(path).to_dict()
    assert rep["min_eye_distance_m"] <= REACH_M, rep
    assert not rep["fell"], rep
    assert rep["in_band_fraction"] >= 0.99, rep
    assert rep["fitness"] == g.meta.fitness  # bit-exact replay


@pytest.mark.parametrize("folder", sorted(p.name for p in RESULTS.iterdir()
                                          if (p / "config.toml").is_file()))
def test_committed_run_folders_rerun_from_their_config(folder):
    """`trex evolve --config results/<run>/config.toml` is the run: its config loads, and the
    genome it wrote says the same model, steps and brain."""
    cfg = trex.config_from_dict(trex.load_config(RESULTS / folder / "config.toml"))
    g = trex.read_genome(RESULTS / folder / "best.npz")
    assert (g.model, g.steps, g.scale) == (cfg.model, cfg.steps, cfg.scale)
    assert g.brain == cfg.brain_config()
