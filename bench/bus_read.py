"""Sync Read latency with the SDK's own spinning read vs `WaitingPortHandler`, side by side.

    python bench/bus_read.py [--cycles 3000] [--rounds 6]

Starts `trex emulate --servos 6` in its own process (as a USB adapter would be), then does
the deployment's per-tick read — one 6-servo Sync Read of 126–135 — every 5 ms, alternating
rounds between the SDK's readPort (polls the non-blocking port in a tight loop) and
hw/bus.py's WaitingPortHandler (waits in select() on the port). Reports each one's latency
percentiles and the CPU time the read costs this process.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import dynamixel_sdk as sdk
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from hw.bus import WaitingPortHandler


class SwitchablePort(WaitingPortHandler):
    waiting = True

    def readPort(self, length: int) -> bytes:
        if self.waiting:
            return super().readPort(length)
        return sdk.PortHandler.readPort(self, length)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=3000, help="reads per handler")
    ap.add_argument("--rounds", type=int, default=6)
    args = ap.parse_args()
    emu = subprocess.Popen([sys.executable, "-m", "trex.cli", "emulate", "--servos", "6",
                            "--baud", "1000000"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        port = SwitchablePort(emu.stdout.readline().strip())
        port.openPort()
        port.setBaudRate(1_000_000)
        ph = sdk.PacketHandler(2.0)
        for i in range(1, 7):
            ph.write1ByteTxRx(port, i, 9, 0)  # Return Delay Time 0, as trex deploy sets it
        read = sdk.GroupSyncRead(port, ph, 126, 10)
        for i in range(1, 7):
            read.addParam(i)
        per_round = max(1, args.cycles // args.rounds)
        got = {True: [], False: []}
        cpu = {True: 0.0, False: 0.0}
        failures = {True: 0, False: 0}
        for r in range(2 * args.rounds):
            port.waiting = r % 2 == 0
            for _ in range(per_round):
                c0, t0 = time.process_time(), time.perf_counter()
                failures[port.waiting] += read.txRxPacket() != sdk.COMM_SUCCESS
                got[port.waiting].append(time.perf_counter() - t0)
                cpu[port.waiting] += time.process_time() - c0
                time.sleep(0.005)
        port.closePort()
    finally:
        emu.terminate()
        emu.wait(timeout=30)
    res = {}
    for waiting, name in ((False, "sdk_spin"), (True, "waiting")):
        ms = np.array(got[waiting]) * 1e3
        p50, p99, top = np.percentile(ms, [50, 99, 100])
        res[name] = {"reads": len(ms), "p50_ms": p50, "p99_ms": p99, "max_ms": top,
                     "over_2ms": int(np.sum(ms > 2)), "failures": failures[waiting],
                     "cpu_ms_per_read": cpu[waiting] / len(ms) * 1e3}
        print(f"{name:9s} Sync Read of 6 servos: p50 {p50:.3f} ms, p99 {p99:.3f} ms, max "
              f"{top:.3f} ms, {res[name]['over_2ms']} of {len(ms)} over 2 ms; CPU "
              f"{res[name]['cpu_ms_per_read']:.3f} ms per read")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
