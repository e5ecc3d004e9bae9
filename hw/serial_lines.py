"""Read a serial port line by line on a background thread (IMU, twin body link)."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable

import serial

from controller.errors import TrexError


class SourceLost(TrexError):
    """A sensor line (IMU, twin body link) died or went stale mid-run: a safe stop."""


class LineReader:
    """Opens `url` with pyserial and calls `on_line(bytes)` for every complete line.

    When the port fails, the thread ends and `lost` says why (the reader's user turns that
    into a SourceLost on its next read).
    """

    def __init__(self, url: str, on_line: Callable[[bytes], None], baud: int, what: str):
        try:
            self.port = serial.serial_for_url(url, baudrate=baud, timeout=0.05)
        except (serial.SerialException, ValueError) as e:
            raise TrexError(f"cannot open {what} {url}: {e}") from None
        self.on_line = on_line
        self.what, self.url = what, url
        self.lost: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True, name=what)
        self._thread.start()

    def _read(self) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                buf += self.port.read(4096)
            except (serial.SerialException, OSError) as e:
                if not self._stop.is_set():
                    self.lost = f"lost the {self.what} {self.url}: {e}"
                return
            *lines, buf = buf.split(b"\n")
            for line in lines:
                self.on_line(line)

    def check(self) -> None:
        if self.lost is not None:
            raise SourceLost(f"safe stop: {self.lost}")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        with contextlib.suppress(serial.SerialException, OSError):
            self.port.close()
