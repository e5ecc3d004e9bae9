"""The physical servo model: datasheet figures, loads, heat, supply, faults, its file."""

from __future__ import annotations

import json
import math

import pytest

from controller.errors import FileFormatError
from hw import protocol as p
from hw.control_table import HW_OVERHEATING, HW_OVERLOAD, MODELS
from hw.servo_physics import (
    DEFAULTS,
    REQUIRED,
    Load,
    PhysicalServo,
    parameters_document,
    read_parameters,
    write_parameters,
)
from hw.virtual.chain import VirtualChain

ADDR = {n: it.address for n, it in MODELS["xl430"].items.items()}


def patient(**changes):
    """The XL430's defaults with some changed (e.g. no Overload shutdown in a test)."""
    return type(DEFAULTS["xl430"])(**{**DEFAULTS["xl430"].to_dict(), **changes})


def stepped(model="xl430", load=None, params=None):
    """One servo on a chain whose clock the test moves (no wall clock involved)."""
    now = [0.0]
    chain = VirtualChain({1: MODELS[model]}, clock=lambda: now[0], load=load,
                         servo_params={1: params} if params else None)
    s = chain.servos[0]

    def run(seconds: float) -> None:
        end = now[0] + seconds
        while now[0] < end - 1e-9:
            now[0] = min(end, now[0] + 0.01)
            chain.tick()
    return chain, s, run


@pytest.mark.parametrize("model, rpm", [("xl430", 61.0), ("xm430", 46.0)])
def test_no_load_speed_at_full_duty_is_the_datasheets(model, rpm):
    _chain, s, run = stepped(model)
    s.write(ADDR["operating_mode"], bytes([4]))  # extended position: far goal, full duty
    s.write(ADDR["torque_enable"], b"\x01")
    s.write(ADDR["goal_position"], (200_000).to_bytes(4, "little"))
    run(1.0)
    speed_rpm = s.get("present_velocity") * 0.229
    assert speed_rpm == pytest.approx(rpm, rel=0.03)
    assert abs(s.get("present_pwm")) == 885


def test_a_heavy_arm_held_out_hangs_where_gravity_equals_the_stall_torque():
    # 2 kg at 0.1 m: 1.96 N·m of gravity at horizontal against the XL430's 1.5 N·m stall.
    _chain, s, run = stepped(load=Load(mass_kg=2.0, length_m=0.1),
                             params=patient(overload_time_s=100.0))
    s.write(ADDR["torque_enable"], b"\x01")
    s.write(ADDR["goal_position"], (2048 + 1024).to_bytes(4, "little"))  # 90° up
    run(3.0)
    angle = (s.get("present_position") - 2048) / 4096 * 2 * math.pi
    static = DEFAULTS["xl430"].stall_torque_nm
    # Between stall and stall + static friction (the shaft sticks when it stops).
    assert 2.0 * 9.81 * 0.1 * math.sin(angle) == pytest.approx(static, rel=0.05)
    assert s.get("present_load") == pytest.approx(1000, rel=0.05)  # 100 % of stall


def test_present_load_reads_the_torque_a_pendulum_needs():
    m, length = 0.3, 0.1  # 0.29 N·m at horizontal: about 20 % of stall
    _chain, s, run = stepped(load=Load(mass_kg=m, length_m=length),
                             params=patient(supply_resistance_ohm=2.0))
    s.write(ADDR["torque_enable"], b"\x01")
    s.write(ADDR["goal_position"], (2048 + 1024).to_bytes(4, "little"))
    run(2.0)
    angle = (s.get("present_position") - 2048) / 4096 * 2 * math.pi
    need = m * 9.81 * length * math.sin(angle)
    prm = DEFAULTS["xl430"]
    drive_at_stall = prm.stall_torque_nm + prm.friction_coulomb_nm + prm.friction_stribeck_nm
    # Load is the current as a share of stall current: the torque plus what friction takes.
    assert s.get("present_load") / 1000 * drive_at_stall == pytest.approx(need, abs=0.06)
    assert s.get("present_pwm") > 0
    assert s.get("present_input_voltage") <= 119  # a 2 Ω supply sags under the current


