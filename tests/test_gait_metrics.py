"""Gait figures from the contacts: consistent with Newton, measuring what they say, and the
evaluator's batched figures equal to a contact-by-contact re-simulation."""

from __future__ import annotations

import numpy as np
import pytest

import trex
from controller.brain import CONTROL_DT
from trex.cli import main


@pytest.fixture(scope="module")
def tail():
    return trex.replay("results/paper/tail/best.npz", steps=1200, audit=True).to_dict()


def test_the_ground_carries_the_weight_and_impulses_balance(tail):
    g = tail["gait_audit"]
    # Over 20 s from rest the ground's vertical impulse is the weight's, within 2 %.
    assert g["vertical_impulse_body_weight_s"] == pytest.approx(20.0, rel=0.02)
    shares = g["vertical_impulse_share"]
    assert sum(shares.values()) == pytest.approx(1.0, abs=1e-9)
    # Horizontal impulses of all parts sum to the body's forward momentum, which is small.
    net = sum(g["net_horizontal_impulse_n_s"].values())
    weight_impulse = 7700 * 9.81 * 20.0
    assert abs(net) < 0.01 * weight_impulse


def test_figures_are_in_their_ranges(tail):
    g = tail["gait"]
    for foot in ("left_foot", "right_foot"):
        assert 0 < g["duty_factor"][foot] < 1 and g["foot_slip_m"][foot] >= 0
    assert g["peak_ground_force_bw"] >= 1 and g["deepest_penetration_m"] >= 0
    assert g["mean_speed_m_s"] == pytest.approx(g["distance_m"] / 20.0)
    assert g["cadence_steps_s"] > 0 and g["mechanical_cost_of_transport"] > 0


def test_the_start_drop_is_not_the_peak_ground_force():
    """Each body starts 10 mm up and lands in its first 0.1 s at over 2.5 body weights
    (the anatomical one standing); the peak counts from SETTLE_S, when that is over."""
    import mujoco

    from sim.contacts import SETTLE_TICKS, body_weight_n
    from sim.variants import build_variant

    m = build_variant("anatomical").model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    total, f6 = [], np.zeros(6)
    for _ in range(SETTLE_TICKS * round(CONTROL_DT / m.opt.timestep)):
        mujoco.mj_step(m, d)
        normal = 0.0
        for i in range(d.ncon):  # only the feet touch: every contact is with the ground
            mujoco.mj_contactForce(m, d, i, f6)
            normal += f6[0]  # the contact frame's first axis is its normal
        total.append(normal)
    assert max(total) / body_weight_n(m) > 2.5  # the drop, in the settling window
    r = trex.replay("results/knee-lead/anatomical/best.npz", steps=2 * SETTLE_TICKS,
                    audit=True).to_dict()
    for figures in (r["gait"], r["gait_audit"]):
        assert 0.9 < figures["peak_ground_force_bw"] < 1.5  # standing, still in the ramp


def test_replay_prints_the_gait(capsys):
    assert main(["replay", "results/paper/tail/best.npz", "--steps", "300"]) == 0
    out = capsys.readouterr().out
    assert "gait:" in out and "weight on feet" in out


def test_the_evaluator_figures_equal_the_contact_by_contact_audit(tail):
    """Sensors summed with numpy (no per-contact Python) against mj_contactForce and
    mj_objectVelocity read contact by contact on a re-simulation of the recording."""
    g, a = tail["gait"], tail["gait_audit"]
    for key in ("duty_factor", "stride_length_m", "foot_slip_m", "vertical_impulse_share",
                "duty_factor_walking", "stride_length_walking_m"):
        for part, value in a[key].items():
            assert g[key][part] == pytest.approx(value, rel=1e-3, abs=1e-4), (key, part)
    for key in ("net_horizontal_impulse_n_s", "net_horizontal_impulse_walking_n_s"):
        for part, impulse in a[key].items():
            assert g[key][part] == pytest.approx(impulse, rel=1e-3, abs=50.0), (key, part)
    for key in ("cadence_steps_s", "peak_ground_force_bw", "deepest_penetration_m",
                "foot_slip_per_distance", "mean_speed_m_s", "speed_until_arrival_m_s",
                "double_support_fraction", "feet_off_fraction", "airborne_fraction",
                "speed_walking_m_s", "cadence_walking_steps_s", "walking_time_s"):
        assert g[key] == pytest.approx(a[key], rel=1e-3), key
    # Work per substep (evaluator) against per tick (audit): close, not equal.
    assert g["mechanical_cost_of_transport"] == pytest.approx(
        a["mechanical_cost_of_transport"], rel=0.05)


