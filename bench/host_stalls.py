"""Does the machine itself pause? A witness that does nothing but sleep 1 ms at a time.

    python bench/host_stalls.py [--seconds 60] [--threshold-ms 4]

A process that only sleeps for 1 ms and looks at the clock has nothing of its own that
could make it late by several milliseconds on an idle 2-core machine. When it wakes up
that late anyway, the whole machine was paused (on a virtual machine: the hypervisor did
not run our vCPUs). bench/realtime.py runs this witness beside `trex deploy` and matches
each of the loop's overruns against the witness's gaps, so the loop's own misses are told
apart from the machine's.
"""

from __future__ import annotations

import argparse
import threading
import time
from typing import NamedTuple


class Gap(NamedTuple):
    start_s: float  # on time.perf_counter (CLOCK_MONOTONIC: the same in every process)
    end_s: float

    @property
    def ms(self) -> float:
        return (self.end_s - self.start_s) * 1e3


class StallWitness:
    """Sleeps 1 ms at a time on a thread; records every wake-up later than the threshold."""

    def __init__(self, threshold_s: float = 0.004, nap_s: float = 0.001):
        self.threshold, self.nap = threshold_s, nap_s
        self.gaps: list[Gap] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="stall-witness", daemon=True)

    def __enter__(self) -> StallWitness:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)

    def _watch(self) -> None:
        before = time.perf_counter()
        while not self._stop.is_set():
            time.sleep(self.nap)
            after = time.perf_counter()
            if after - before > self.threshold:
                self.gaps.append(Gap(before, after))
            before = after

    def overlapping(self, start_s: float, end_s: float) -> list[Gap]:
        return [g for g in self.gaps if g.start_s < end_s and g.end_s > start_s]


def describe(gaps: list[Gap]) -> str:
    if not gaps:
        return "no pause"
    longest = max(g.ms for g in gaps)
    return f"{len(gaps)} pauses, longest {longest:.1f} ms, {sum(g.ms for g in gaps):.0f} ms in all"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--threshold-ms", type=float, default=4.0)
    args = ap.parse_args()
    with StallWitness(args.threshold_ms / 1e3) as witness:
        time.sleep(args.seconds)
    print(f"{args.seconds:.0f} s of 1 ms sleeps, wake-ups later than {args.threshold_ms} ms: "
          f"{describe(witness.gaps)}")
    for g in sorted(witness.gaps, key=lambda g: -g.ms)[:10]:
        print(f"  {g.ms:6.1f} ms at t = {g.start_s:.3f} s")


if __name__ == "__main__":
    main()