def test_a_stalled_servo_heats_up_and_shuts_down_at_its_temperature_limit():
    _chain, s, run = stepped(load=Load(mass_kg=5.0, length_m=0.1),
                             params=patient(overload_time_s=1000.0))
    s.write(ADDR["temperature_limit"], bytes([40]))
    s.write(ADDR["torque_enable"], b"\x01")
    s.write(ADDR["goal_position"], (2048 + 1024).to_bytes(4, "little"))
    start = s.get("present_temperature")
    run(1.0)
    assert s.get("present_temperature") > start  # I²R at stall: about 16 W
    run(60.0)
    assert s.get("hardware_error_status") & (1 << HW_OVERHEATING)
    assert not s.torque_on  # Overheating is in the factory Shutdown (52)
    assert s.status_error() & p.ALERT


def test_a_sustained_overload_trips_overload_error():
    prm = DEFAULTS["xl430"]
    cool = type(prm)(**{**prm.to_dict(), "thermal_resistance_k_per_w": 0.1})  # never hot
    _chain, s, run = stepped(load=Load(mass_kg=5.0, length_m=0.1), params=cool)
    s.write(ADDR["torque_enable"], b"\x01")
    s.write(ADDR["goal_position"], (2048 + 1024).to_bytes(4, "little"))
    run(prm.overload_time_s - 0.5)
    assert s.get("hardware_error_status") == 0 and s.torque_on
    run(1.0)
    assert s.get("hardware_error_status") == 1 << HW_OVERLOAD and not s.torque_on


def test_torque_off_lets_the_pendulum_swing_and_friction_stop_it():
    _chain, s, run = stepped(load=Load(mass_kg=0.2, length_m=0.1))
    s.write(ADDR["torque_enable"], b"\x01")
    s.write(ADDR["goal_position"], (2048 + 800).to_bytes(4, "little"))
    run(2.0)
    s.write(ADDR["torque_enable"], b"\x00")
    run(0.2)
    assert abs(s.get("present_velocity")) > 0  # swinging down
    run(20.0)
    # It comes to rest where gravity no longer beats the static friction.
    prm = DEFAULTS["xl430"]
    static = prm.friction_coulomb_nm + prm.friction_stribeck_nm
    deadband = math.asin(static / (0.2 * 9.81 * 0.1)) / (2 * math.pi) * 4096
    assert abs(s.get("present_position") - 2048) <= deadband + 2
    assert s.get("present_velocity") == 0
    assert s.get("present_pwm") == 0


def test_the_parameter_file_round_trips_and_is_checked(tmp_path):
    path = tmp_path / "servo.json"
    write_parameters(path, "xm430", DEFAULTS["xm430"])
    assert read_parameters(path) == ("xm430", DEFAULTS["xm430"])
    doc = json.loads(path.read_text())
    assert doc["version"] == 1 and set(REQUIRED) <= set(doc["parameters"])

    def refused(change, needle):
        d = parameters_document("xl430", DEFAULTS["xl430"])
        change(d)
        path.write_text(json.dumps(d))
        with pytest.raises(FileFormatError, match=needle):
            read_parameters(path)

    refused(lambda d: d["parameters"].update(magic=1.0), "unknown parameter 'magic'")
    refused(lambda d: d["parameters"].pop("kt_nm_per_a"), "missing parameter 'kt_nm_per_a'")
    refused(lambda d: d["parameters"].update(resistance_ohm=-1.0), "resistance_ohm")
    refused(lambda d: d["parameters"].update(armature_kgm2=0), "armature_kgm2")
    refused(lambda d: d["parameters"].update(gear_ratio=True), "gear_ratio")
    refused(lambda d: d.update(version=2), "version 2")
    refused(lambda d: d.update(servo_model="ax12"), "servo_model 'ax12'")
    refused(lambda d: d.update(extra=1), "unknown key 'extra'")
    path.write_text('{"version": 1, "servo_model": "xl430", "parameters": {"gear_ratio": NaN}}')
    with pytest.raises(FileFormatError, match="gear_ratio"):
        read_parameters(path)