def test_a_foot_dragged_along_the_ground_slips_its_whole_travel():
    """A known answer: a frictionless box 'foot' gliding over the ground at 1 m/s beside
    one standing still."""
    from sim.contacts import ContactAccumulator
    from sim.readout import SensorLayout

    m, d = _dragged_feet()
    layout = SensorLayout.of(m, ("left_hip", "right_hip"), np.zeros(3))
    acc = ContactAccumulator(layout, 1, m.opt.timestep, weight_n=2 * 100 * 9.81)
    import mujoco

    d.qvel[0] = 1.0  # the left foot's x (qvel: left x, left z, right x, right z)
    for tick in range(60):  # 1 s in 1/60 s ticks of 4 substeps
        sd = np.empty((1, 4, m.nsensordata))
        for k in range(4):
            mujoco.mj_step(m, d)
            sd[0, k] = d.sensordata
        acc.add(sd, slice(None), tick)
    s = acc.summary()
    assert s.foot_slip_m[0, 0] == pytest.approx(1.0, rel=0.03)
    assert s.foot_slip_m[0, 1] == pytest.approx(0.0, abs=1e-3)
    assert s.touchdowns[0].tolist() == [1, 1]


def _dragged_feet():
    """Two 100 kg boxes on a plane, the left one on a slide joint, with the builder's
    sensor names (contact_*_foot, *_sole_*, ground_mindist, joint force/qvel)."""
    import mujoco

    xml = """<mujoco><option timestep="0.0041666666666666666"/>
    <worldbody><geom name="ground" type="plane" size="9 9 .1" condim="1"/>
    <body name="left_foot" pos="0 0.5 0.05"><joint name="left_hip" type="slide" axis="1 0 0"/>
      <joint name="left_drop" type="slide" axis="0 0 1"/>
      <geom name="left_foot" type="box" size=".4 .2 .05" mass="100" condim="1"/>
      <site name="left_sole" pos="0 0 -0.05"/></body>
    <body name="right_foot" pos="0 -0.5 0.05"><joint name="right_hip" type="slide" axis="1 0 0"/>
      <joint name="right_drop" type="slide" axis="0 0 1"/>
      <geom name="right_foot" type="box" size=".4 .2 .05" mass="100"/>
      <site name="right_sole" pos="0 0 -0.05"/></body></worldbody>
    <actuator><motor name="l" joint="left_hip"/><motor name="r" joint="right_hip"/></actuator>
    <sensor>
      <contact name="contact_left_foot" geom1="ground" body2="left_foot" data="found force pos"
               reduce="netforce" num="1"/>
      <contact name="contact_right_foot" geom1="ground" body2="right_foot"
               data="found force pos" reduce="netforce" num="1"/>
      <framepos name="left_sole_pos" objtype="site" objname="left_sole"/>
      <framelinvel name="left_sole_linvel" objtype="site" objname="left_sole"/>
      <frameangvel name="left_sole_angvel" objtype="site" objname="left_sole"/>
      <framepos name="right_sole_pos" objtype="site" objname="right_sole"/>
      <framelinvel name="right_sole_linvel" objtype="site" objname="right_sole"/>
      <frameangvel name="right_sole_angvel" objtype="site" objname="right_sole"/>
      <contact name="ground_mindist" geom1="ground" data="found dist" reduce="mindist" num="1"/>
      <jointpos name="left_hip_qpos" joint="left_hip"/><jointpos name="right_hip_qpos"
        joint="right_hip"/>
      <jointvel name="left_hip_qvel" joint="left_hip"/><jointvel name="right_hip_qvel"
        joint="right_hip"/>
      <actuatorfrc name="left_hip_force" actuator="l"/><actuatorfrc name="right_hip_force"
        actuator="r"/>
      <framepos name="eye_left_pos" objtype="site" objname="left_sole"/>
      <framepos name="eye_right_pos" objtype="site" objname="right_sole"/>
      <framexaxis name="eye_left_dir" objtype="site" objname="left_sole"/>
      <framexaxis name="eye_right_dir" objtype="site" objname="right_sole"/>
    </sensor></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    for _ in range(100):  # settle
        mujoco.mj_step(m, d)
    return m, d


def test_the_contact_fall_rule_is_the_first_touch_of_head_neck_torso_or_tail():
    from sim.evaluator import EpisodeSpec, PopulationEvaluator
    from tests.conftest import built

    g = trex.read_genome("results/paper/biped/best.npz")
    rng = np.random.default_rng(3)  # unevolved brains: most of them fall within seconds
    genomes = rng.uniform(-0.25, 0.25, (6, g.vector.size))
    out = {}
    for rule in ("height", "contact"):
        with PopulationEvaluator(built("biped"), g.brain,
                                 EpisodeSpec(steps=900, fall_rule=rule)) as ev:
            out[rule] = ev.evaluate(genomes)
    c = out["contact"]
    first_touch = np.fmin(c.contacts.body_touch_time_s, c.contacts.tail_touch_time_s)
    assert c.fell.any()
    fell_by_band = out["height"].fell_time_s
    np.testing.assert_allclose(c.fell_time_s, np.fmin(first_touch, fell_by_band))
    # The rule changes the verdict, not E (eq. (5) stays the paper's without early stop).
    np.testing.assert_array_equal(c.fitness, out["height"].fitness)
    with pytest.raises(ValueError):
        EpisodeSpec(fall_rule="maybe")


def test_the_walk_figures_count_only_the_ticks_the_body_walks():
    """Standing (every neuron's drive gated off by a 100 m arrival radius) is not walking:
    of 240 ticks only the settling after reset counts, where the same genomes with the
    drive on walk nearly the whole time until they fall (walking ends at a fall). A body
    that never walks has no walk figures."""
    from controller.brain import CONTROL_DT, BrainConfig
    from controller.genome import N_GENES
    from sim.evaluator import EpisodeSpec, PopulationEvaluator
    from tests.conftest import built

    genomes = np.random.default_rng(0).uniform(-0.5, 0.5, (2, N_GENES))
    walked = {}
    for name, brain in (("on", BrainConfig()), ("gated", BrainConfig(stop_radius_m=100.0))):
        with PopulationEvaluator(built("tail"), brain, EpisodeSpec(steps=240)) as ev:
            walked[name] = ev.evaluate(genomes)
    on = walked["on"]
    until = np.where(on.fell, np.nan_to_num(on.fell_time_s) / CONTROL_DT, 240)
    assert np.all(until > 120)  # each walked at least 2 s before any fall
    assert np.all(on.contacts.walk_ticks > 0.9 * until)
    assert np.all(on.contacts.walk_ticks <= until)
    assert np.all(walked["gated"].contacts.walk_ticks < 0.35 * 240)
    from sim.gait import GaitFigures

    c = walked["gated"].contacts
    none = c._replace(walk_ticks=np.zeros(2, dtype=np.int64),
                      walking_touchdowns=np.zeros_like(c.walking_touchdowns),
                      walking_travel_m=np.zeros(2),
                      walking_forward_impulse_n_s=np.zeros_like(c.walking_forward_impulse_n_s))
    g = GaitFigures.of(none, np.full(2, 4.0), np.ones(2), np.full(2, np.nan), np.ones(2), 1.0)
    assert np.all(np.isnan(g.duty_factor_walking)) and np.all(np.isnan(g.feet_off_fraction))
    for figure in (g.speed_walking_m_s, g.cadence_walking_steps_s, g.stride_length_walking_m,
                   g.net_horizontal_impulse_walking_n_s):
        assert np.all(np.isnan(figure))


def test_walking_ends_at_the_fall(tmp_path):
    """A biped with its torso 1.9 × as heavy falls within seconds and slides on: the
    walking figures stop at the fall (before, 13.5 of its 15 s counted as walking), and
    the evaluator and the audit agree on that."""
    import re

    xml = tmp_path / "biped.xml"
    assert main(["model", "--model", "biped", "--export", str(xml)]) == 0
    text, n = re.subn(r'(<geom name="torso"[^>]*mass=")([\d.]+)',
                      lambda m: m[1] + f"{float(m[2]) * 1.9:g}", xml.read_text())
    assert n == 1
    xml.write_text(text)
    r = trex.replay("results/paper/biped/best.npz", model_file=xml, steps=900,
                    audit=True).to_dict()
    assert r["fell"] and r["fell_time_s"] < 10.0
    g, a = r["gait"], r["gait_audit"]
    assert 0 < g["walking_time_s"] <= r["fell_time_s"]
    assert g["walking_time_s"] == pytest.approx(a["walking_time_s"])
    assert g["speed_walking_m_s"] == pytest.approx(a["speed_walking_m_s"], rel=1e-3)
