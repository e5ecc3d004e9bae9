"""The scaled rig model, its MuJoCo twin behind the virtual servos, and HIL parity."""

from __future__ import annotations

import json

import dynamixel_sdk as sdk
import numpy as np
import pytest

import trex
from controller import genome as genome_io
from hw.control_table import MODELS
from hw.virtual.bus import VirtualBus
from hw.virtual.chain import VirtualChain
from sim.body import SimSensors, SimWorld
from sim.servo_actuator import XL430_W250
from tests.conftest import built, patient_port, wait_until
from trex.models import calibration_for_model
from trex.twin import attach_twin


def test_rig_is_the_scaled_tail_model_with_servo_actuators():
    rig, tail = built("rig"), built("tail")
    assert rig.scale == pytest.approx(0.05)
    assert rig.model.body_subtreemass[0] == pytest.approx(tail.model.body_subtreemass[0] * 0.05**3)
    a = rig.model.actuator("left_knee")
    assert a.gainprm[0] == XL430_W250.kp and a.forcerange[1] == XL430_W250.force_limit
    j = rig.model.joint("left_knee")
    assert j.armature[0] == pytest.approx(XL430_W250.armature)
    assert j.frictionloss[0] == pytest.approx(XL430_W250.frictionloss)
    world = SimWorld(rig)
    sensors = SimSensors(world)
    lo, hi = rig.height_band_m
    for _ in range(300):
        world.advance()
        assert lo <= sensors.body_state().torso_height <= hi


def test_evolve_on_the_rig_model(tmp_path, capsys):
    out = tmp_path / "rig"
    summary = trex.evolve({"model": "rig", "population": 6, "generations": 1, "steps": 30},
                          out=out)
    assert summary.physics_steps == 6 * 30 * 10  # 1/600 s physics on the rig
    _, meta = genome_io.load(out / "best.npz", model="rig")
    assert meta.extra["scale"] == pytest.approx(0.05)  # evolved on the 1:20 rig, not full size
    assert "scale = 0.05" in (out / "config.toml").read_text()


def test_twin_plant_reports_the_model_pose_through_the_sdk():
    calib = calibration_for_model("rig")
    chain = VirtualChain({j.servo_id: MODELS[j.servo_model] for j in calib.joints})
    twin = attach_twin(chain, calib, built("rig"))
    with VirtualBus(chain) as vbus:
        port = patient_port(vbus.path)
        port.openPort()
        port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)
        stance = twin.world.data.ctrl.copy()
        for k, j in enumerate(calib.joints):
            pos = ph.read4ByteTxRx(port, j.servo_id, 132)[0]
            expect = j.zero_ticks + j.direction * stance[k] * 4096 / (2 * np.pi)
            assert pos == pytest.approx(expect, abs=2)
        # Holding the stance under the rig's weight: the knees' motors draw current, and
        # the control table reads the servo model's electrics for the twin's torque.
        knee = calib.joints[1].servo_id
        assert ph.read2ByteTxRx(port, knee, 126)[0] == 0  # torque off: no current
        ph.write1ByteTxRx(port, knee, 64, 1)
        # PWM and current follow once the twin's next physics steps run with torque on:
        # wait for both (reading the current the moment PWM appeared raced the twin's
        # thread under load: CI saw 0 once).
        assert wait_until(lambda: ph.read2ByteTxRx(port, knee, 124)[0] != 0
                          and ph.read2ByteTxRx(port, knee, 126)[0] != 0, 5)
        assert ph.read2ByteTxRx(port, knee, 144)[0] <= 120
        ph.write1ByteTxRx(port, knee, 64, 0)
        port.closePort()


def test_parity_sim_vs_deployment_path_through_a_host_stall(tmp_path):
    """On the loop's clock the twin's physics does not depend on how punctual this host
    is; an 80 ms stall at tick 300 (a paused VM, a swap-in) costs a few ticks, and the
    gait stays in phase because the controller ticks through the skipped periods."""
    import time

    rig = built("rig")
    g = tmp_path / "g.npz"
    genome_io.save(g, np.zeros(genome_io.N_GENES),
                   genome_io.GenomeMeta("rig", list(rig.joint_names), extra={"scale": 0.05}))

    calls = 0

    def stall_once(k: int) -> None:
        # keyed to the ticks run, not the period index: an overrun elsewhere skips periods
        nonlocal calls
        calls += 1
        if calls == 300:
            time.sleep(0.08)

    out = trex.parity(g, seconds=10, clock="loop", on_tick=stall_once).to_dict()
    assert out["seconds"] == 10 and out["clock"] == "loop"
    # The 80 ms stall skips at least 4 periods; more than half of the 600 ran (a loop whose
    # every tick overran would run 300 at most; how many a busy machine skips is its own).
    assert 300 < out["ticks_compared"] <= 596 and out["deploy_overruns"] >= 1
    assert out["deploy_missed_periods"] >= 4
    assert out["joint_rms_deg"] <= 1.5, out  # ≈ 1.9–2.2° if skipped periods are dropped
    # the same servos on both sides: the two bodies get equally far, and end as near the goal
    assert out["direct_travel_m"] > 0 and out["twin_travel_m"] > 0
    assert abs(out["direct_travel_m"] - out["twin_travel_m"]) < 0.02, out
    assert 0 < out["direct_final_eye_distance_m"] < 1.0
    assert abs(out["direct_final_eye_distance_m"] - out["twin_final_eye_distance_m"]) < 0.05