def test_the_motor_alone_obeys_its_equations():
    """No load, duty 1, at rest: I = V/(R + Rs); at speed ω: I = (V − kt·N·ω)/R."""
    prm = DEFAULTS["xl430"]
    servo = PhysicalServo(prm)
    servo.set_goal(100.0)
    servo.step()
    assert servo.current == pytest.approx(prm.supply_voltage_v / (prm.resistance_ohm
                                                                  + prm.supply_resistance_ohm),
                                          rel=0.02)


def test_identify_prints_the_default_file_and_emulate_reads_it(tmp_path, capsys):
    from trex.cli import main

    out = tmp_path / "xm430.json"
    assert main(["identify", "--print-defaults", "xm430", "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == parameters_document("xm430", DEFAULTS["xm430"])
    assert read_parameters(out) == ("xm430", DEFAULTS["xm430"])
    assert main(["emulate", "--servos", "1", "--servo-model", "xl430", "--servo-params",
                 str(out), "--seconds", "0.1"]) == 2
    assert "is for xm430" in capsys.readouterr().err


def test_a_pendulum_on_the_pty_reports_what_the_model_computes():
    """dynamixel-sdk → pty → virtual XM430 with a 0.5 kg arm at 0.1 m: Present Current,
    PWM, Input Voltage and Temperature are the model's, not placeholders."""
    import dynamixel_sdk as sdk

    import trex
    from tests.conftest import patient_port, wait_until

    a = {n: it.address for n, it in MODELS["xm430"].items.items()}
    with trex.emulate(servos=1, servo_model="xm430", plant="pendulum", arm_mass_kg=0.5,
                      arm_length_m=0.1, baud=1_000_000) as chain:
        port = patient_port(chain.port)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)
        try:
            def read(name, size=2):
                value = {1: ph.read1ByteTxRx, 2: ph.read2ByteTxRx,
                         4: ph.read4ByteTxRx}[size](port, 1, a[name])[0]
                return value - (1 << 8 * size) if value >= 1 << (8 * size - 1) else value

            assert read("present_current") == 0 and read("present_pwm") == 0
            ph.write1ByteTxRx(port, 1, a["torque_enable"], 1)
            ph.write4ByteTxRx(port, 1, a["goal_position"], 2048 + 1024)  # arm horizontal
            seen: list[int] = []

            def at_rest() -> bool:  # the same position over the last 8 polls (≥ 80 ms)
                seen.append(read("present_position", 4))
                return len(set(seen[-8:])) == 1 and len(seen) >= 8 and abs(seen[-1] - 3072) < 40

            assert wait_until(at_rest, 10)
            torque = 0.5 * 9.81 * 0.1  # 0.49 N·m
            prm = DEFAULTS["xm430"]
            amps = torque / (prm.gearbox_efficiency * prm.gear_ratio * prm.kt_nm_per_a)
            # Within the friction band: the shaft stuck where the drive met gravity ± static.
            static_amps = (prm.friction_coulomb_nm + prm.friction_stribeck_nm) / (
                prm.gearbox_efficiency * prm.gear_ratio * prm.kt_nm_per_a)
            assert abs(read("present_current") * 0.00269 - amps) <= static_amps + 0.01
            pwm = read("present_pwm") / 885
            assert pwm == pytest.approx(amps * prm.resistance_ohm / 12.0, abs=0.05)
            assert read("present_input_voltage") <= 120
            assert 25 <= read("present_temperature", 1) <= 30
        finally:
            port.closePort()


@pytest.mark.parametrize("model", ["xl430", "xm430"])
def test_the_rig_actuators_are_the_default_files_linearised(model):
    """sim/ holds the numbers (it may not import hw); they are trex.servos.rig_actuator's."""
    from sim.servo_actuator import SERVOS
    from trex.servos import rig_actuator

    mapped, held = rig_actuator(model), SERVOS[model]
    for field in ("kp", "kv", "damping", "armature", "frictionloss", "force_limit"):
        assert getattr(held, field) == pytest.approx(getattr(mapped, field), rel=1e-5), field


def test_identify_recovers_a_servo_that_differs_from_the_defaults(tmp_path):
    """issue 16's proof: a virtual XL430 with a bench arm whose 'true' physics differ from
    the defaults by 20–50 %, identified through dynamixel-sdk on the pty."""
    import trex
    from trex.identification import RESTORED

    doc = parameters_document("xl430", DEFAULTS["xl430"])
    p = doc["parameters"]
    changes = {"friction_coulomb_nm": 1.4, "friction_stribeck_nm": 0.7,
               "friction_viscous_nms": 1.5, "armature_kgm2": 1.3, "kt_nm_per_a": 0.8,
               "resistance_ohm": 1.25, "gearbox_efficiency": 0.8}
    for k, f in changes.items():
        p[k] *= f
    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps(doc))
    out = tmp_path / "fit.json"
    with trex.emulate(servos=1, plant="pendulum", arm_mass_kg=0.2, arm_length_m=0.1,
                      servo_params=truth, baud=1_000_000) as chain:
        servo = chain.chain.servos[0]
        servo.set("max_position_limit", 3000)  # a rig's own limit, kept through the bench
        before = {item: servo.get(item) for item in RESTORED}
        r = trex.identify(chain.port, 1, 0.2, 0.1, out)
        torque = servo.get("torque_enable")
        after = {item: servo.get(item) for item in RESTORED}
    assert torque == 0  # off at the end
    assert after == before  # the bench's settings undone
    model, fitted = read_parameters(out)
    assert model == "xl430"
    for k in ("friction_coulomb_nm", "friction_viscous_nms", "armature_kgm2", "kt_nm_per_a",
              "resistance_ohm", "gearbox_efficiency"):
        assert getattr(fitted, k) == pytest.approx(p[k], rel=0.15), k
    static = fitted.friction_coulomb_nm + fitted.friction_stribeck_nm
    assert static == pytest.approx(p["friction_coulomb_nm"] + p["friction_stribeck_nm"],
                                   rel=0.15)
    assert r.held_out_rms_deg_fitted * 5 <= r.held_out_rms_deg_defaults


