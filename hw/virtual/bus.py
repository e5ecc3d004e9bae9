"""Serve a virtual chain on a pseudo-terminal, so the real dynamixel-sdk can open it.

The slave side's path (``/dev/pts/N``) is what a user passes as the port. A server
thread reads the master side, parses packets, lets the chain answer and writes the
replies after their delays (Return Delay Time, fault delays, and in wire-accurate mode
the byte time at the configured baud). Between packets it ticks the chain every few
milliseconds so Bus Watchdogs fire when the host goes quiet.
"""

from __future__ import annotations

import array
import contextlib
import fcntl
import heapq
import os
import select
import termios
import threading
import time
import tty

from hw.control_table import BAUD_RATES
from hw.protocol import PacketParser
from hw.virtual.chain import VirtualChain

IDLE_TICK_S = 0.005
TCGETS2 = 0x802C542A  # _IOR('T', 0x2A, struct termios2): Linux, the asm-generic value
SPEED_CODES = {getattr(termios, f"B{b}"): b for b in BAUD_RATES.values()
               if hasattr(termios, f"B{b}")}


def pty_baud(fd: int) -> int | None:
    """The speed the host set on the pty (its termios), in baud; None if unreadable.

    termios2 (TCGETS2) holds any rate, 4.5 Mbps included; the plain termios speed codes
    are the fallback.
    """
    buf = array.array("i", [0] * 64)
    with contextlib.suppress(OSError):
        fcntl.ioctl(fd, TCGETS2, buf)
        if buf[10] > 0:
            return int(buf[10])  # c_ospeed
    try:
        code = termios.tcgetattr(fd)[5]
    except termios.error:
        return None
    return SPEED_CODES.get(code)


class VirtualBus:
    """A virtual chain served on a pty; `path` is the port a host opens (module docstring).

    With `check_baud`, a servo hears a packet only when the host's port speed equals its
    Baud Rate item, as on a real bus (at another speed the bytes are noise to it).
    """

    def __init__(self, chain: VirtualChain, wire_accurate: bool = False,
                 check_baud: bool = False):
        self.chain = chain
        self.wire_accurate = wire_accurate
        self.check_baud = check_baud
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no newline translation before a client opens it
        self.path = os.ttyname(self.slave)
        self.parser = PacketParser()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._pending: list[tuple[float, int, bytes]] = []  # (due, seq, bytes)
        self._seq = 0
        self.bytes_in = 0
        self.host_time_s = 0.0  # time spent answering (the emulator's own cost)
        self.packets = 0

    def __enter__(self) -> VirtualBus:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:
        self._thread = threading.Thread(target=self._serve, name="virtual-dynamixel",
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    def _byte_time(self) -> float:
        if not self.wire_accurate or not self.chain.servos:
            return 0.0
        baud = BAUD_RATES.get(self.chain.servos[0].get("baud_rate"), 1_000_000)
        return 10.0 / baud

    def _serve(self) -> None:
        while not self._stop.is_set():
            timeout = IDLE_TICK_S
            if self._pending:
                timeout = max(0.0, min(timeout, self._pending[0][0] - time.monotonic()))
            try:
                ready, _, _ = select.select([self.master], [], [], timeout)
            except (OSError, ValueError):
                return
            if ready:
                try:
                    data = os.read(self.master, 4096)
                except OSError:  # no client has the slave open right now
                    time.sleep(IDLE_TICK_S)
                    data = b""
                if data:
                    self._receive(data)
            else:
                self.chain.tick()
            self._flush()

    def _receive(self, data: bytes) -> None:
        t0 = time.monotonic()
        self.bytes_in += len(data)
        byte_time = self._byte_time()
        baud = pty_baud(self.slave) if self.check_baud else None
        for packet, raw in self.parser.feed(data):
            self.packets += 1
            replies = self.chain.handle(packet, baud) if packet else \
                self.chain.crc_error(raw, baud)
            wire = byte_time * len(raw)
            for reply in replies:
                due = t0 + wire + reply.delay_s + byte_time * len(reply.data)
                heapq.heappush(self._pending, (due, self._seq, reply.data))
                self._seq += 1
        self.host_time_s += time.monotonic() - t0

    def _flush(self) -> None:
        now = time.monotonic()
        while self._pending and self._pending[0][0] <= now:
            _, _, data = heapq.heappop(self._pending)
            try:
                os.write(self.master, data)
            except OSError:
                return
