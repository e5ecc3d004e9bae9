"""Pitch and roll from a serial IMU, over pyserial.

Line protocol (ASCII, one sample per line, any rate): ``PITCH_DEG,ROLL_DEG\\n`` — pitch
nose-down positive, roll right-side-down positive, degrees. Lines that do not parse are
counted and skipped. The newest complete line wins; the read never blocks the 60 Hz
tick (a background thread reads the port).
"""

from __future__ import annotations

import math
import threading
import time

import serial

from controller.errors import TrexError


class SerialImu:
    def __init__(self, url: str, baud: int = 115200, stale_s: float = 0.5):
        try:
            self.port = serial.serial_for_url(url, baudrate=baud, timeout=0.05)
        except (serial.SerialException, ValueError) as e:
            raise TrexError(f"cannot open IMU port {url}: {e}") from None
        self.stale_s = stale_s
        self.pitch = self.roll = 0.0
        self.updated = 0.0
        self.bad_lines = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True, name="imu")
        self._thread.start()

    def _read(self) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                buf += self.port.read(256)
            except serial.SerialException:
                return
            *lines, buf = buf.split(b"\n")
            for line in lines:
                try:
                    p, r = (float(x) for x in line.decode("ascii").strip().split(","))
                    if not (math.isfinite(p) and math.isfinite(r)):
                        raise ValueError
                except (ValueError, UnicodeDecodeError):
                    self.bad_lines += 1
                    continue
                self.pitch, self.roll = math.radians(p), math.radians(r)
                self.updated = time.monotonic()

    def attitude(self) -> tuple[float, float]:
        return self.pitch, self.roll

    def fresh(self) -> bool:
        return time.monotonic() - self.updated < self.stale_s

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.port.close()
