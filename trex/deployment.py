"""`trex.deploy`: an evolved genome on a Dynamixel servo rig, one tick every 1/60 s.

Order of events (each refusal happens before any torque is enabled): calibration
validated → genome validated against the calibration's joints → port opened → every
servo pinged and its model checked → servos configured → Bus Watchdog armed → torque on
→ ramp and run → torque off, read back (always: at the end, on Ctrl-C, SIGTERM and SIGHUP,
on a safe stop, on a lost port, on any error).

`DeploySession` is the bring-up, the tick and the stop for one genome on one bus; `deploy`
and `trex.parity` both run one.
"""

from __future__ import annotations

import contextlib
import gc
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from calibration.convert import JointConverter
from calibration.record import Calibration
from calibration.scaling import adapt_brain
from controller.brain import CONTROL_DT, BrainConfig, Controller
from controller.errors import ConfigError
from controller.interfaces import BodyState
from controller.realtime import LoopStats, RealtimeLoop
from controller.static_body import AttitudeBody, StaticBody
from hw.bus import BusError, DynamixelBus
from hw.control_table import check_baud
from hw.driver import DriverOptions, DynamixelJoints, SafeStop
from hw.serial_lines import SourceLost
from trex.camera_body import CameraBody
from trex.genomes import read_genome

OUTCOME_COMPLETED, OUTCOME_INTERRUPTED = "completed", "interrupted"
EXIT_SAFE_STOP = 3
MAX_DURATION_S = 86_400.0
DEFAULT_POSE_STALE_S = 0.5  # a live body silent this long is a safe stop (docs/camera.md)
MAX_POSE_STALE_S = 10.0
MAX_SPEED_RAD_S = 20.0  # goal slew limit; an XL430 turns at most ≈ 6 rad/s
# Each ends the loop at its next deadline (never mid-transaction): Ctrl-C too.
STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


class BodySource(Protocol):
    def body_state(self) -> BodyState: ...


def check_range(parameter: str, value: float, low: float, high: float, unit: str = "") -> None:
    """`low < value <= high` and finite, else a ConfigError naming the parameter."""
    if isinstance(value, bool) or not isinstance(value, int | float) or \
            not (math.isfinite(value) and low < value <= high):
        raise ConfigError(f"{parameter} must be in ({low:g}, {high:g}]{unit}, got {value}")


@dataclass(frozen=True)
class DeployReport:
    """What a deploy did; `to_dict()` is `trex deploy --json`'s object."""

    ticks: int
    overruns: int
    missed_periods: int
    lateness_p50_ms: float
    lateness_p99_ms: float
    lateness_max_ms: float
    compute_p50_ms: float
    compute_p99_ms: float
    compute_max_ms: float
    outcome: str  # "completed", "interrupted", or the safe stop's reason
    bus_errors: dict[str, int]
    goals_outside_limits: int
    max_temperature_c: float | None
    min_voltage_v: float | None
    final_torque: str  # "off" only when every servo read back off
    unreachable_servos: list[int]
    dry_run: bool
    # On time.perf_counter (CLOCK_MONOTONIC on Linux: shared by every process).
    overrun_log: list[dict[str, Any]] = field(default_factory=list)
    signal: str | None = None  # the signal that ended the run, if one did
    camera: dict[str, Any] | None = None  # --body camera: camera_fps, pose_age_p99_ms, …
    warnings: list[str] = field(default_factory=list)  # said before the run, kept here

    @property
    def exit_code(self) -> int:
        return 0 if self.outcome in (OUTCOME_COMPLETED, OUTCOME_INTERRUPTED) else EXIT_SAFE_STOP

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        if d["signal"] is None:
            del d["signal"]
        camera = d.pop("camera")
        if camera is not None:
            d.update(camera)  # camera_fps, pose_age_p99_ms, frames_lost at the top level
        return d


