"""The rig seen by a camera: tags, pose from rendered frames, the whole path on the twin."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from calibration.camera import pinhole, read_intrinsics
from calibration.tag_pose import estimate
from calibration.tags import layout_from_dict, read_layout
from controller.errors import ConfigError, FileFormatError

GOOD = [{"id": 0, "role": "floor", "size_m": 0.1, "position_m": [-0.15, 0.25]},
        {"id": 3, "role": "floor", "size_m": 0.1, "position_m": [-0.15, -0.25]},
        {"id": 4, "role": "floor", "size_m": 0.1, "position_m": [0.85, 0.25]},
        {"id": 5, "role": "floor", "size_m": 0.1, "position_m": [0.85, -0.25]},
        {"id": 1, "role": "rig", "size_m": 0.06, "offset_m": [0.0, 0.0, 0.04]},
        {"id": 2, "role": "destination", "size_m": 0.1}]


@pytest.mark.parametrize("change, needle", [
    (lambda t: t[0].update(colour="red"), "unknown field 'colour'"),
    (lambda t: t[1].update(id=0), "tag ID 0 is listed twice"),
    (lambda t: t[4].update(size_m=0), "size_m must be in (0, 10]"),
    (lambda t: t[4].update(size_m=-0.1), "size_m must be in (0, 10]"),
    (lambda t: t[5].update(role="goal"), "role must be one of"),
    (lambda t: [t.pop(0) for _ in range(4)], "at least one floor tag"),
    (lambda t: t[0].update(id=600), "36h11 ID"),
    (lambda t: t[0].pop("position_m"), "needs position_m"),
])
def test_a_bad_tags_file_is_named_in_one_line(tmp_path, change, needle):
    tags = [dict(t) for t in GOOD]
    change(tags)
    path = tmp_path / "tags.toml"
    import tomli_w

    path.write_text(tomli_w.dumps({"tag": tags}))
    with pytest.raises(FileFormatError, match=needle.replace("(", r"\(").replace(")", r"\)")
                       .replace("]", r"\]").replace("[", r"\[")) as e:
        read_layout(path)
    assert "\n" not in str(e.value)


@pytest.fixture(scope="module")
def tagged():
    from sim.variants import build_variant
    from trex.camera_stream import tagged_model

    b = build_variant("rig")
    layout = layout_from_dict({"tag": GOOD}, "test")
    return tagged_model(b, layout), layout


def test_the_pose_from_rendered_frames_of_known_poses(tagged):
    """The torso placed at known positions and headings, rendered at 960x720: the
    estimate within 5 mm RMS in the ground plane and 1.5° in heading."""
    from sim.tag_scene import TagCamera

    model, layout = tagged
    data = mujoco.MjData(model)
    cam = TagCamera(model, 960, 720)
    intr = pinhole(960, 720, float(model.cam_fovy[model.camera("overhead").id]))
    errors, headings = [], []
    try:
        for k in range(6):
            mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
            yaw = 0.25 * (k - 2.5)
            data.qpos[:2] = [-0.05 + 0.08 * k, 0.03 * (k % 3 - 1)]
            data.qpos[3:7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
            mujoco.mj_forward(model, data)
            pose = estimate(cam.frame(data), layout, intr)
            assert pose is not None, k
            truth = data.xpos[model.body("torso").id]
            errors.append(np.hypot(*(pose.torso_position[:2] - truth[:2])))
            r = pose.torso_rotation
            headings.append(np.degrees(np.arctan2(r[1, 0], r[0, 0])) - np.degrees(yaw))
    finally:
        cam.close()
    assert np.sqrt(np.mean(np.square(errors))) <= 0.005
    assert np.max(np.abs(headings)) <= 1.5


def test_the_whole_camera_path_on_the_twin():
    """dynamixel-sdk → pty → virtual servos → MuJoCo twin → rendered camera → MJPEG →
    OpenCV → controller, against the same genome on the rig model directly."""
    import trex

    # A generous stale limit, as in the deploy test below: a machine busy elsewhere (CI
    # renders 960x720 frames on 2 shared cores) must not decide this test.
    r = trex.parity("results/first/tail/best.npz", seconds=3, clock="loop", body="camera",
                    camera="960x720@10", pose_stale_s=5.0)
    assert r.localization_rms_m is not None and r.localization_rms_m <= 0.005
    assert r.joint_rms_deg <= 2.0
    # frames per wall-clock second: 960x720 rendered, encoded, decoded and searched on
    # shared cores (2.3-4.5 measured under load), so only "frames keep coming" is held
    assert r.camera_fps is not None and r.camera_fps > 0.5
    assert "localization_rms_m" in r.to_dict()


def test_deploy_with_the_camera_body_reports_the_camera(tmp_path):
    import trex

    with trex.emulate(model="rig", plant="twin", camera="960x720@10") as chain:
        # A generous stale limit: a machine busy elsewhere must not decide this test (the
        # limit itself is tested on its own clock below).
        d = trex.deploy(port=chain.port, genome="results/first/tail/best.npz",
                        calibration=chain.calibration_path, duration_s=1.0,
                        body=f"camera:{chain.camera_url}", tags=chain.tags_path,
                        camera_calibration=chain.camera_calibration_path, pose_stale_s=5.0)
        cam = read_intrinsics(chain.camera_calibration_path)
        wrong = tmp_path / "cam.json"
        type(cam)(640, 480, cam.fx, cam.fy, 320, 240).save(wrong)
        with pytest.raises(ConfigError, match="frames are 960x720"):
            trex.deploy(port=chain.port, genome="results/first/tail/best.npz",
                        calibration=chain.calibration_path, duration_s=1.0,
                        body=f"camera:{chain.camera_url}", tags=chain.tags_path,
                        camera_calibration=wrong)
        assert all(s.get("torque_enable") == 0 for s in chain.chain.servos)
    out = d.to_dict()
    assert out["outcome"] == "completed" and out["final_torque"] == "off"
    assert out["camera_fps"] > 0.5 and out["pose_age_p99_ms"] < 5000
    assert "frames_lost" in out and "frames_late" in out


def test_parity_refuses_a_stale_limit_without_the_camera(capsys):
    from trex.cli import main

    assert main(["parity", "--genome", "results/first/tail/best.npz", "--seconds", "1",
                 "--pose-stale", "5"]) == 2
    err = capsys.readouterr().err
    assert "add body camera" in err and err.count("\n") == 1
    assert main(["parity", "--genome", "results/first/tail/best.npz", "--body", "camera",
                 "--pose-stale", "11"]) == 2
    assert "--pose-stale must be in (0, 10] s" in capsys.readouterr().err


def test_a_frame_is_late_after_twice_the_cameras_usual_interval():
    from trex.camera_body import FrameTimer

    timer = FrameTimer()
    times = [0.1 * k for k in range(10)]  # 10 frames/s
    assert not any(timer.late(t) for t in times)
    assert timer.late(0.9 + 0.25)  # a 250 ms gap: at least one frame dropped
    assert not timer.late(0.9 + 0.25 + 0.1)
    slow = FrameTimer()  # 2 frames/s: 250 ms is its usual pace, not late
    assert not any(slow.late(0.5 * k) for k in range(10))
    assert not slow.late(4.5 + 0.25) and slow.late(4.75 + 1.5)


def test_a_camera_that_cannot_be_opened_is_refused_before_torque(tmp_path, capsys):
    from trex.cli import main

    with __import__("trex").emulate(model="rig") as chain:
        tags = tmp_path / "tags.toml"
        from trex.camera_stream import RIG_TAGS_TOML

        tags.write_text(RIG_TAGS_TOML)
        cam = tmp_path / "cam.json"
        pinhole(960, 720, 60.0).save(cam)
        code = main(["deploy", "--port", chain.port, "--genome", "results/first/tail/best.npz",
                     "--calibration", chain.calibration_path, "--body",
                     "camera:/nonexistent/video9", "--tags", str(tags),
                     "--camera-calibration", str(cam), "--duration", "1"])
        assert code == 2
        assert "cannot be opened" in capsys.readouterr().err
        assert all(s.get("torque_enable") == 0 for s in chain.chain.servos)


def test_calibrate_camera_from_rendered_charuco_views(tmp_path, capsys):
    """An image sequence of the ChArUco board at 30 poses, rendered by a MuJoCo camera of
    known field of view: trex calibrate --camera recovers its focal length and centre."""
    import cv2

    from calibration.charuco import BOARD_SQUARES, SQUARE_M, board_image
    from trex.cli import main

    img = np.ascontiguousarray(np.repeat(board_image(80)[:, :, None], 3, axis=2))
    spec = mujoco.MjSpec()
    tex = spec.add_texture(name="b", type=mujoco.mjtTexture.mjTEXTURE_2D, width=img.shape[1],
                           height=img.shape[0], nchannel=3)
    tex.data = img.tobytes()
    spec.add_material(name="b").textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "b"
    body = spec.worldbody.add_body(name="board", mocap=True)
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, material="b",
                  size=[BOARD_SQUARES[0] * SQUARE_M / 2, BOARD_SQUARES[1] * SQUARE_M / 2, 1e-3])
    spec.worldbody.add_light(pos=[0, 0, 2], dir=[0, 0, -1], diffuse=[1, 1, 1])
    spec.visual.headlight.ambient = [0.6, 0.6, 0.6]
    spec.worldbody.add_camera(name="c", pos=[0, 0, 0.5], xyaxes=[1, 0, 0, 0, 1, 0], fovy=55)
    m = spec.compile()
    d = mujoco.MjData(m)
    renderer = mujoco.Renderer(m, 480, 640)
    rng = np.random.default_rng(0)
    try:
        for k in range(30):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            angle = rng.uniform(0.1, 0.6)
            d.mocap_pos[0] = [rng.uniform(-0.08, 0.08), rng.uniform(-0.06, 0.06),
                              rng.uniform(-0.05, 0.1)]
            d.mocap_quat[0] = np.r_[np.cos(angle / 2), np.sin(angle / 2) * axis]
            mujoco.mj_forward(m, d)
            renderer.update_scene(d, camera="c")
            cv2.imwrite(str(tmp_path / f"view_{k:03d}.png"), renderer.render()[:, :, ::-1])
    finally:
        renderer.close()
    out = tmp_path / "cam.json"
    assert main(["calibrate", "--camera", str(tmp_path / "view_%03d.png"), "--out",
                 str(out)]) == 0
    assert "reprojection error" in capsys.readouterr().out
    cam = read_intrinsics(out)
    ideal = pinhole(640, 480, 55.0)
    assert cam.fx == pytest.approx(ideal.fx, rel=0.02) and cam.fy == pytest.approx(ideal.fy,
                                                                                    rel=0.02)
    assert abs(cam.cx - 320) < 8 and abs(cam.cy - 240) < 8
    assert cam.reprojection_error_px < 0.5
    assert main(["calibrate", "--camera", str(tmp_path / "none_%03d.png"), "--out",
                 str(tmp_path / "x.json")]) == 2


def test_the_body_state_from_a_pose_matches_the_simulators():
    """Eyes, pitch and roll from a torso pose as sim/readout.py computes them; an IMU's
    attitude replaces the tag's when given."""
    from sim.body import SimSensors, SimWorld
    from tests.conftest import built
    from trex.camera_body import eye_model

    b = built("rig")
    world = SimWorld(b)
    d, m = world.data, world.model
    d.qpos[3:7] = [np.cos(0.1), np.sin(0.1) * 0.3, np.sin(0.1) * 0.8, np.sin(0.1) * 0.52]
    d.qpos[3:7] /= np.linalg.norm(d.qpos[3:7])
    mujoco.mj_forward(m, d)
    truth = SimSensors(world).body_state()
    torso = m.body("torso").id
    state = eye_model(b).state(d.xpos[torso].copy(), d.xmat[torso].reshape(3, 3).copy(),
                               truth.destination)
    np.testing.assert_allclose(state.eye_pos, truth.eye_pos, atol=1e-9)
    np.testing.assert_allclose(state.eye_dir, truth.eye_dir, atol=1e-9)
    assert float(state.pitch) == pytest.approx(float(truth.pitch), abs=1e-9)
    assert float(state.roll) == pytest.approx(float(truth.roll), abs=1e-9)
    imu = eye_model(b).state(d.xpos[torso], d.xmat[torso].reshape(3, 3), truth.destination,
                             attitude=(0.05, -0.02))
    assert (float(imu.pitch), float(imu.roll)) == (0.05, -0.02)


