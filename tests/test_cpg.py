"""Matsuoka–Taga CPG: oscillation condition, scaling laws, accuracy of the tick integrator."""

from __future__ import annotations

import numpy as np
import pytest

from controller.brain import PARAMETERS, BrainConfig
from controller.cpg import CpgInputs, MatsuokaCpg, two_leg_network, two_neuron_network
from controller.oscillation import pair_trace, rhythm
from tests.reference import matsuoka_rk4

DT = 1 / 60


def test_oscillates_inside_the_condition_and_settles_outside():
    # τ_r/τ_a = T_a/T_r = 0.5, so it oscillates for 1.5 < a < 1 + b = 3.5.
    for a in (1.7, 2.5, 3.3):
        r = rhythm(pair_trace(5.0, 2.5, a, 2.5, 1.0, 30, DT), DT)
        assert r.frequency_hz > 0.1 and r.amplitude > 0.1, a
    for a in (1.2, 3.8, 5.0):
        r = rhythm(pair_trace(5.0, 2.5, a, 2.5, 1.0, 30, DT), DT)
        assert r.amplitude < 1e-3, a


@pytest.mark.parametrize("k", [0.5, 2.0, 3.0])
def test_frequency_scales_with_both_rates(k):
    base = rhythm(pair_trace(4.0, 2.0, 2.0, 2.5, 1.0, 40, DT), DT).frequency_hz
    scaled = rhythm(pair_trace(4.0 * k, 2.0 * k, 2.0, 2.5, 1.0, 40 / k + 20, DT), DT)
    assert scaled.frequency_hz == pytest.approx(k * base, rel=0.03)


@pytest.mark.parametrize("u", [0.25, 0.5, 2.0])
def test_amplitude_proportional_to_tonic_input(u):
    base = rhythm(pair_trace(5.0, 2.5, 2.0, 2.5, 1.0, 30, DT), DT).amplitude
    r = rhythm(pair_trace(5.0, 2.5, 2.0, 2.5, u, 30, DT), DT)
    assert r.amplitude == pytest.approx(u * base, rel=0.05)


def _extremes():
    """Corner values the genome can produce with the default configuration."""
    cfg = BrainConfig()
    k_lo, k_hi = cfg.range("rate_scale")
    u_lo, u_hi = PARAMETERS["u_left"][1]
    b_lo, b_hi = PARAMETERS["fatigue"][1]
    return [(cfg.t_r * k, cfg.t_a * k, cfg.a, b, u)
            for k in (k_lo, 1.0, k_hi) for u in (u_lo, u_hi) for b in (b_lo, b_hi)]


def test_tick_integrator_matches_fine_reference_at_every_corner():
    """Every corner of the genome's parameter box: frequency ±2 %, amplitude ±5 %."""
    corners = np.array(_extremes())
    t_r, t_a, a, b, u = corners.T
    assert np.all(a == a[0])
    seconds = 24.0
    refs = matsuoka_rk4(two_neuron_network(a[0]), t_r, t_a, b, u, seconds, x0=[0.1, 0])
    for row, ref_trace in zip(corners, refs, strict=True):
        ref = rhythm(ref_trace, DT)
        got = rhythm(pair_trace(*row, seconds, DT), DT)
        assert ref.frequency_hz > 0, row
        assert got.frequency_hz == pytest.approx(ref.frequency_hz, rel=0.02), row
        assert got.amplitude == pytest.approx(ref.amplitude, rel=0.05), row


def test_fast_rig_rates_get_substeps_and_stay_accurate():
    # The 1:20 rig runs √20 ≈ 4.5 × faster: the integrator must add substeps by itself.
    t_r, t_a = 5.0 * 2 * 4.47, 2.5 * 2 * 4.47
    cpg = MatsuokaCpg(two_neuron_network(2.0), t_r, t_a, 2.5, DT)
    assert cpg.substeps > 1
    ref = rhythm(matsuoka_rk4(two_neuron_network(2.0), t_r, t_a, 2.5, 1.0, 6.0, h=1e-4,
                              x0=[0.1, 0])[0], DT)
    got = rhythm(pair_trace(t_r, t_a, 2.0, 2.5, 1.0, 6.0, DT), DT)
    assert got.frequency_hz == pytest.approx(ref.frequency_hz, rel=0.02)
    assert got.amplitude == pytest.approx(ref.amplitude, rel=0.05)


def test_two_leg_network_locks_legs_in_antiphase():
    cpg = MatsuokaCpg(two_leg_network(2.0, 1.0), 5.0, 2.5, 2.5, DT)
    cpg.reset(np.array([0.1, 0.0, 0.0, 0.1]))
    inputs = CpgInputs(tonic=np.ones((1, 4)))
    left, right = [], []
    for _ in range(1800):
        cpg.step(inputs)
        y = cpg.output()[0]
        left.append(y[0] - y[1])
        right.append(y[2] - y[3])
    left, right = np.array(left[900:]), np.array(right[900:])
    assert np.corrcoef(left, right)[0, 1] < -0.9
    assert rhythm(left, DT).amplitude > 0.3


def test_batched_rows_are_independent_and_equal_to_single():
    rng = np.random.default_rng(1)
    P = 7
    tonic = rng.uniform(0.3, 1.5, (P, 4))
    k = rng.uniform(0.5, 2.0, (P, 1))
    b = rng.uniform(1.5, 3.5, (P, 1))
    batch = MatsuokaCpg(two_leg_network(2.0, 1.0), 5.0, 2.5, 2.5, DT, P, max_rate_scale=2.0)
    batch.reset()
    singles = [MatsuokaCpg(two_leg_network(2.0, 1.0), 5.0, 2.5, 2.5, DT, 1, 2.0)
               for _ in range(P)]
    for s in singles:
        s.reset()
    for _ in range(300):
        batch.step(CpgInputs(tonic=tonic, rate_scale=k, fatigue=b))
        for i, s in enumerate(singles):
            s.step(CpgInputs(tonic=tonic[i:i + 1], rate_scale=k[i:i + 1], fatigue=b[i:i + 1]))
    np.testing.assert_allclose(batch.state, np.vstack([s.state for s in singles]),
                               rtol=0, atol=1e-12)


def test_cpg_command_json(capsys):
    import json

    from trex.cli import main

    assert main(["cpg", "--tr", "5", "--ta", "2.5", "--a", "2", "--b", "2.5", "--u", "1",
                 "--seconds", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    ref = rhythm(matsuoka_rk4(two_neuron_network(2.0), 5, 2.5, 2.5, 1.0, 20, x0=[0.1, 0])[0], DT)
    assert out["frequency_hz"] == pytest.approx(ref.frequency_hz, rel=0.02)
    assert out["amplitude"] == pytest.approx(ref.amplitude, rel=0.05)


def test_cpg_command_plot_and_bad_input(tmp_path, capsys):
    from trex.cli import main

    png = tmp_path / "trace.png"
    assert main(["cpg", "--seconds", "5", "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["cpg", "--tr", "nan"]) == 2
    assert main(["cpg", "--seconds", "0"]) == 2
