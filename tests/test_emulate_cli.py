"""`trex emulate` as a user runs it: a real subprocess, the SDK on its pty."""

from __future__ import annotations

import json
import signal
import subprocess
import sys

import dynamixel_sdk as sdk

from calibration.record import Calibration
from tests.conftest import CTRL_C_ABLE, patient_port, reap


def start(*argv: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "trex.cli", "emulate", *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **CTRL_C_ABLE)
    path = proc.stdout.readline().strip()  # blocks until the first line: the pty path
    assert path.startswith("/dev/"), proc.stderr.read()
    return proc, path


def test_emulate_serves_until_interrupted():
    proc, path = start("--servos", "3", "--servo-model", "xm430", "--ids", "4,5,6", "--baud",
                       "1000000")
    try:
        port = patient_port(path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)
        assert ph.ping(port, 5) == (1020, sdk.COMM_SUCCESS, 0)
        assert ph.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
        port.closePort()
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=30)
        finally:
            reap(proc)
    assert proc.returncode == 0 and "served" in err and "Traceback" not in err


def test_emulate_model_writes_a_matching_calibration(tmp_path):
    out = tmp_path / "rig.json"
    proc, path = start("--model", "tail", "--write-calibration", str(out))
    try:
        calib = Calibration.load(out)
        assert calib.joint_names[0] == "left_hip" and len(calib.joints) == 6
        port = patient_port(path)
        port.openPort()
        port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)
        for j in calib.joints:
            assert ph.ping(port, j.servo_id)[0] == 1060
            pos = ph.read4ByteTxRx(port, j.servo_id, 132)[0]
            assert pos == j.zero_ticks and j.min_ticks <= pos <= j.max_ticks
        port.closePort()
    finally:
        proc.terminate()
        proc.communicate(timeout=30)
    assert proc.returncode == 0
    json.loads(out.read_text())


def test_emulate_bad_input_is_one_line():
    for argv, needle in ((["--servos", "0"], "--servos must be"),
                         (["--faults", "boom", "--servos", "2"], "unknown fault"),
                         ([], "say which servos"),
                         (["--ids", "1,1"], "distinct")):
        r = subprocess.run([sys.executable, "-m", "trex.cli", "emulate", *argv],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and needle in r.stderr and r.stderr.count("\n") == 1, r.stderr


def test_list_items_prints_the_control_table_the_emulator_implements():
    from hw.control_table import MODELS

    r = subprocess.run([sys.executable, "-m", "trex.cli", "emulate", "--list-items",
                        "--servo-model", "xm430", "--json"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [x["name"] for x in rows] == sorted(MODELS["xm430"].items,
                                               key=lambda n: MODELS["xm430"].items[n].address)
    goal = next(x for x in rows if x["name"] == "goal_current")
    assert goal == {"name": "goal_current", "address": 102, "size": 2, "access": "RW",
                    "area": "RAM", "default": 0, "range": [-1193, 1193]}


def test_servos_answer_only_at_their_baud_factory_57600_by_default():
    """As on a bench: loose servos ship at 57600; a host at 1 Mbps hears nothing until it
    matches them; writing Baud Rate moves the servo to the new speed at once."""
    proc, path = start("--servos", "1")
    try:
        port = patient_port(path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)
        assert ph.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
        port.setBaudRate(57_600)
        assert ph.ping(port, 1) == (1060, sdk.COMM_SUCCESS, 0)
        assert ph.write1ByteTxRx(port, 1, 8, 3) == (sdk.COMM_SUCCESS, 0)  # Baud Rate → 1 Mbps
        assert ph.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
        port.setBaudRate(1_000_000)
        assert ph.ping(port, 1)[1] == sdk.COMM_SUCCESS
        port.closePort()
    finally:
        proc.terminate()
        proc.communicate(timeout=30)


def test_deploy_at_the_wrong_baud_says_so_before_any_torque(tmp_path):
    cal = tmp_path / "rig.json"
    proc, path = start("--model", "tail", "--baud", "57600", "--write-calibration", str(cal))
    try:
        r = subprocess.run([sys.executable, "-m", "trex.cli", "deploy", "--port", path,
                            "--genome", "results/paper/tail/best.npz", "--calibration", str(cal),
                            "--duration", "1"], capture_output=True, text=True, timeout=120)
    finally:
        proc.terminate()
        proc.communicate(timeout=30)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "at 1000000 baud (0 of 6 answered)" in r.stderr
    assert "wrong baud rate (X-series ship at 57600" in r.stderr