class DeploySession:
    """One genome driving one servo chain: bring-up, one tick per period, safe stop.

    `start()` pings, checks the servo models, configures, resets the controller on the
    present pose, arms the watchdogs and turns torque on; `tick(k)` reads, runs the
    controller for period k and sends the goals; `close()` turns torque off (or holds) and
    reads it back. Used as a context manager, `close()` runs on every exit.
    """

    def __init__(self, bus: DynamixelBus, calibration: Calibration, vector: np.ndarray,
                 brain: BrainConfig, stance: np.ndarray, body: BodySource,
                 options: DriverOptions | None = None,
                 clock: Callable[[], float] = time.monotonic):
        # `clock` times the goals' slew limit: the servos' own time (the wall clock on a
        # rig; parity's loop clock when the twin runs on the loop's deadlines)
        self.clock = clock
        self.bus, self.calibration, self.vector = bus, calibration, vector
        self.brain, self.stance, self.body = brain, stance, body
        self.options = options or DriverOptions()
        self.joints: DynamixelJoints | None = None
        self.controller: Controller | None = None
        self.enabled = False  # torque writes have begun: errors from here are safe stops

    def start(self, stop: threading.Event | None = None) -> bool:
        """Bring-up; torque goes on only if `stop` was not set meanwhile (returns whether
        it did)."""
        calib = self.calibration
        models = self.bus.ping_all(list(calib.servo_ids))
        for j in calib.joints:
            if models[j.servo_id].name != j.servo_model:
                raise ConfigError(f"servo {j.servo_id} ({j.joint}) is an "
                                  f"{models[j.servo_id].name}, the calibration says "
                                  f"{j.servo_model}")
        joints = DynamixelJoints(self.bus, JointConverter(calib), models, self.options,
                                 self.clock)
        self.joints = joints
        joints.configure()
        self.controller = Controller(self.vector, self.brain, joints.joint_names, joints.limits,
                                     self.stance)
        self.controller.reset(joints.read().positions)
        if stop is not None and stop.is_set():  # a signal during bring-up: never energise
            return False
        # A full garbage collection can take longer than the Bus Watchdog's 200 ms on a
        # big heap: it happens now, before any watchdog is armed (run() keeps it off).
        gc.collect()
        self.enabled = True
        joints.enable()
        return True

    def tick(self, period: int) -> np.ndarray:
        """Period `period` (k/60 s from the start): read, compute, command; the reading."""
        assert self.joints is not None and self.controller is not None
        q = self.joints.read().positions
        targets = self.controller.tick_to(period, self.body.body_state(), q)
        self.joints.command(targets[0])
        return q

    def run(self, duration_s: float, loop: RealtimeLoop | None = None,
            stop: threading.Event | None = None,
            on_tick: Callable[[int, float], None] | None = None,
            stats: LoopStats | None = None) -> LoopStats:
        def step(k: int, now: float) -> None:
            self.tick(k)
            if on_tick is not None:
                on_tick(k, now)

        # A full garbage collection can stall a tick for tens of milliseconds, or trip the
        # watchdogs: start() collected before torque on; the collector stays off while
        # the loop runs (the tick allocates little).
        gc.disable()
        try:
            return (loop or RealtimeLoop(CONTROL_DT)).run(
                step, duration_s=duration_s, stop=stop or threading.Event(), stats=stats)
        finally:
            gc.enable()

    def close(self, hold: bool | None = None) -> str | None:
        """Torque off (or hold) on every servo and read back; health last. Returns why the
        end state is not the one asked for (a servo still on, or unknown), else None."""
        if self.joints is None:
            return None
        self.bus.recover()
        problem = None
        try:
            self.joints.close(hold)
        except SafeStop as e:
            problem = str(e)
        with contextlib.suppress(BusError):
            self.joints.health()
        return problem

    def __enter__(self) -> DeploySession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close(hold=False if exc[0] is not None else None)


def standing_body(model: str, scale: float) -> tuple[np.ndarray, BodyState, Any]:
    """The model's standing actuator targets, its body state there, and the built model,
    at `scale`."""
    from sim.body import SimSensors, SimWorld
    from sim.variants import build_variant

    built = build_variant(model, scale=scale)
    world = SimWorld(built)
    return world.data.ctrl.copy(), SimSensors(world).body_state(), built


def open_body(spec: str, start: BodyState, built: Any = None, tags: str | None = None,
              camera_calibration: str | None = None, imu: str | None = None,
              pose_stale_s: float = DEFAULT_POSE_STALE_S
              ) -> tuple[BodySource, Callable[[], None] | None]:
    """The body-state source `spec` names (static, imu:PORT, twin:PATH, camera:SOURCE) and
    its closer; a live source silent for `pose_stale_s` makes a safe stop."""
    if spec.startswith("camera"):
        return _camera_body(spec, built, tags, camera_calibration, imu, pose_stale_s)
    if tags is not None or camera_calibration is not None or imu is not None:
        raise ConfigError("tags, camera_calibration and imu belong to body camera:SOURCE")
    if spec == "static":
        return StaticBody(start), None
    if spec.startswith("imu:") and len(spec) > 4:
        from hw.imu import SerialImu

        sensor = SerialImu(spec[4:], stale_s=pose_stale_s)
        if not sensor.wait_first():
            sensor.close()
            raise ConfigError(f"body {spec}: no valid IMU line (PITCH_DEG,ROLL_DEG) within 2 s; "
                              f"refusing before any torque is enabled")
        return AttitudeBody(start, sensor.attitude), sensor.close
    if spec.startswith("twin"):
        from hw.body_link import BodyLink

        if not spec.startswith("twin:") or len(spec) == 5:
            raise ConfigError("body twin needs the body link path: twin:/dev/pts/N (the "
                              "second line 'trex emulate --plant twin' prints)")
        link = BodyLink(spec[5:], start, stale_s=pose_stale_s)
        return link, link.close
    raise ConfigError(f"body {spec!r}: use static, imu:PORT, twin:PATH or camera:SOURCE")


