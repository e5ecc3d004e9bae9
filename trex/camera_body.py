"""`--body camera:SOURCE`: the rig's body state from a camera that sees its AprilTags.

A background thread grabs frames from `cv2.VideoCapture(SOURCE)` (a device index, a
device path or an MJPEG/RTSP URL), finds the tags (calibration/tag_pose.py) and turns the
rig tag's pose into the state the controller reads: each eye's position and facing from
the rig's head geometry (rigid on the torso, so fixed offsets in the torso frame), the
destination tag's position, pitch and roll (from the tag, or from an IMU when one is given)
and the torso's height. Each pose is time-stamped when its frame arrived. When the newest
pose is older than STALE_S the deploy makes a safe stop (SourceLost).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from calibration.camera import CameraIntrinsics
from calibration.tag_pose import FramePose, estimate
from calibration.tags import TagLayout
from controller.errors import ConfigError
from controller.interfaces import BodyState
from hw.serial_lines import SourceLost

STALE_S = 0.5  # a pose older than this stops the deploy (docs/rig.md)
FIRST_POSE_S = 10.0  # bring-up waits this long for a frame that shows the rig and the goal
LATE_FACTOR = 2.0  # a frame this many times the usual interval after the last one is late
LATE_HISTORY = 30  # intervals the usual one is the median of


class FrameTimer:
    """Which frames come late: more than LATE_FACTOR × the median of the last LATE_HISTORY
    intervals after the previous frame (the camera's own rate, whatever it is; a gap
    like that is one or more frames the camera or the stream dropped)."""

    def __init__(self) -> None:
        self.last: float | None = None
        self.intervals: deque[float] = deque(maxlen=LATE_HISTORY)

    def late(self, t: float) -> bool:
        """Record a frame read at time t; True if it came late."""
        last, self.last = self.last, t
        if last is None:
            return False
        gap = t - last
        usual = float(np.median(self.intervals)) if len(self.intervals) >= 5 else None
        self.intervals.append(gap)
        return usual is not None and gap > LATE_FACTOR * usual


class EyeModel:
    """Where the eyes are in the torso frame (the head is rigid on the torso)."""

    def __init__(self, positions: np.ndarray, directions: np.ndarray):
        self.positions, self.directions = positions, directions  # (2, 3) each

    def state(self, torso: np.ndarray, rotation: np.ndarray, destination: np.ndarray,
              attitude: tuple[float, float] | None = None) -> BodyState:
        if attitude is None:
            # pitch nose-down positive about +y, roll about +x (sim/readout.py's convention)
            pitch = float(math.asin(max(-1.0, min(1.0, -rotation[2, 0]))))
            roll = float(math.atan2(rotation[2, 1], rotation[2, 2]))
        else:
            pitch, roll = attitude
        return BodyState(eye_pos=torso + self.positions @ rotation.T,
                         eye_dir=self.directions @ rotation.T, destination=destination,
                         pitch=np.float64(pitch), roll=np.float64(roll),
                         torso_height=np.float64(torso[2]))


def eye_model(built) -> EyeModel:
    """The eyes of a built model, in its torso's frame, at the standing pose."""
    import mujoco

    m, d = built.model, mujoco.MjData(built.model)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    mujoco.mj_forward(m, d)
    torso = m.body("torso").id
    r, p = d.xmat[torso].reshape(3, 3), d.xpos[torso]
    pos, dirs = [], []
    for eye in ("eye_left", "eye_right"):
        s = m.site(eye).id
        pos.append(r.T @ (d.site_xpos[s] - p))
        dirs.append(r.T @ d.site_xmat[s].reshape(3, 3)[:, 0])
    return EyeModel(np.array(pos), np.array(dirs))


