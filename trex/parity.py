"""`trex.parity`: one genome on the rig model directly, and through the whole deployment path.

(a) the rig model stepped by `SimJoints`, the controller called every 1/60 s tick;
(b) the same genome through `trex deploy`'s path — dynamixel-sdk, a pseudo-terminal, the
Protocol 2.0 virtual servos — whose plant is the same rig model (the twin) running on the
wall clock or on the control loop's deadlines. The report compares the two joint
trajectories tick by tick.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from calibration.record import Calibration
from calibration.scaling import adapt_brain
from controller.brain import CONTROL_DT, BrainConfig
from controller.errors import ConfigError
from controller.interfaces import BodyState
from controller.realtime import LoopStats, RealtimeLoop
from hw.bus import DynamixelBus
from hw.control_table import MODELS
from hw.driver import DriverOptions
from hw.servo_physics import ServoParameters
from hw.virtual.bus import VirtualBus
from hw.virtual.chain import VirtualChain
from sim.builder import BuiltModel
from trex.deployment import DEFAULT_POSE_STALE_S, MAX_POSE_STALE_S, DeploySession, check_range
from trex.genomes import read_genome
from trex.models import calibration_for_model
from trex.twin import TwinPlant, attach_twin

CLOCKS = ("wall", "loop")
MAX_SECONDS = 600.0
MIN_SECONDS = 0.5  # fewer ticks than the ramp compare nothing but the start pose


@dataclass(frozen=True)
class ParityReport:
    """Direct simulation vs the deployment path; `to_dict()` is `trex parity --json`'s."""

    seconds: float
    ticks_compared: int
    joint_rms_deg: float
    joint_max_deg: float
    per_joint_rms_deg: dict[str, float]
    final_body_difference_m: float
    # how far each torso got over the ground from the shared start pose: does the gait
    # still walk on the twin's (possibly other) servos?
    direct_travel_m: float
    twin_travel_m: float
    # the nearer eye's ground distance to the destination at the end (arrival: ≤ 1.5 m × scale)
    direct_final_eye_distance_m: float
    twin_final_eye_distance_m: float
    deploy_overruns: int
    clock: str
    genome: str
    # periods the deployment loop skipped after overruns: ticks_compared + this ≥ the ticks
    # (the last overrun can skip periods past the end)
    deploy_missed_periods: int = 0
    # body "camera": the camera's torso position against the twin's at the same instant
    localization_rms_m: float | None = None
    localization_max_m: float | None = None
    pose_age_p99_ms: float | None = None
    camera_fps: float | None = None

    def to_dict(self) -> dict:
        d = asdict(self)
        if d["localization_rms_m"] is None:  # not a camera run
            for k in ("localization_rms_m", "localization_max_m", "pose_age_p99_ms",
                      "camera_fps"):
                del d[k]
        return d


class LoopClock:
    """The control loop's time for the twin: deadline k reads as k periods, however late
    the host really got there (a paused host then pauses the physics too)."""

    def __init__(self, period_s: float = CONTROL_DT):
        self.period, self.now = period_s, 0.0

    def __call__(self) -> float:
        return self.now

    def at_period(self, k: int) -> None:
        self.now = k * self.period


class _LockedTwin:
    """The twin's body state, read under the chain's lock (the servo thread steps it)."""

    def __init__(self, chain: VirtualChain, twin: TwinPlant):
        self.chain, self.twin = chain, twin

    def body_state(self) -> BodyState:
        with self.chain.lock:
            return self.twin.body_state()


def eye_distance(world) -> float:
    """The nearer eye's ground distance to the destination, as evaluation judges arrival."""
    from controller.observation import eye_geometry, nearest_ground_distance
    from sim.body import SimSensors

    body = SimSensors(world).body_state()
    return float(nearest_ground_distance(eye_geometry(body), body))