def _camera_body(spec: str, built: Any, tags: str | None, camera_calibration: str | None,
                 imu: str | None, pose_stale_s: float
                 ) -> tuple[BodySource, Callable[[], None] | None]:
    from calibration.camera import read_intrinsics
    from calibration.tags import read_layout
    from trex.camera_body import eye_model

    if not spec.startswith("camera:") or len(spec) == 7:
        raise ConfigError("body camera needs its source: camera:0, camera:/dev/video0 or "
                          "camera:http://HOST:PORT/stream")
    if tags is None or camera_calibration is None:
        raise ConfigError("tags and camera_calibration are needed with body camera: a "
                          "TAGS.toml and a CAM.json (trex calibrate --camera)")
    layout, intrinsics = read_layout(tags), read_intrinsics(camera_calibration)
    attitude: Callable[[], tuple[float, float]] | None = None
    close_imu: Callable[[], None] | None = None
    if imu is not None:
        from hw.imu import SerialImu

        sensor = SerialImu(imu, stale_s=pose_stale_s)
        if not sensor.wait_first():
            sensor.close()
            raise ConfigError(f"imu {imu}: no valid IMU line (PITCH_DEG,ROLL_DEG) within 2 s; "
                              f"refusing before any torque is enabled")
        attitude, close_imu = sensor.attitude, sensor.close
    try:
        body = CameraBody(spec[7:], layout, intrinsics, eye_model(built), attitude,
                          stale_s=pose_stale_s)
        body.start()
    except BaseException:
        if close_imu is not None:
            close_imu()
        raise

    def close() -> None:
        body.close()
        if close_imu is not None:
            close_imu()
    return body, close


@contextlib.contextmanager
def signals_as_stop(stop: threading.Event, caught: list[str]) -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP set `stop`: the loop ends at its next deadline, never in
    the middle of a bus transaction, and torque goes off; the previous handlers come back
    afterwards. Only the main thread can do this."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {}

    def handler(signum: int, frame: object) -> None:
        caught.append(signal.Signals(signum).name)
        stop.set()

    for name in STOP_SIGNALS:
        sig = getattr(signal, name)
        previous[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)


