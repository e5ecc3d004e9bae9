"""`trex deploy` against the virtual chain only — never a real device."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

import trex
from controller import genome as genome_io
from hw.control_table import MODELS
from hw.virtual.bus import VirtualBus
from hw.virtual.chain import VirtualChain
from hw.virtual.faults import FaultInjector, parse_faults
from tests.conftest import be_patient, patient_timeout, wait_until
from trex.cli import main
from trex.models import calibration_for_model


@pytest.fixture(scope="module")
def genome_file(tmp_path_factory):
    from tests.conftest import built

    path = tmp_path_factory.mktemp("g") / "g.npz"
    vec = np.random.default_rng(0).uniform(-2, 2, genome_io.N_GENES)
    genome_io.save(path, vec, genome_io.GenomeMeta("tail", list(built("tail").joint_names)))
    return path


@pytest.fixture
def rig(tmp_path):
    """A virtual 6-servo rig matching calibration_for_model('tail'); yields a factory."""
    buses = []

    def make(faults: str = "", seed: int = 0):
        calib = calibration_for_model("tail")
        cal_path = tmp_path / "rig.json"
        calib.save(cal_path)
        chain = VirtualChain({j.servo_id: MODELS[j.servo_model] for j in calib.joints},
                             faults=FaultInjector(parse_faults(faults), seed))
        bus = VirtualBus(chain)
        bus.start()
        buses.append(bus)
        return chain, bus.path, cal_path

    yield make
    for b in buses:
        b.stop()


def deploy(port, genome, calibration, **options):
    """trex.deploy on the virtual rig: (exit code, the --json report as a dict)."""
    report = trex.deploy(port, genome, calibration, **options)
    return report.exit_code, report.to_dict()


@contextlib.contextmanager
def open_bus(chain: VirtualChain):
    """Our DynamixelBus (dynamixel-sdk underneath) opened on a virtual chain's pty."""
    from hw.bus import DynamixelBus

    with VirtualBus(chain) as vbus:
        bus = DynamixelBus(vbus.path)
        bus.open()
        try:
            yield bus
        finally:
            bus.close()


def test_normal_run(rig, genome_file, capsys):
    chain, port, cal = rig()
    code, rep = deploy(port, genome_file, cal, duration_s=2)
    assert code == 0 and rep["outcome"] == "completed"
    # More than half the 120 periods ran: a loop whose every tick overran would run 60 at
    # most; a busy machine skips some (89 seen with both cores busy elsewhere).
    assert rep["ticks"] > 60
    assert rep["goals_outside_limits"] == 0
    for key in ("overruns", "lateness_p50_ms", "lateness_p99_ms", "lateness_max_ms",
                "bus_errors", "max_temperature_c", "min_voltage_v", "overrun_log"):
        assert key in rep
    assert len(rep["overrun_log"]) == min(rep["overruns"], 1000)
    assert rep["final_torque"] == "off"
    assert all(s.get("torque_enable") == 0 for s in chain.servos)
    assert all(s.get("return_delay_time") == 0 for s in chain.servos)
    moved = [abs(s.get("present_position") - 2048) for s in chain.servos]
    assert max(moved) > 100  # the legs ramped from straight towards the stance and walked


def test_configure_writes_the_calibrated_gains_or_the_factory_values(rig, genome_file, capsys):
    import dataclasses

    from calibration.record import Calibration

    chain, port, cal = rig()
    calib = Calibration.load(cal)
    tuned = dataclasses.replace(calib.joints[1], position_gains=(900, 12, 3000))
    Calibration((calib.joints[0], tuned, *calib.joints[2:]), calib.rig_scale).save(cal)
    for s in chain.servos:  # gains another program left behind
        s.set("position_p_gain", 100)
        s.set("position_d_gain", 50)
    code, rep = deploy(port, genome_file, cal, duration_s=0.5)
    assert code == 0 and rep["outcome"] == "completed"
    gains = {s.dxl_id: tuple(s.get(f"position_{g}_gain") for g in "pid") for s in chain.servos}
    assert gains[calib.joints[1].servo_id] == (900, 12, 3000)
    assert all(v == (640, 0, 4000) for k, v in gains.items()  # XL430-W250 factory values
               if k != calib.joints[1].servo_id)