def test_body_line_round_trip():
    from hw.body_link import decode_body, encode_body
    from tests.fakes import body_state

    s = body_state([[0.1, 0.02, 0.3], [0.1, -0.02, 0.3]], [[1, 0, 0], [0.9, -0.1, 0]],
                   destination=(0.75, 0, 0), pitch=0.1, roll=-0.05, height=0.23)
    back = decode_body(encode_body(s))
    for a, b in zip(s, back, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6)


def test_full_hil_path_emulate_twin_then_deploy_with_twin_body(tmp_path):
    import subprocess
    import sys

    rig = built("rig")
    g = tmp_path / "g.npz"
    genome_io.save(g, np.zeros(genome_io.N_GENES),
                   genome_io.GenomeMeta("rig", list(rig.joint_names), extra={"scale": 0.05}))
    cal = tmp_path / "rig.json"
    emu = subprocess.Popen([sys.executable, "-m", "trex.cli", "emulate", "--model", "rig",
                            "--plant", "twin", "--write-calibration", str(cal)],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        port = emu.stdout.readline().strip()
        body = emu.stdout.readline().strip().split(" ", 1)[1]
        r = subprocess.run([sys.executable, "-m", "trex.cli", "deploy", "--port", port,
                            "--genome", str(g), "--calibration", str(cal), "--duration", "2",
                            "--max-speed", "6", "--body", f"twin:{body}", "--json",
                            "--pose-stale", "5"],  # a busy machine must not decide it
                           capture_output=True, text=True, timeout=120)
    finally:
        emu.terminate()
        emu.wait(timeout=30)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout.strip().splitlines()[-1])
    # more than half the 120 periods ran (not every tick overran; a busy machine skips some)
    assert rep["outcome"] == "completed" and rep["ticks"] > 60
    assert rep["goals_outside_limits"] == 0 and rep["final_torque"] == "off"


def test_parity_sees_a_gap_between_the_simulated_and_the_true_servos(tmp_path):
    """Twin servos running the exact servo model with other physics than the direct
    simulation's: a gap the parity figure shows, far smaller when the simulation is given
    the true file (what is left is the actuator's linearisation)."""
    import json

    import trex
    from trex.servos import servo_defaults

    doc = servo_defaults("xl430")
    p = doc["parameters"]
    p.update(friction_coulomb_nm=1.5 * p["friction_coulomb_nm"],
             armature_kgm2=1.4 * p["armature_kgm2"], kt_nm_per_a=0.8 * p["kt_nm_per_a"],
             resistance_ohm=1.3 * p["resistance_ohm"])
    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps(doc))
    genome = "results/first/tail/best.npz"
    gap = trex.parity(genome, seconds=3, clock="loop", truth_params=truth)
    same = trex.parity(genome, seconds=3, clock="loop", truth_params=truth, servo_params=truth)
    assert gap.joint_rms_deg > 2 * same.joint_rms_deg and same.joint_rms_deg < 1.0


def test_evolve_and_replay_the_rig_on_a_servo_parameter_file(tmp_path, capsys):
    import json

    import trex
    from trex.cli import main
    from trex.servos import servo_defaults

    doc = servo_defaults("xl430")
    doc["parameters"]["armature_kgm2"] *= 2.0
    doc["parameters"]["friction_coulomb_nm"] *= 3.0
    servo = tmp_path / "servo.json"
    servo.write_text(json.dumps(doc))
    out = tmp_path / "run"
    assert main(["evolve", "--model", "rig", "--servo-params", str(servo), "--population",
                 "6", "--generations", "1", "--steps", "60", "--workers", "1", "--out",
                 str(out)]) == 0
    capsys.readouterr()
    genome = out / "best.npz"
    on_file = trex.replay(genome, servo_params=servo)
    assert on_file.fitness == trex.read_genome(genome).meta.fitness  # the run's servos
    assert trex.replay(genome).fitness != on_file.fitness  # the default servos differ
    assert main(["evolve", "--model", "tail", "--servo-params", str(servo), "--out",
                 str(tmp_path / "x")]) == 2
    assert "--servo-params sets the rig's servos" in capsys.readouterr().err


def test_emulate_the_twin_on_a_servo_parameter_file_runs_the_exact_servo_model(tmp_path):
    """`trex emulate --model rig --plant twin --servo-params T.json`: the twin's joints are
    driven by the servo model with T (as `trex parity --truth-params` does), and its
    joints' own friction and armature are T's; without a file, the linearised actuators."""
    import json

    import trex
    from trex.servos import read_parameters, servo_defaults

    doc = servo_defaults("xl430")
    doc["parameters"]["friction_coulomb_nm"] *= 3.0
    doc["parameters"]["armature_kgm2"] *= 2.0
    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps(doc))
    with trex.emulate(model="rig", plant="twin") as plain, \
            trex.emulate(model="rig", plant="twin", servo_params=truth) as exact:
        assert plain.twin is not None and exact.twin is not None
        assert not plain.twin.exact and exact.twin.exact
        assert exact.twin.params == read_parameters(truth)[1]
        m0, m1 = plain.twin.world.model, exact.twin.world.model
        knee = m0.joint("left_knee").dofadr[0]
        assert m1.dof_frictionloss[knee] == pytest.approx(3.0 * m0.dof_frictionloss[knee],
                                                          rel=1e-6)
        assert m1.dof_armature[knee] > m0.dof_armature[knee]
    doc["servo_model"] = "xm430"
    truth.write_text(json.dumps(doc))
    from controller.errors import ConfigError

    with pytest.raises(ConfigError, match="is for xm430"):
        trex.emulate(model="rig", plant="twin", servo_params=truth)
