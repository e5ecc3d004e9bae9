"""Benchmark the virtual chain: a 6-servo Sync Read + Sync Write cycle via dynamixel-sdk.

    python bench/virtual_chain.py [--cycles 2000] [--wire-accurate]

Reports the emulator's own time per cycle (parsing, control-table work, encoding) —
the "added host time" — and the client's whole cycle time over the pseudo-terminal.
Target: ≤ 1 ms of added host time per cycle, so the emulator never limits a 60 Hz loop.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import dynamixel_sdk as sdk

from hw.control_table import XL430_W250
from hw.virtual.bus import VirtualBus
from hw.virtual.chain import VirtualChain


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--wire-accurate", action="store_true")
    args = ap.parse_args()
    chain = VirtualChain({i: XL430_W250 for i in range(1, 7)})
    for s in chain.servos:
        s.set("return_delay_time", 0)
        s.set("baud_rate", 3)  # 1 Mbps
    with VirtualBus(chain, wire_accurate=args.wire_accurate) as bus:
        port = sdk.PortHandler(bus.path)
        port.openPort()
        port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)
        read = sdk.GroupSyncRead(port, ph, 126, 10)
        write = sdk.GroupSyncWrite(port, ph, 116, 4)
        for i in range(1, 7):
            read.addParam(i)
            write.addParam(i, (2048).to_bytes(4, "little"))
        for _ in range(50):
            read.txRxPacket()
        bus.host_time_s, packets0, failures = 0.0, bus.packets, 0
        t = time.perf_counter()
        for _ in range(args.cycles):
            failures += read.txRxPacket() != sdk.COMM_SUCCESS
            write.txPacket()
        cycle = (time.perf_counter() - t) / args.cycles
        host = bus.host_time_s / args.cycles
        port.closePort()
    res = {"cycles": args.cycles, "wire_accurate": args.wire_accurate,
           "host_ms_per_cycle": host * 1e3, "client_cycle_ms": cycle * 1e3,
           "packets": bus.packets - packets0, "failures": failures}
    print(f"emulator time per Sync Read + Sync Write (6 servos): {host * 1e3:.3f} ms "
          f"(target ≤ 1 ms); whole cycle seen by dynamixel-sdk: {cycle * 1e3:.3f} ms; "
          f"{failures} failed reads")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
