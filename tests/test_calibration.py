"""Calibration records, conversions, Froude scaling and the guided procedure."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from calibration.convert import JointConverter, signed32
from calibration.procedure import CalibrationError, run_procedure
from calibration.prompts import ScriptedPrompts
from calibration.record import Calibration, JointCalibration
from calibration.scaling import adapt_brain, time_factor
from controller.brain import BrainConfig
from controller.errors import FileFormatError, TrexError
from hw.bus import DynamixelBus
from hw.control_table import MODELS
from hw.virtual.bus import VirtualBus
from hw.virtual.chain import VirtualChain
from trex.models import calibration_for_model

GOOD = json.loads(calibration_for_model("tail").to_json())


def mutate(path: str, value):
    d = json.loads(json.dumps(GOOD))
    *keys, last = path
    target = d
    for k in keys:
        target = target[k]
    if value is KeyError:
        del target[last]
    else:
        target[last] = value
    return d


@pytest.mark.parametrize("path, value, needle", [
    (("version",), 7, "version: 7 is not a calibration version"),
    (("joints",), [], "joints: missing or empty"),
    (("joints", 2, "servo_id"), 1, "joints[2].servo_id: duplicate servo ID 1"),
    (("joints", 1, "joint"), "left_hip", "joints[1].joint: duplicate joint"),
    (("joints", 0, "min_ticks"), 3000, "joints[0].min_ticks: min 3000 must be below max"),
    (("joints", 0, "max_ticks"), 5000, "joints[0].max_ticks: 5000 is outside the servo's range"),
    (("joints", 3, "zero_ticks"), 1.5, "joints[3].zero_ticks: must be a whole number"),
    (("joints", 3, "direction"), 0, "joints[3].direction: must be 1 or -1"),
    (("joints", 4, "servo_model"), "ax12", "joints[4].servo_model: 'ax12' is not one of"),
    (("joints", 5, "max_ticks"), KeyError, "joints[5].max_ticks: missing"),
    (("rig_scale",), float("nan"), "rig_scale: must be a number"),
    (("joints", 0, "servo_id"), True, "joints[0].servo_id: must be a whole number"),
    (("joints", 1, "position_gains"), {"p": 900, "i": 0}, "joints[1].position_gains: must be"),
    (("joints", 1, "position_gains"), {"p": 20000, "i": 0, "d": 0},
     "joints[1].position_gains: must be"),
])
def test_validation_names_the_file_and_the_field(tmp_path, path, value, needle):
    f = tmp_path / "c.json"
    f.write_text(json.dumps(mutate(path, value)))
    with pytest.raises(FileFormatError) as e:
        Calibration.load(f)
    assert str(e.value).startswith(str(f)) and needle in str(e.value)


def test_position_gains_round_trip_and_default_to_none(tmp_path):
    d = mutate(("joints", 2, "position_gains"), {"p": 900, "i": 10, "d": 3000})
    calib = Calibration.from_dict(d)
    assert calib.joints[2].position_gains == (900, 10, 3000)
    assert calib.joints[0].position_gains is None  # the servo model's factory values
    f = tmp_path / "c.json"
    calib.save(f)
    assert Calibration.load(f) == calib
    assert "position_gains" not in json.loads(f.read_text())["joints"][0]


def test_missing_joint_and_non_json_are_refused(tmp_path):
    calib = Calibration.from_dict(GOOD)
    with pytest.raises(FileFormatError, match="missing joint"):
        calib.require_joints(("left_hip", "tail_1"), "rig.json")
    f = tmp_path / "x.json"
    f.write_text("{not json")
    with pytest.raises(FileFormatError, match="not a JSON calibration file"):
        Calibration.load(f)


def test_check_cli_exit_codes(tmp_path):
    good, bad = tmp_path / "good.json", tmp_path / "bad.json"
    good.write_text(json.dumps(GOOD))
    bad.write_text(json.dumps(mutate(("joints", 0, "direction"), 2)))
    run = lambda f: subprocess.run([sys.executable, "-m", "trex.cli", "calibrate",  # noqa: E731
                                    "--check", str(f)], capture_output=True, text=True,
                                   timeout=60)
    assert run(good).returncode == 0
    r = run(bad)
    assert r.returncode == 2 and "joints[0].direction" in r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def one_joint(zero: int, direction: int, lo: int, hi: int) -> Calibration:
    return Calibration((JointCalibration("j", 1, "xl430", zero, direction, lo, hi),))


@settings(max_examples=400, deadline=None)
@given(zero=st.integers(0, 4095), below=st.integers(10, 1800), above=st.integers(10, 1800),
       direction=st.sampled_from([1, -1]), where=st.floats(-0.05, 1.05))
@example(zero=1614, below=1614, above=1800, direction=1, where=-0.05)  # a 3 414-tick range
def test_radians_ticks_round_trip_including_the_wrap(zero, below, above, direction, where):
    """Any angle within the calibrated range (and 5 % past its ends, where a reading
    can cross 0/4095 on a servo calibrated near the wrap) converts and reads back.

    A reading is placed on the turn nearest the range's centre, so this holds while the
    range and its margins span under a turn (here at most 3 600 ticks · 1.1)."""
    lo, hi = max(0, zero - below), min(4095, zero + above)
    conv = JointConverter(one_joint(zero, direction, lo, hi))
    ticks = lo + where * (hi - lo)  # where ∈ [−0.05, 1.05]
    angle = direction * (ticks - zero) / (4096 / (2 * math.pi))
    sent = conv.rad_to_ticks(np.array([angle]))
    back = conv.ticks_to_rad(sent % 4096)  # what a single-turn servo reports
    assert abs(back[0] - angle) <= math.pi / 4096 + 1e-12


@settings(max_examples=300, deadline=None)
@given(zero=st.integers(-1_000_000, 1_000_000), direction=st.sampled_from([1, -1]),
       angle=st.floats(-200.0, 200.0))
def test_extended_position_signed_values_round_trip(zero, direction, angle):
    conv = JointConverter(one_joint(2048, direction, 0, 4095), extended=True)
    conv.zero = np.array([float(zero)])
    ticks = int(conv.rad_to_ticks(np.array([angle]))[0])
    raw = ticks & 0xFFFFFFFF  # as the 4-byte register holds it
    assert signed32(raw) == ticks
    assert abs(conv.ticks_to_rad(np.array([signed32(raw)]))[0] - angle) <= math.pi / 4096 + 1e-9


@settings(max_examples=200, deadline=None)
@given(rad_s=st.floats(-6.0, 6.0), direction=st.sampled_from([1, -1]))
def test_velocity_units_round_trip(rad_s, direction):
    conv = JointConverter(one_joint(2048, direction, 0, 4095))
    units = conv.rad_s_to_velocity_units(np.array([rad_s]))
    unit = 2 * math.pi * 0.229 / 60  # one velocity unit in rad/s
    assert abs(conv.velocity_units_to_rad_s(units)[0] - rad_s) <= unit / 2 + 1e-12


def test_wrap_near_zero_tick():
    conv = JointConverter(one_joint(20, 1, 0, 400))
    assert conv.ticks_to_rad(np.array([4090]))[0] == pytest.approx(-26 * 2 * math.pi / 4096)


def test_froude_scaling_of_time_and_the_brain():
    assert time_factor(1.0, 1 / 20) == pytest.approx(math.sqrt(20))
    b = adapt_brain(BrainConfig(), 1.0, 0.05)
    assert b.t_r == pytest.approx(5.0 * math.sqrt(20))
    assert b.t_a == pytest.approx(2.5 * math.sqrt(20))
    assert b.distance_scale_m == pytest.approx(0.75)
    assert b.a == BrainConfig().a  # shape parameters unchanged
    # the reflexes' times run √20 faster too; gains without a time in them do not change
    r = adapt_brain(BrainConfig(knee_lead=1.0, knee_unfold_s=0.2, pitch_gain=0.3,
                                pitch_rate_gain=-0.2, pitch_rate_s=0.3, steer_gain=2.0),
                    1.0, 0.05)
    assert r.knee_lead_s == pytest.approx(0.24 / math.sqrt(20))
    assert r.knee_unfold_s == pytest.approx(0.2 / math.sqrt(20))
    assert r.pitch_rate_gain == pytest.approx(-0.2 / math.sqrt(20))
    assert r.pitch_rate_s == pytest.approx(0.3 / math.sqrt(20))
    assert (r.pitch_gain, r.steer_gain, r.knee_lead, r.ramp_s) == (0.3, 2.0, 1.0, 1.0)
    assert adapt_brain(r, 0.05, 0.05) == r  # the same scale: unchanged


@pytest.fixture
def virtual_rig():
    chain = VirtualChain({i: MODELS["xl430"] for i in range(1, 4)})
    bus = VirtualBus(chain)
    bus.start()
    dyn = DynamixelBus(bus.path)
    dyn.open()
    yield chain, dyn
    dyn.close()
    bus.stop()


def move(chain, dxl_id: int, shaft: float):
    def action():
        with chain.lock:
            chain.plant.move_by_hand(dxl_id - 1, shaft)
    return action


def test_guided_procedure_with_scripted_answers(virtual_rig, tmp_path):
    chain, bus = virtual_rig
    chain.servos[0].set("torque_enable", 1)
    script = [lambda: [move(chain, i, z)() for i, z in ((1, 2000), (2, 2100), (3, 1900))],
              move(chain, 1, 2500), move(chain, 1, 1200),  # hip: + is up in ticks
              move(chain, 2, 1500), move(chain, 2, 2900),  # knee mounted mirrored
              move(chain, 3, 2300), move(chain, 3, 1600)]
    prompts = ScriptedPrompts(script)
    calib = run_procedure(bus, ["left_hip", "left_knee", "left_ankle"], [1, 2, 3], prompts)
    assert not chain.servos[0].torque_on  # torque was switched off first
    hip, knee, ankle = calib.joints
    assert (hip.zero_ticks, hip.direction, hip.min_ticks, hip.max_ticks) == (2000, 1, 1210, 2490)
    assert (knee.zero_ticks, knee.direction, knee.min_ticks, knee.max_ticks) == \
        (2100, -1, 1510, 2890)
    assert ankle.direction == 1 and ankle.zero_ticks == 1900
    assert any("min 1200" in line for line in prompts.live_lines)  # live min/position/max
    path = tmp_path / "rig.json"
    calib.save(path)
    assert Calibration.load(path) == calib


def test_procedure_with_write_eeprom_and_check_against_servos(virtual_rig, tmp_path):
    from calibration.procedure import check_against_servos, store_in_eeprom

    chain, bus = virtual_rig
    script = [lambda: [move(chain, i, 1800)() for i in (1, 2, 3)]]
    for i in (1, 2, 3):
        script += [move(chain, i, 2300), move(chain, i, 1300)]
    calib = run_procedure(bus, ["a", "b", "c"], [1, 2, 3], ScriptedPrompts(script),
                          write_eeprom=True)
    j = calib.joints[0]
    assert j.zero_ticks == 2048 and j.homing_offset == 248
    assert chain.servos[0].get("homing_offset") == 0  # nothing in EEPROM before the file
    store_in_eeprom(calib, bus)
    assert chain.servos[0].get("homing_offset") == 248
    assert chain.servos[0].get("max_position_limit") == j.max_ticks == 2300 - 10 + 248
    for i in (1, 2, 3):
        move(chain, i, 1800)()
    assert check_against_servos(calib, bus, "rig.json") == []
    chain.servos[1].set("homing_offset", 0)
    problems = check_against_servos(calib, bus, "rig.json")
    assert problems and "servo 2 (b) has Homing Offset 0" in problems[0]


def test_procedure_refuses_a_joint_that_did_not_move(virtual_rig):
    chain, bus = virtual_rig
    script = [lambda: None, move(chain, 1, 2060), move(chain, 1, 2040)]
    with pytest.raises(CalibrationError, match="barely moved"):
        run_procedure(bus, ["a"], [1], ScriptedPrompts(script))


def test_calibrate_refuses_an_unwritable_out_before_touching_a_servo(tmp_path):
    import trex

    chain = VirtualChain({i: MODELS["xl430"] for i in (1, 2, 3)})
    with VirtualBus(chain) as vbus:
        for out in (tmp_path / "missing" / "c.json", tmp_path / "c.txt", tmp_path):
            with pytest.raises(TrexError):
                trex.calibrate(vbus.path, out, joints=("a", "b", "c"), write_eeprom=True)
        assert chain.packets_handled == 0


def test_calibration_constants_match_the_servo_tables():
    from calibration import convert, record
    from hw import control_table

    assert convert.TICKS_PER_TURN == control_table.TICKS_PER_TURN
    assert convert.VELOCITY_UNIT_RPM == control_table.VELOCITY_UNIT_RPM
    assert set(record.SERVO_MODELS) == set(control_table.MODELS)
    from calibration import procedure

    assert procedure.HOMING_VALID == control_table.HOMING_VALID


def test_check_refuses_a_zero_outside_its_own_limits(tmp_path):
    d = json.loads(calibration_for_model("tail").to_json())
    d["joints"][0]["zero_ticks"] = 100  # limits 1265–2700
    path = tmp_path / "c.json"
    path.write_text(json.dumps(d))
    with pytest.raises(FileFormatError, match=r"joints\[0\].zero_ticks: 100 lies outside"):
        Calibration.load(path)


def test_an_aborted_procedure_leaves_the_servos_offsets_as_they_were(virtual_rig):
    chain, bus = virtual_rig
    for s in chain.servos:
        s.set("homing_offset", 100)

    def abort() -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_procedure(bus, ["a", "b", "c"], [1, 2, 3], ScriptedPrompts([abort]),
                      write_eeprom=True)
    assert [s.get("homing_offset") for s in chain.servos] == [100, 100, 100]


def test_without_eeprom_the_file_records_the_offsets_the_servos_hold(virtual_rig):
    chain, bus = virtual_rig
    for s in chain.servos:
        s.set("homing_offset", 100)
    script = [lambda: [move(chain, i, 1800)() for i in (1, 2, 3)]]
    for i in (1, 2, 3):
        script += [move(chain, i, 2300), move(chain, i, 1300)]
    calib = run_procedure(bus, ["a", "b", "c"], [1, 2, 3], ScriptedPrompts(script))
    j = calib.joints[0]
    assert j.homing_offset == 100 and j.zero_ticks == 1900  # what the servo reads there
    from calibration.procedure import check_against_servos

    for i in (1, 2, 3):
        move(chain, i, 1800)()
    assert check_against_servos(calib, bus, "rig.json") == []


def test_write_eeprom_refuses_an_offset_the_servo_would_ignore(virtual_rig):
    chain, bus = virtual_rig
    script = [lambda: [move(chain, i, 600)() for i in (1, 2, 3)]]
    for i in (1, 2, 3):
        script += [move(chain, i, 900), move(chain, i, 300)]
    with pytest.raises(CalibrationError, match="ignores such a Homing Offset"):
        run_procedure(bus, ["a", "b", "c"], [1, 2, 3], ScriptedPrompts(script),
                      write_eeprom=True)
    assert all(s.get("homing_offset") == 0 for s in chain.servos)