def test_dry_run_never_writes_a_goal(rig, genome_file, capsys):
    chain, port, cal = rig()
    code, rep = deploy(port, genome_file, cal, duration_s=1, dry_run=True)
    assert code == 0 and rep["dry_run"]
    assert all(s.get("torque_enable") == 0 and s.get("present_position") == 2048
               for s in chain.servos)


def test_a_balance_reflex_on_a_static_body_is_said_to_be_off(rig, genome_file, tmp_path,
                                                            capsys):
    """A static body's pitch never changes: the user hears the reflex is off, before any
    torque, and the report keeps it; a genome without one hears nothing."""
    _chain, port, cal = rig()
    balanced = tmp_path / "balanced.npz"
    assert main(["genome", str(genome_file), "--set", "brain.pitch_rate_gain=-0.2",
                 "--out", str(balanced)]) == 0
    capsys.readouterr()
    run = ["deploy", "--port", port, "--calibration", str(cal), "--duration", "0.2",
           "--dry-run", "--json", "--genome"]
    assert main([*run, str(balanced)]) == 0
    out, err = capsys.readouterr()
    assert "warning: the genome's balance reflex" in err and "--body imu:PORT" in err
    assert json.loads(out.splitlines()[-1])["warnings"][0].startswith("the genome's balance")
    assert main([*run, str(genome_file)]) == 0
    out, err = capsys.readouterr()
    assert "warning" not in err
    assert json.loads(out.splitlines()[-1])["warnings"] == []


def test_hold_keeps_torque(rig, genome_file, capsys):
    chain, port, cal = rig()
    _code, rep = deploy(port, genome_file, cal, duration_s=0.5, hold=True)
    assert rep["final_torque"] == "hold" and all(s.torque_on for s in chain.servos)


@pytest.mark.parametrize("faults, counted", [("drop:0.05", True), ("crc:0.05", True),
                                             ("delay=40:0.02", True), ("garbage:0.05", False)])
def test_occasional_bus_faults_are_retried(rig, genome_file, capsys, faults, counted,
                                           monkeypatch):
    if not counted:  # nothing may count here, so a starved servo thread must not either
        from hw.bus import WaitingPortHandler

        monkeypatch.setattr(WaitingPortHandler, "setPacketTimeout", patient_timeout)
    chain, port, cal = rig(faults, seed=1)
    code, rep = deploy(port, genome_file, cal, duration_s=1.5)
    assert code == 0 and rep["outcome"] == "completed", rep
    # Lost or corrupt replies are retried and counted; garbage before a reply is skipped
    # by the SDK's header search and costs nothing.
    assert (sum(rep["bus_errors"].values()) > 0) == counted, rep["bus_errors"]
    assert rep["goals_outside_limits"] == 0  # … and nothing went out of bounds
    assert all(s.get("torque_enable") == 0 for s in chain.servos)


@pytest.mark.parametrize("faults, needle", [
    ("overload=120@3", "servo 3 (left_ankle) reports a hardware error: overload"),
    ("overheating=120@5", "servo 5 (right_knee) reports a hardware error: overheating"),
    ("voltage=120@1", "servo 1 (left_hip) reports a hardware error: input voltage"),
    ("silent=120@2", "consecutive failed bus cycles, last at servo 2 (left_knee)"),
])
def test_hard_faults_make_a_safe_stop_with_torque_off(rig, genome_file, capsys, faults, needle):
    chain, port, cal = rig(faults)
    code, rep = deploy(port, genome_file, cal, duration_s=4)
    assert code == 3 and needle in rep["outcome"], rep["outcome"]
    assert rep["goals_outside_limits"] == 0 and rep["ticks"] < 240
    reachable = [s for s in chain.servos if s.dxl_id not in rep["unreachable_servos"]]
    assert all(s.get("torque_enable") == 0 for s in reachable)
    if "silent" in faults:
        assert rep["unreachable_servos"] == [2]


