"""Pitch and roll from a serial IMU, over pyserial.

Line protocol (ASCII, one sample per line, any rate): ``PITCH_DEG,ROLL_DEG\\n`` — pitch
nose-down positive, roll right-side-down positive, degrees. Lines that do not parse are
counted and skipped. The newest complete line wins; a background thread reads the port,
so the 60 Hz tick never waits on it.
"""

from __future__ import annotations

import math
import time

from hw.serial_lines import LineReader, SourceLost


class SerialImu:
    def __init__(self, url: str, baud: int = 115200, stale_s: float = 0.5):
        self.stale_s = stale_s
        self.pitch = self.roll = 0.0
        self.updated = 0.0
        self.bad_lines = 0
        self._reader = LineReader(url, self._line, baud, "IMU port")
        self.port = self._reader.port

    def _line(self, line: bytes) -> None:
        try:
            p, r = (float(x) for x in line.decode("ascii").strip().split(","))
            if not (math.isfinite(p) and math.isfinite(r)):
                raise ValueError
        except (ValueError, UnicodeDecodeError):
            self.bad_lines += 1
            return
        self.pitch, self.roll = math.radians(p), math.radians(r)
        self.updated = time.monotonic()

    def attitude(self) -> tuple[float, float]:
        """Pitch and roll (rad); SourceLost when the port died or, once it has spoken, it
        has been silent for `stale_s`."""
        self._reader.check()
        if self.updated and not self.fresh():
            raise SourceLost(f"safe stop: no IMU sample for {self.stale_s:g} s")
        return self.pitch, self.roll

    def wait_first(self, timeout_s: float = 2.0) -> bool:
        """Wait (bounded) for the first valid sample; False if none came."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and not self.updated and self._reader.lost is None:
            time.sleep(0.01)
        return bool(self.updated)

    def fresh(self) -> bool:
        return time.monotonic() - self.updated < self.stale_s

    def close(self) -> None:
        self._reader.close()
