"""The rig twin's body state over a serial line (a second pty of `trex emulate`).

Line protocol (ASCII, one sample per line): 18 comma-separated numbers — left eye
position (3), right eye position (3), left eye facing (3), right eye facing (3),
destination (3), pitch, roll, torso height (m, rad). The newest complete line wins; a
background thread reads, so the 60 Hz tick never waits on it.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
import tty
from collections.abc import Callable

import numpy as np

from controller.brain import CONTROL_DT
from controller.errors import TrexError
from controller.interfaces import BodyState
from hw.serial_lines import LineReader, SourceLost

FIELDS = 18


def encode_body(state: BodyState) -> bytes:
    values = np.concatenate([np.ravel(state.eye_pos), np.ravel(state.eye_dir),
                             np.ravel(state.destination), np.ravel(state.pitch),
                             np.ravel(state.roll), np.ravel(state.torso_height)])
    return (",".join(f"{v:.7g}" for v in values) + "\n").encode()


def decode_body(line: bytes) -> BodyState:
    v = [float(x) for x in line.decode("ascii").strip().split(",")]
    if len(v) != FIELDS or not all(math.isfinite(x) for x in v):
        raise ValueError("bad body line")
    a = np.array(v)
    return BodyState(a[0:6].reshape(2, 3), a[6:12].reshape(2, 3), a[12:15], a[15], a[16],
                     a[17])


class BodyLink:
    """The newest body state from the twin's stream; a dead or silent stream (no line for
    `stale_s`) raises SourceLost on the next read, so the deploy makes a safe stop."""

    def __init__(self, url: str, initial: BodyState, timeout_s: float = 2.0,
                 stale_s: float = 0.5):
        self.state, self.samples, self.bad_lines = initial, 0, 0
        self.stale_s, self.updated = stale_s, time.monotonic()
        self._first = threading.Event()
        self._reader = LineReader(url, self._line, 1_000_000, "the twin's body link")
        if not self._first.wait(timeout_s):
            self.close()
            raise TrexError(f"no body state on {url} within {timeout_s:g} s; it is the second "
                            f"line 'trex emulate --plant twin' prints")

    def _line(self, line: bytes) -> None:
        try:
            self.state = decode_body(line)
        except (ValueError, UnicodeDecodeError):
            self.bad_lines += 1
            return
        self.samples += 1
        self.updated = time.monotonic()
        self._first.set()

    def body_state(self) -> BodyState:
        self._reader.check()
        age = time.monotonic() - self.updated
        if age > self.stale_s:
            raise SourceLost(f"safe stop: no body state from the twin for {age:.2f} s")
        return self.state

    def close(self) -> None:
        self._reader.close()


class BodyStream:
    """The writer side: a pty that carries `sample()` at 60 Hz, newest line first.

    `trex emulate --plant twin` serves the twin's body state this way; `BodyLink` on the
    deploy side reads it. A reader that falls behind loses lines, never stalls the writer.
    """

    def __init__(self, sample: Callable[[], BodyState], period_s: float = CONTROL_DT):
        self._sample, self._period = sample, period_s
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self._slave)
        self.lines = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="body-stream", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self._period):
            line = encode_body(self._sample())
            with contextlib.suppress(OSError):  # nobody reading (buffer full): drop it
                os.write(self.master, line)
                self.lines += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