def direct(built: BuiltModel, vec: np.ndarray, brain: BrainConfig, ticks: int
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(joint trajectory (ticks, 6), start and final torso position, final eye distance)
    of the rig model stepped alone."""
    from sim.body import SimWorld
    from sim.single_body import SingleBody

    world = SimWorld(built)
    body = SingleBody(world, vec, brain)
    start = world.torso_position().copy()
    traj = body.run(ticks)
    return traj, start, world.torso_position(), eye_distance(world)


def deployed(built: BuiltModel, vec: np.ndarray, brain: BrainConfig, calib: Calibration,
             ticks: int, max_speed: float, clock: str = "wall",
             loop: RealtimeLoop | None = None,
             on_tick: Callable[[int], None] | None = None,
             servo: ServoParameters | None = None, camera: str | None = None,
             localization: dict | None = None,
             pose_stale_s: float = DEFAULT_POSE_STALE_S
             ) -> tuple[np.ndarray, np.ndarray, float, LoopStats]:
    """The same genome through the deployment path on the twin: its joint trajectory,
    final torso position and eye distance, and the loop's figures; rows of ticks the loop
    skipped (overruns) stay NaN. `on_tick(k)` runs before each tick (tests inject a stall).
    `servo`: the twin's servos run the exact servo model with these parameters. `camera`
    ("WxH@FPS"): the controller sees the twin through its rendered camera and the tags
    (the `--body camera` path); `localization` then receives the camera's figures, and a
    pose older than `pose_stale_s` (wall time) is a safe stop, as in `deploy`."""
    loop_clock = LoopClock() if clock == "loop" else None
    chain = VirtualChain({j.servo_id: MODELS[j.servo_model] for j in calib.joints},
                         clock=loop_clock or time.monotonic)
    # The twin zeroes its actuators' gains while torque is off: its own compiled model, so
    # the direct run's model is never touched.
    twin = attach_twin(chain, calib, built._replace(model=built.spec.compile()), servo,
                       exact=servo is not None)
    # The host loop and the virtual servos' thread share this process's GIL; a short
    # switch interval hands it over within 0.1 ms instead of Python's default 5 ms.
    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    traj = np.full((ticks, len(calib.joints)), np.nan)
    try:
        with VirtualBus(chain) as vbus:
            bus = DynamixelBus(vbus.path)
            bus.open()
            source, close_source = _LockedTwin(chain, twin), None
            if camera is not None:
                source, close_source = _camera_source(chain, twin, built, camera,
                                                     pose_stale_s)
            session = DeploySession(bus, calib, vec, brain, twin.world.data.ctrl.copy(),
                                    source, DriverOptions(max_speed_rad_s=max_speed),
                                    clock=loop_clock or time.monotonic)
            try:
                session.start()

                def step(k: int, now: float) -> None:  # k: the deadline's index, k/60 s
                    if loop_clock is not None:
                        loop_clock.at_period(k)
                    if on_tick is not None:
                        on_tick(k)
                    q = session.tick(k)
                    if k < ticks:
                        traj[k] = q

                stats = (loop or RealtimeLoop(CONTROL_DT)).run(
                    step, duration_s=ticks * CONTROL_DT, stop=threading.Event())
                with chain.lock:
                    torso = twin.world.torso_position()
                    eye = eye_distance(twin.world)
            finally:
                session.close()
                bus.close()
                if close_source is not None:
                    figures = close_source()
                    if localization is not None:
                        localization.update(figures)
    finally:
        sys.setswitchinterval(switch)
    return traj, torso, eye, stats


def _camera_source(chain: VirtualChain, twin: TwinPlant, built: BuiltModel, camera: str,
                   pose_stale_s: float):
    """The twin seen through its camera: (CameraBody, close → the localization figures)."""
    from trex.camera_body import CameraBody, eye_model
    from trex.camera_stream import TwinCamera, parse_camera, read_stamp, rig_tags, tagged_model

    layout = rig_tags()
    width, height, fps = parse_camera(camera)
    stream = TwinCamera(twin, chain.lock, tagged_model(built, layout), width, height, fps)
    stream.start()
    seen: dict[int, np.ndarray] = {}  # frame number → the camera's torso position

    def record(frame: np.ndarray, pose) -> None:
        if pose is not None:
            seen[read_stamp(frame)] = pose.torso_position

    body = CameraBody(stream.url, layout, stream.intrinsics(), eye_model(built),
                      stale_s=pose_stale_s, on_frame=record)
    try:
        body.start()
    except BaseException:
        stream.close()
        raise

    def close() -> dict:
        report = body.report()
        body.close()
        stream.close()
        return {**report, **localization_error(seen, stream.truth)}
    return body, close


def localization_error(seen: dict[int, np.ndarray], truth: dict[int, np.ndarray]) -> dict:
    """The camera's torso positions against the twin's in the very frame each was seen in
    (the twin stamps its frame numbers into the image), in the ground plane."""
    e = np.array([float(np.hypot(*(p[:2] - truth[k][:2])))
                  for k, p in seen.items() if k in truth])
    if not e.size:
        return {"localization_rms_m": None, "localization_max_m": None}
    return {"localization_rms_m": float(np.sqrt(np.mean(e**2))),
            "localization_max_m": float(e.max())}


def parity(genome: str | os.PathLike[str], seconds: float = 10.0, max_speed: float = 6.0,
           clock: str = "wall", loop: RealtimeLoop | None = None,
           on_tick: Callable[[int], None] | None = None,
           servo_params: str | os.PathLike[str] | None = None,
           truth_params: str | os.PathLike[str] | None = None,
           body: str = "twin", camera: str = "960x720@10",
           pose_stale_s: float | None = None) -> ParityReport:
    """Run `genome` on the rig model directly and through the deployment path on the twin
    for `seconds`; the joint-trajectory difference. `clock` is the twin's time ("wall" as a
    rig would, "loop": the loop's deadlines); `loop` and `on_tick` are injectable.
    `servo_params` sets the direct simulation's servos (files of `trex identify`; None: the
    default file), as the rig's linearised MuJoCo actuators (sim/servo_actuator.py);
    `truth_params` makes the twin's servos run the exact servo model (hw/servo_physics.py:
    PID, PWM, back-EMF, Stribeck) with those parameters: the stand-in for real servos.
    `body` "camera": the controller sees the twin through its rendered camera at `camera`
    (WxH@FPS) and the tags, and the report adds the localization figures; a camera pose
    older than `pose_stale_s` (None: deploy's 0.5 s) is a safe stop there, as in `deploy`."""
    from trex.servos import read_parameters, rig_model

    if isinstance(seconds, bool) or not isinstance(seconds, int | float) or \
            not MIN_SECONDS <= seconds <= MAX_SECONDS:
        raise ConfigError(f"seconds must be in [{MIN_SECONDS:g}, {MAX_SECONDS:g}] s, got "
                          f"{seconds}")
    check_range("max_speed", max_speed, 0, 20.0, " rad/s")
    if pose_stale_s is not None:
        check_range("pose_stale_s", pose_stale_s, 0, MAX_POSE_STALE_S, " s")
    if clock not in CLOCKS:
        raise ConfigError(f"clock {clock!r}: choose wall or loop")
    if body not in ("twin", "camera"):
        raise ConfigError(f"body {body!r}: choose twin (perfect knowledge) or camera")
    if body != "camera" and camera != "960x720@10":
        raise ConfigError("camera sets the rendered camera of body camera; add body camera")
    if body != "camera" and pose_stale_s is not None:
        raise ConfigError("pose_stale_s is the camera pose's stale limit; add body camera")
    built = rig_model(servo_params)
    truth = rig_model(truth_params, "truth_params") if truth_params is not None else built
    truth_servo = read_parameters(truth_params)[1] if truth_params is not None else None
    g = read_genome(genome, joint_names=built.joint_names)
    g.require_no_hip_yaw("trex parity")
    if g.model == "rig":  # a full-size gait never ran on the rig's physics either way
        g.require_own_physics("parity")  # its twin and rig model run the rig's own physics
    calib = calibration_for_model("rig")
    brain = adapt_brain(g.brain, g.scale, calib.rig_scale)
    ticks = round(seconds / CONTROL_DT)
    a, start, torso_a, eye_a = direct(built, g.vector, brain, ticks)
    figures: dict = {}
    b, torso_b, eye_b, stats = deployed(truth, g.vector, brain, calib, ticks, max_speed, clock,
                                 loop, on_tick, truth_servo,
                                 camera if body == "camera" else None, figures,
                                 DEFAULT_POSE_STALE_S if pose_stale_s is None else pose_stale_s)
    seen = ~np.isnan(b).any(axis=1)  # ticks the deployment loop skipped are not compared
    diff = np.degrees(b[seen] - a[seen])
    per_joint = np.sqrt(np.mean(diff**2, axis=0))
    return ParityReport(
        seconds=seconds, ticks_compared=int(seen.sum()),
        joint_rms_deg=float(np.sqrt(np.mean(diff**2))),
        joint_max_deg=float(np.max(np.abs(diff))),
        per_joint_rms_deg=dict(zip(built.joint_names, per_joint.tolist(), strict=True)),
        final_body_difference_m=float(np.linalg.norm(torso_b - torso_a)),
        direct_travel_m=float(np.linalg.norm((torso_a - start)[:2])),
        twin_travel_m=float(np.linalg.norm((torso_b - start)[:2])),
        direct_final_eye_distance_m=eye_a,
        twin_final_eye_distance_m=eye_b,
        deploy_overruns=stats.overruns, clock=clock, genome=str(genome),
        deploy_missed_periods=stats.missed_periods,
        localization_rms_m=figures.get("localization_rms_m"),
        localization_max_m=figures.get("localization_max_m"),
        pose_age_p99_ms=figures.get("pose_age_p99_ms"), camera_fps=figures.get("camera_fps"))