def test_identify_refuses_bad_input_in_one_line(tmp_path, capsys):
    from trex.cli import main

    out = str(tmp_path / "fit.json")
    assert main(["identify", "--port", "/dev/null", "--id", "1", "--arm-mass", "0",
                 "--arm-length", "0.1", "--out", out]) == 2
    assert "--arm-mass must be a positive number" in capsys.readouterr().err
    assert main(["identify", "--id", "1"]) == 2
    assert "needs --port" in capsys.readouterr().err
    import trex

    with trex.emulate(servos=1, baud=1_000_000) as chain:
        assert main(["identify", "--port", chain.port, "--id", "7", "--arm-mass", "0.2",
                     "--arm-length", "0.1", "--out", out]) == 2
    assert "no reply from servo ID(s) [7]" in capsys.readouterr().err


class _TickBus:
    """A bus whose one servo answers the bench's block read with these Realtime Ticks."""

    def __init__(self, ticks):
        self.ticks = iter(ticks)

    def read_block(self, dxl_id, address, length):
        raw = bytearray(length)
        raw[0:2] = next(self.ticks).to_bytes(2, "little")
        raw[132 - address:136 - address] = (2048).to_bytes(4, "little")
        return bytes(raw)


def test_identify_times_samples_by_the_servos_realtime_tick_across_its_wrap(monkeypatch):
    """Sample times come from Realtime Tick(120), unwrapped past 32 767 ms; a tick that
    stands still while the host's clock runs is refused in one line, not fitted."""
    from controller.errors import TrexError
    from trex import identification

    host = iter([0.5 * k for k in range(200)])  # the host's clock: half a second a sample
    monkeypatch.setattr(identification.time, "monotonic", lambda: next(host))
    bench = identification._Bench(_TickBus([32760, 32766, 2, 2, 10]), 1, MODELS["xl430"])
    for _ in range(5):
        bench.sample()
    assert [row[0] for row in bench.rows] == pytest.approx([0, 0.006, 0.010, 0.010, 0.018])
    stuck = identification._Bench(_TickBus([0] * 6), 1, MODELS["xl430"])
    for _ in range(6):
        stuck.sample()
    with pytest.raises(TrexError, match="Realtime Tick"):
        stuck.recording()