class CameraBody:
    """A BodySource fed by a camera (start with `start()`, end with `close()`)."""

    def __init__(self, source: str, layout: TagLayout, intrinsics: CameraIntrinsics,
                 eyes: EyeModel, attitude: Callable[[], tuple[float, float]] | None = None,
                 stale_s: float = STALE_S, clock: Callable[[], float] = time.monotonic,
                 on_frame: Callable[[np.ndarray, FramePose | None], None] | None = None):
        from calibration.camera import open_video

        self.source, self.layout, self.cam, self.eyes = source, layout, intrinsics, eyes
        self.attitude, self.stale_s, self.clock = attitude, stale_s, clock
        self.on_frame = on_frame  # sees every frame and its pose (parity's localization)
        capture = open_video(source)
        if capture is None:
            raise ConfigError(f"camera {source}: cannot be opened (a device index, /dev/videoN "
                              f"or a stream URL); refusing before any torque is enabled")
        self.capture = capture
        self.lock = threading.Lock()
        self.latest: tuple[float, np.ndarray, np.ndarray] | None = None  # t, torso, R
        self.destination = np.full(3, np.nan)
        self.frames, self.frames_lost, self.frames_late = 0, 0, 0
        self._timer = FrameTimer()
        self.first_frame_t: float | None = None
        self.ages_s: list[float] = []
        self.size_checked = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)

    def start(self, timeout_s: float = FIRST_POSE_S) -> None:
        self._thread.start()
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            with self.lock:
                ready = self.latest is not None and bool(np.all(np.isfinite(
                    self.destination)))
                error = getattr(self, "error", None)
            if error:
                self.close()
                raise ConfigError(error)
            if ready:
                return
            time.sleep(0.01)
        self.close()
        raise ConfigError(f"camera {self.source}: no frame showing a floor tag, the rig tag "
                          f"and the destination tag within {timeout_s:g} s; refusing before "
                          f"any torque is enabled")

    def _run(self) -> None:
        while not self._stop.is_set():
            ok, frame = self.capture.read()
            t = self.clock()
            if not ok or frame is None:
                with self.lock:
                    self.frames_lost += 1
                if self._stop.wait(0.01):
                    return
                continue
            if not self.size_checked:
                h, w = frame.shape[:2]
                if (w, h) != (self.cam.width, self.cam.height):
                    with self.lock:
                        self.error = (f"camera {self.source}: frames are {w}x{h}, the "
                                      f"calibration is for {self.cam.width}x{self.cam.height}")
                    return
                self.size_checked = True
            pose = estimate(frame, self.layout, self.cam)
            if self.on_frame is not None:
                self.on_frame(frame, pose)
            late = self._timer.late(t)
            with self.lock:
                self.frames += 1
                self.frames_late += late
                self.first_frame_t = self.first_frame_t or t
                if pose is None:
                    self.frames_lost += 1
                    continue
                self.latest = (t, pose.torso_position, pose.torso_rotation)
                if np.all(np.isfinite(pose.destination)):
                    self.destination = pose.destination

    def body_state(self) -> BodyState:
        with self.lock:
            latest, destination = self.latest, self.destination.copy()
        now = self.clock()
        if latest is None or now - latest[0] > self.stale_s:
            age = math.inf if latest is None else now - latest[0]
            raise SourceLost(f"safe stop: no camera pose for {age:.2f} s (limit "
                             f"{self.stale_s:g} s)")
        self.ages_s.append(now - latest[0])
        attitude = self.attitude() if self.attitude is not None else None
        return self.eyes.state(latest[1], latest[2], destination, attitude)

    def report(self) -> dict[str, float | int | None]:
        with self.lock:
            frames, lost, first = self.frames, self.frames_lost, self.first_frame_t
            late = self.frames_late
        span = self.clock() - first if first is not None else 0.0
        ages = np.asarray(self.ages_s)
        return {"camera_fps": frames / span if span > 0 else None,
                "pose_age_p99_ms": float(np.percentile(ages, 99) * 1e3) if ages.size else None,
                "frames_lost": lost, "frames_late": late}

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.capture.release()
