"""A fixed-rate loop with absolute deadlines, for any body behind the joint interface.

Each tick has a deadline start + k·period. The loop sleeps until `spin_s` before it,
then spins on the clock for the rest (a sleep alone wakes up to a millisecond late).
On an overrun it logs, counts the missed periods and moves the deadline on by whole
periods — never bursting to catch up (as ros2_control does). It stops on a duration,
a stop event or Ctrl-C, and reports lateness and compute-time statistics.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from controller.brain import CONTROL_DT

log = logging.getLogger(__name__)

OVERRUN_LOG_LIMIT = 1000  # keep the first ones: a run that overruns all the time is broken


class Overrun(NamedTuple):
    """One overrun, on the loop's clock, so it can be matched against other processes'
    timelines (e.g. a witness that sees the whole machine pause)."""

    tick: int
    deadline_s: float  # when the tick was due
    done_s: float  # when its step returned, past the next deadline
    missed: int  # periods skipped afterwards


@dataclass
class LoopStats:
    ticks: int = 0
    overruns: int = 0  # ticks that ended past the next deadline
    missed_periods: int = 0  # deadlines skipped because of overruns
    lateness_s: list[float] = field(default_factory=list)  # tick start − deadline
    compute_s: list[float] = field(default_factory=list)  # time inside the step
    overrun_log: list[Overrun] = field(default_factory=list)
    interrupted: bool = False  # Ctrl-C (or a signal raised as KeyboardInterrupt) ended it

    def summary(self) -> dict[str, float | int]:
        def pct(values, q):
            return float(np.percentile(values, q) * 1e3) if values else float("nan")

        return {
            "ticks": self.ticks, "overruns": self.overruns,
            "missed_periods": self.missed_periods,
            "lateness_p50_ms": pct(self.lateness_s, 50),
            "lateness_p99_ms": pct(self.lateness_s, 99),
            "lateness_max_ms": pct(self.lateness_s, 100),
            "compute_p50_ms": pct(self.compute_s, 50), "compute_p99_ms": pct(self.compute_s, 99),
            "compute_max_ms": pct(self.compute_s, 100),
        }


class RealtimeLoop:
    """Calls a step once per period on absolute deadlines (sleep, then spin the rest).

    The clock and sleep are injectable, so tests run it on a fake clock; an overrun is
    logged and skipped over (never a burst of catch-up ticks).
    """

    def __init__(self, period_s: float = CONTROL_DT, spin_s: float = 0.001,
                 clock: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep):
        if not period_s > 0:
            raise ValueError("period must be positive")
        self.period, self.spin = float(period_s), float(spin_s)
        self.clock, self.sleep = clock, sleep

    def run(self, step: Callable[[int, float], None], duration_s: float | None = None,
            stop: threading.Event | None = None, stats: LoopStats | None = None) -> LoopStats:
        """Call step(tick_index, now) once per period until duration, stop or Ctrl-C."""
        stats = stats or LoopStats()
        stop = stop or threading.Event()
        start = self.clock()
        k = 0
        end = math.inf if duration_s is None else start + duration_s
        try:
            while not stop.is_set():
                deadline = start + k * self.period
                if deadline >= end:
                    break
                self._wait_until(deadline)
                now = self.clock()
                stats.lateness_s.append(now - deadline)
                step(k, now)
                done = self.clock()
                stats.compute_s.append(done - now)
                stats.ticks += 1
                k += 1
                late = done - (start + k * self.period)
                if late > 0:  # overran into the next period: skip, never burst
                    missed = int(late // self.period) + 1
                    stats.overruns += 1
                    stats.missed_periods += missed
                    if len(stats.overrun_log) < OVERRUN_LOG_LIMIT:
                        stats.overrun_log.append(Overrun(k - 1, deadline, done, missed))
                    log.warning("control tick %d overran by %.2f ms; skipping %d period(s)",
                                k - 1, late * 1e3, missed)
                    k += missed
        except KeyboardInterrupt:
            stats.interrupted = True  # the caller reports "interrupted", never "completed"
        return stats

    def _wait_until(self, deadline: float) -> None:
        remaining = deadline - self.clock()
        if remaining > self.spin:
            self.sleep(remaining - self.spin)
        while self.clock() < deadline:
            pass