def deploy(port: str, genome: str | os.PathLike[str], calibration: str | os.PathLike[str],
           baud: int = 1_000_000, duration_s: float = 10.0, body: str = "static",
           max_speed: float = 3.0, dry_run: bool = False, hold: bool = False,
           status: Callable[[str], None] | None = None,
           loop: RealtimeLoop | None = None,
           stop: threading.Event | None = None, tags: str | os.PathLike[str] | None = None,
           camera_calibration: str | os.PathLike[str] | None = None,
           imu: str | None = None, pose_stale_s: float | None = None,
           warn: Callable[[str], None] | None = None) -> DeployReport:
    """Run `genome` on the servos at `port` for `duration_s`; the report of what happened.

    A safe stop (hardware error, failed bus cycles, a lost port) ends the run with torque
    off and its reason as the outcome (`report.exit_code` 3); Ctrl-C, SIGTERM and SIGHUP end
    it as "interrupted". Bad files or settings raise ConfigError before any torque.
    `status` receives a live status line once a second; `loop` and `stop` are injectable.
    `body` "camera:SOURCE" needs `tags` (TAGS.toml) and `camera_calibration` (CAM.json);
    `imu` (a port) then gives pitch and roll instead of the rig tag. A body state older
    than `pose_stale_s` (the camera's pose, the IMU's line, the twin's link; None: 0.5 s)
    makes a safe stop. `warn` hears, before any torque, what the run will
    lack (the same lines are the report's `warnings`).
    """
    check_range("duration_s", duration_s, 0, MAX_DURATION_S, " s")
    check_range("max_speed", max_speed, 0, MAX_SPEED_RAD_S, " rad/s")
    check_baud(baud)
    if pose_stale_s is None:
        pose_stale_s = DEFAULT_POSE_STALE_S
    elif body == "static":
        raise ConfigError("pose_stale_s is a live body's stale limit: it needs body "
                          "camera:…, imu:… or twin:…")
    else:
        check_range("pose_stale_s", pose_stale_s, 0, MAX_POSE_STALE_S, " s")
    if hold and dry_run:
        raise ConfigError("hold and dry_run together: a dry run never turns torque on, so "
                          "there is nothing to hold")
    calib = Calibration.load(calibration)
    g = read_genome(genome)
    if list(g.joint_names) != list(calib.joint_names):
        raise ConfigError(f"{genome} drives joints {list(g.joint_names)} but {calibration} "
                          f"calibrates {list(calib.joint_names)}; refusing before any torque "
                          f"is enabled")
    g.require_no_hip_yaw("trex deploy")
    brain = adapt_brain(g.brain, g.scale, calib.rig_scale)
    warnings = blind_reflexes(brain, body)
    if warn is not None:
        for line in warnings:
            warn(line)
    model = "rig" if g.model == "rig" or body.startswith(("twin", "camera")) else g.model
    stance, start_body, built = standing_body(model, calib.rig_scale)
    source, close_source = open_body(body, start_body, built,
                                     None if tags is None else str(tags),
                                     None if camera_calibration is None
                                     else str(camera_calibration), imu, pose_stale_s)
    stop = stop or threading.Event()
    caught: list[str] = []
    stats = LoopStats()
    outcome = OUTCOME_COMPLETED
    bus = DynamixelBus(port, baud)
    session = DeploySession(bus, calib, g.vector, brain, stance, source,
                            DriverOptions(max_speed_rad_s=max_speed, hold_on_exit=hold,
                                          dry_run=dry_run))
    try:
        with signals_as_stop(stop, caught):
            ended_well = False  # ran to its end or was interrupted (not an error)
            try:
                bus.open()
                if session.start(stop):
                    ticker = _Status(stats, session, status) if status else None
                    session.run(duration_s, loop=loop, stop=stop, stats=stats,
                                on_tick=ticker.maybe_print if ticker else None)
                if stats.interrupted or caught or stop.is_set():
                    outcome = OUTCOME_INTERRUPTED
                ended_well = True
            except KeyboardInterrupt:
                outcome, ended_well = OUTCOME_INTERRUPTED, True
            except (SafeStop, BusError, SourceLost) as e:
                if not session.enabled:
                    raise  # nothing was energised: a plain refusal, exit 2
                outcome = str(e)
            finally:
                # Hold only what ended as asked: after a safe stop or an error, torque goes off.
                problem = session.close(hold=hold and ended_well and session.enabled)
                if problem is not None and ended_well:
                    outcome = f"safe stop: {problem}"  # the end state was not the one asked
                bus.close()
    finally:
        if close_source is not None:
            close_source()
    joints = session.joints
    summary = stats.summary()
    return DeployReport(
        ticks=stats.ticks, overruns=stats.overruns, missed_periods=stats.missed_periods,
        **{k: float(summary[k]) for k in ("lateness_p50_ms", "lateness_p99_ms",
                                          "lateness_max_ms", "compute_p50_ms",
                                          "compute_p99_ms", "compute_max_ms")},
        outcome=outcome,
        bus_errors=dict(joints.bus_errors) if joints else {},
        goals_outside_limits=joints.goals_outside_limits if joints else 0,
        max_temperature_c=_num(joints.max_temperature_c) if joints else None,
        min_voltage_v=_num(joints.min_voltage_v) if joints else None,
        final_torque=joints.final_torque if joints else "off",
        unreachable_servos=list(joints.unreachable) if joints else [],
        dry_run=dry_run,
        overrun_log=[o._asdict() for o in stats.overrun_log],
        signal=caught[0] if caught else None,
        camera=source.report() if isinstance(source, CameraBody) else None,
        warnings=warnings)


def blind_reflexes(brain: BrainConfig, body: str) -> list[str]:
    """What the genome's reflexes cannot sense from `body`: a static body's pitch never
    changes, so a balance reflex (docs/controller.md, "Balance") does nothing on it."""
    if body == "static" and (brain.pitch_gain or brain.pitch_rate_gain):
        return ["the genome's balance reflex reads the torso's pitch, and --body static "
                "holds it constant: the reflex is off for this run (give --body imu:PORT or "
                "camera:SOURCE, which sense it)"]
    return []


def _num(v: float) -> float | None:
    return v if math.isfinite(v) else None


class _Status:
    """A live status line once a second: tick rate, lateness, bus errors, overruns."""

    def __init__(self, stats: LoopStats, session: DeploySession, out: Callable[[str], None]):
        self.stats, self.session, self.out = stats, session, out
        self.last = time.perf_counter()
        self.last_ticks = 0

    def maybe_print(self, k: int, now: float) -> None:
        if now - self.last < 1.0:
            return
        rate = (self.stats.ticks - self.last_ticks) / (now - self.last)
        late = self.stats.lateness_s[-60:]
        joints = self.session.joints
        errors = sum(joints.bus_errors.values()) if joints else 0
        self.out(f"{rate:5.1f} Hz  lateness max {1e3 * max(late, default=0):.2f} ms  "
                 f"bus errors {errors}  overruns {self.stats.overruns}")
        self.last, self.last_ticks = now, self.stats.ticks
