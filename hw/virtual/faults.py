"""Fault injection for the virtual chain, per servo and at a configurable rate.

Spec: comma-separated faults, each ``KIND[=VALUE][:RATE][@IDS]``:

| kind | effect on a reply | VALUE | RATE (default) |
|---|---|---|---|
| drop | no status packet | – | probability per reply (1.0) |
| crc | status packet with a corrupted CRC | – | probability (1.0) |
| delay | status packet sent VALUE ms late | ms (50) | probability (1.0) |
| garbage | random bytes on the line before the reply | bytes (8) | probability (1.0) |
| silent | the servo stops answering for good | after VALUE packets (0) | – |
| overload, overheating, voltage | hardware error | after VALUE packets (0) | per packet, once |

IDS is one ID or several joined with ``+`` (e.g. ``@2+3``); without it, every servo.
Example: ``drop:0.05@2,overload=100@3,garbage:0.01``.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from controller.errors import ConfigError
from hw.control_table import HW_INPUT_VOLTAGE, HW_OVERHEATING, HW_OVERLOAD

REPLY_FAULTS = ("drop", "crc", "delay", "garbage")
EVENT_FAULTS = {"silent": None, "overload": HW_OVERLOAD, "overheating": HW_OVERHEATING,
                "voltage": HW_INPUT_VOLTAGE}
DEFAULT_VALUE = {"delay": 50.0, "garbage": 8.0, "silent": 0.0, "overload": 0.0,
                 "overheating": 0.0, "voltage": 0.0}
# The largest VALUE of each kind: a delay of 10 s, a burst of 1 kB, an event after 10⁹
# packets; past these a fault stops being a fault and becomes a hang.
MAX_VALUE = {"delay": 10_000.0, "garbage": 1024.0, "drop": 0.0, "crc": 0.0}
MAX_EVENT_AFTER = 1e9


@dataclass(frozen=True)
class Fault:
    kind: str
    value: float
    rate: float
    ids: frozenset[int] | None  # None: every servo

    def applies(self, dxl_id: int) -> bool:
        return self.ids is None or dxl_id in self.ids


def parse_faults(spec: str) -> list[Fault]:
    faults = []
    for part in filter(None, (x.strip() for x in (spec or "").split(","))):
        rest, _, ids_text = part.partition("@")
        rest, _, rate_text = rest.partition(":")
        kind, _, value_text = rest.partition("=")
        kind = kind.strip().lower()
        if kind not in REPLY_FAULTS and kind not in EVENT_FAULTS:
            choices = ", ".join((*REPLY_FAULTS, *EVENT_FAULTS))
            raise ConfigError(f"faults: unknown fault {kind!r} in {part!r}; choose from "
                              f"{choices}")
        try:
            value = float(value_text) if value_text else DEFAULT_VALUE.get(kind, 0.0)
            rate = float(rate_text) if rate_text else 1.0
            ids = frozenset(int(i) for i in ids_text.split("+")) if ids_text else None
        except ValueError:
            raise ConfigError(f"faults: cannot read {part!r}; the form is "
                              f"KIND[=VALUE][:RATE][@ID+ID]") from None
        counted = kind in ("garbage", *EVENT_FAULTS)  # bytes or packets
        if counted and math.isfinite(value) and value != int(value):
            raise ConfigError(f"faults: {part!r}: {kind} counts bytes or packets: a whole "
                              f"number")
        top = MAX_VALUE.get(kind, MAX_EVENT_AFTER)
        if not 0.0 <= rate <= 1.0 or not 0 <= value <= top:
            raise ConfigError(f"faults: {part!r}: rate must be in [0, 1] and value in "
                              f"[0, {top:g}]")
        if ids is not None and any(not 0 <= i <= 252 for i in ids):
            raise ConfigError(f"faults: {part!r}: servo IDs must be 0–252")
        faults.append(Fault(kind, value, rate, ids))
    return faults


class FaultInjector:
    """Decides, reply by reply, what goes wrong (seeded, so tests are reproducible)."""

    def __init__(self, faults: list[Fault], seed: int = 0):
        self.faults = faults
        self.rng = random.Random(seed)
        self.packets: dict[int, int] = {}  # per-servo key: packets addressed so far
        self.fired: set[tuple[int, int]] = set()

    def on_packet(self, key: int, dxl_id: int) -> list[int]:
        """Count a packet for a servo; returns hardware-error bits that fire now."""
        n = self.packets[key] = self.packets.get(key, 0) + 1
        bits = []
        for i, f in enumerate(self.faults):
            bit = EVENT_FAULTS.get(f.kind)
            if bit is None or not f.applies(dxl_id) or (i, key) in self.fired:
                continue
            if n > f.value and self.rng.random() < f.rate:
                self.fired.add((i, key))
                bits.append(bit)
        return bits

    def silent(self, key: int, dxl_id: int) -> bool:
        return any(f.kind == "silent" and f.applies(dxl_id) and
                   self.packets.get(key, 0) > f.value for f in self.faults)

    def reply_fault(self, dxl_id: int) -> tuple[str, float] | None:
        for f in self.faults:
            if f.kind in REPLY_FAULTS and f.applies(dxl_id) and self.rng.random() < f.rate:
                return f.kind, f.value
        return None

    def garbage(self, n: int) -> bytes:
        return bytes(self.rng.randrange(256) for _ in range(int(n)))