def test_emulate_prints_the_camera_url_third(tmp_path):
    import subprocess
    import sys
    import urllib.request

    from tests.conftest import wait_until

    proc = subprocess.Popen([sys.executable, "-m", "trex.cli", "emulate", "--model", "rig",
                             "--plant", "twin", "--camera", "640x480@5", "--seconds", "20",
                             "--write-calibration", str(tmp_path / "rig.json")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = [proc.stdout.readline().strip() for _ in range(3)]
        assert lines[0].startswith("/dev/") and lines[1].startswith("body: ")
        assert lines[2].startswith("camera: http://127.0.0.1:")
        assert wait_until(lambda: (tmp_path / "tags.toml").exists()
                          and (tmp_path / "camera.json").exists(), 10)
        with urllib.request.urlopen(lines[2].split(" ", 1)[1], timeout=10) as r:
            head = r.read(200)
        assert b"image/jpeg" in head
        assert read_intrinsics(tmp_path / "camera.json").width == 640
        read_layout(tmp_path / "tags.toml")
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_a_stale_pose_is_a_safe_stop(tmp_path):
    """On a clock the test moves: the newest pose 0.4 s old is used, 0.6 s old stops."""
    from hw.serial_lines import SourceLost
    from tests.conftest import built
    from trex.camera_body import CameraBody, eye_model

    video = tmp_path / "one.png"
    import cv2

    cv2.imwrite(str(video), np.zeros((480, 640, 3), np.uint8))
    now = [100.0]
    body = CameraBody(str(video), layout_from_dict({"tag": GOOD}, "t"), pinhole(640, 480, 60),
                      eye_model(built("rig")), clock=lambda: now[0])
    try:
        with pytest.raises(SourceLost, match="no camera pose"):
            body.body_state()  # nothing seen yet
        body.latest = (100.0, np.array([0.0, 0.0, 0.2]), np.eye(3))
        now[0] = 100.4
        assert float(body.body_state().torso_height) == pytest.approx(0.2)
        now[0] = 100.6
        with pytest.raises(SourceLost, match=r"limit 0\.5 s"):
            body.body_state()
    finally:
        body.close()