def test_a_killed_host_leaves_the_servos_stopped_by_their_watchdog(rig, genome_file):
    chain, port, cal = rig()
    proc = subprocess.Popen([sys.executable, "-m", "trex.cli", "deploy", "--port", port,
                             "--genome", str(genome_file), "--calibration", str(cal),
                             "--duration", "60"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    # Wait until it runs: torque on, and the legs on their way from straight to the stance.
    assert wait_until(lambda: proc.poll() is None and all(s.torque_on for s in chain.servos)
                      and abs(chain.servos[1].get("present_position") - 2048) > 50, 60)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert wait_until(lambda: all(s.get("bus_watchdog") == 0xFF for s in chain.servos), 5), \
        [s.get("bus_watchdog") for s in chain.servos]
    before = [s.plant.read(s.key).position for s in chain.servos]
    ticks = chain.packets_handled
    # The host is dead: only the bus's own 5 ms ticks advance the plant now. Wait for a
    # good number of them (the plant time moves on), then check nothing moved.
    t0 = chain.plant.time
    assert wait_until(lambda: chain.plant.time - t0 > 0.2, 5)
    after = [s.plant.read(s.key).position for s in chain.servos]
    assert chain.packets_handled == ticks
    np.testing.assert_allclose(after, before, atol=1.0)  # stopped where they were


def test_missing_port_names_it_and_how_to_find_the_adapter(genome_file, tmp_path, capsys):
    cal = tmp_path / "c.json"
    calibration_for_model("tail").save(cal)
    missing = tmp_path / "no-such-adapter"  # a path that is certainly not a device
    assert main(["deploy", "--port", str(missing), "--genome", str(genome_file),
                 "--calibration", str(cal)]) == 2
    err = capsys.readouterr().err
    assert f"{missing} does not exist" in err and "ls /dev/serial/by-id" in err
    assert err.count("\n") == 1


def test_no_reply_lists_the_silent_ids_and_the_causes(tmp_path, genome_file, capsys):
    calib = calibration_for_model("tail")
    cal = tmp_path / "c.json"
    calib.save(cal)
    chain = VirtualChain({1: MODELS["xl430"], 2: MODELS["xl430"], 3: MODELS["xl430"]})
    with VirtualBus(chain) as bus:
        assert main(["deploy", "--port", bus.path, "--genome", str(genome_file),
                     "--calibration", str(cal)]) == 2
    err = capsys.readouterr().err
    assert "no reply from servo ID(s) [4, 5, 6]" in err
    for cause in ("baud", "power", "latency", "Return Delay Time"):
        assert cause in err
    assert all(s.get("torque_enable") == 0 for s in chain.servos)


def test_genome_for_other_joints_is_refused_before_torque(rig, tmp_path, capsys):
    chain, port, cal = rig()
    other = tmp_path / "other.npz"
    genome_io.save(other, np.zeros(genome_io.N_GENES),
                   genome_io.GenomeMeta("tail", ["a", "b", "c", "d", "e", "f"]))
    assert main(["deploy", "--port", port, "--genome", str(other), "--calibration",
                 str(cal)]) == 2
    assert "refusing before any torque is enabled" in capsys.readouterr().err
    assert chain.packets_handled == 0 and not any(s.torque_on for s in chain.servos)


def test_waiting_for_a_late_reply_sleeps_on_the_port_instead_of_spinning():
    chain = VirtualChain({1: MODELS["xl430"]}, faults=FaultInjector(parse_faults("delay=25")))
    with open_bus(chain) as bus:
        be_patient(bus.port)  # a starved servo thread must not make this a retry
        ser, reads = bus.port.ser, []
        original = ser.read
        ser.read = lambda n: reads.append(n) or original(n)
        assert bus.read(1, MODELS["xl430"], "present_position") == 2048
    # The SDK alone polls the non-blocking port thousands of times in 25 ms; waiting in
    # select() reads once the reply is there (a few reads: header, then the rest).
    assert 1 <= len(reads) <= 10 and bus.errors == {}


class _StaleFirstHandler:
    """A packet handler whose first reply from each servo is a late write's status packet
    (no parameters), as a reply that missed its timeout arrives on a real bus."""

    def __init__(self, real):
        self.real, self.stale = real, set()

    def __getattr__(self, name):
        return getattr(self.real, name)

    def readRx(self, port, dxl_id, length):
        if dxl_id not in self.stale:
            self.stale.add(dxl_id)
            self.real.readRx(port, dxl_id, length)  # consume the real reply
            return [], 0, 0
        return self.real.readRx(port, dxl_id, length)

    def readTxRx(self, port, dxl_id, address, length):
        if dxl_id not in self.stale:
            self.stale.add(dxl_id)
            self.real.readTxRx(port, dxl_id, address, length)
            return [], 0, 0
        return self.real.readTxRx(port, dxl_id, address, length)


def test_a_late_reply_from_the_right_servo_is_not_taken_for_the_awaited_one():
    import dynamixel_sdk as sdk

    from hw.bus import SHORT_REPLY, ErrorKeepingSyncRead

    with open_bus(VirtualChain({1: MODELS["xl430"], 2: MODELS["xl430"]})) as bus:
        bus.ph = _StaleFirstHandler(bus.ph)
        assert bus.read(1, MODELS["xl430"], "present_position") == 2048  # retried
        assert bus.errors == {SHORT_REPLY: 1}
        reader = ErrorKeepingSyncRead(bus.port, bus.ph, 126, 10)
        for i in (1, 2):
            reader.addParam(i)
        assert reader.txRxPacket() == sdk.COMM_RX_CORRUPT  # servo 2's first is stale
        assert reader.failed_id == 2 and reader.failure_kind == SHORT_REPLY
        bus.reset_input()
        assert reader.txRxPacket() == sdk.COMM_SUCCESS
        assert reader.getData(2, 132, 4) == 2048


def test_packet_timeouts_ignore_a_wall_clock_step(monkeypatch):
    import time
    import types

    import dynamixel_sdk.port_handler as sdk_port

    jumps = iter(range(0, 10**9, 3600))  # every reading of the wall clock: an hour later
    stepping = types.SimpleNamespace(time=lambda: time.time() + next(jumps))
    monkeypatch.setattr(sdk_port, "time", stepping)
    with open_bus(VirtualChain({1: MODELS["xl430"]})) as bus:
        assert bus.read(1, MODELS["xl430"], "present_position") == 2048
    assert bus.errors == {}


def test_a_genome_that_turns_hip_yaws_is_refused_before_torque(rig, tmp_path, capsys):
    from tests.conftest import built

    chain, port, cal = rig()
    yawing = tmp_path / "yaw.npz"
    genome_io.save(yawing, np.zeros(genome_io.N_GENES),
                   genome_io.GenomeMeta("tail", list(built("tail").joint_names),
                                        extra={"brain": {"yaw_gain": 3.0}}))
    assert main(["deploy", "--port", port, "--genome", str(yawing), "--calibration",
                 str(cal)]) == 2
    err = capsys.readouterr().err
    assert "hip yaw" in err and "rig" in err and err.count("\n") == 1
    assert chain.packets_handled == 0 and not any(s.torque_on for s in chain.servos)


def test_a_stale_limit_needs_a_live_body(tmp_path, capsys):
    from controller.errors import ConfigError

    with pytest.raises(ConfigError, match="live body's stale limit"):
        trex.deploy("/nonexistent/port", "results/first/tail/best.npz", tmp_path / "c.json",
                    pose_stale_s=2.0)
    assert main(["deploy", "--port", "/nonexistent/port", "--genome",
                 "results/first/tail/best.npz", "--calibration", str(tmp_path / "c.json"),
                 "--pose-stale", "2"]) == 2
    assert "--pose-stale is a live body's stale limit" in capsys.readouterr().err
