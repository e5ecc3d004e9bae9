"""Dynamixel Protocol 2.0 packets: CRC-16, byte stuffing, encoding and a stream parser.

Shared by the virtual servos (which decode instructions and encode status packets) and
by the diagnostics of the real bus driver. Layout (the ROBOTIS e-Manual; docs/hardware.md):
``FF FF FD 00 | ID | LEN_L LEN_H | INST | params… | CRC_L CRC_H``, LEN = stuffed
parameter bytes + 3, CRC over the whole stuffed packet before the CRC.
"""

from __future__ import annotations

from typing import NamedTuple

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 252

PING, READ, WRITE, REG_WRITE, ACTION, FACTORY_RESET, REBOOT, CLEAR = 1, 2, 3, 4, 5, 6, 8, 0x10
STATUS = 0x55
SYNC_READ, SYNC_WRITE, FAST_SYNC_READ = 0x82, 0x83, 0x8A
BULK_READ, BULK_WRITE, FAST_BULK_READ = 0x92, 0x93, 0x9A

# Status ERR byte: bit 7 Alert, bits 0-6 one error number.
ERR_RESULT_FAIL, ERR_INSTRUCTION, ERR_CRC, ERR_DATA_RANGE = 1, 2, 3, 4
ERR_DATA_LENGTH, ERR_DATA_LIMIT, ERR_ACCESS = 5, 6, 7
ALERT = 0x80


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_TABLE = _crc_table()


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC-16/BUYPASS: polynomial 0x8005, initial 0, not reflected, no final XOR."""
    table = _TABLE
    for b in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert FD after every FF FF FD inside instruction+params."""
    return body.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def encode(dxl_id: int, instruction: int, params: bytes = b"", stuffed: bool = True) -> bytes:
    """A whole packet: header, ID, length, instruction, (stuffed) params, CRC."""
    body = bytes([instruction]) + bytes(params)
    if stuffed:
        body = stuff(body)
    n = len(body) + 2
    packet = HEADER + bytes([dxl_id, n & 0xFF, n >> 8]) + body
    crc = crc16(packet)
    return packet + bytes([crc & 0xFF, crc >> 8])


def encode_status(dxl_id: int, error: int, params: bytes = b"") -> bytes:
    return encode(dxl_id, STATUS, bytes([error]) + bytes(params))


class Packet(NamedTuple):
    dxl_id: int
    instruction: int
    params: bytes  # unstuffed


class PacketParser:
    """Feed bytes as they arrive; complete packets come out, line noise is skipped.

    A packet with a bad CRC is reported as ``(None, raw)`` so the receiver can answer
    with a CRC error or ignore it, as the real servos do.
    """

    MAX_LENGTH = 1024

    def __init__(self) -> None:
        self.buffer = bytearray()

    def feed(self, data: bytes) -> list[tuple[Packet | None, bytes]]:
        self.buffer += data
        out: list[tuple[Packet | None, bytes]] = []
        buf = self.buffer
        while True:
            start = buf.find(HEADER)
            if start < 0:
                # Keep a possible partial header at the end, drop the rest.
                keep = next((k for k in (3, 2, 1) if buf.endswith(HEADER[:k])), 0)
                del buf[: len(buf) - keep]
                return out
            if start:
                del buf[:start]
            if len(buf) < 7:
                return out
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > self.MAX_LENGTH:
                del buf[:1]  # not a real header: resynchronise on the next one
                continue
            total = 7 + length
            if len(buf) < total:
                return out
            raw = bytes(buf[:total])
            del buf[:total]
            crc = raw[-2] | (raw[-1] << 8)
            if crc16(raw[:-2]) != crc:
                out.append((None, raw))
                continue
            body = unstuff(raw[7:-2])
            out.append((Packet(raw[4], body[0], body[1:]), raw))


def u16(b: bytes, i: int = 0) -> int:
    return b[i] | (b[i + 1] << 8)


def s32(value_bytes: bytes) -> int:
    return int.from_bytes(value_bytes[:4], "little", signed=True)
