"""The fixed-rate loop, on a fake clock (no wall-clock luck), and the IMU line protocol."""

from __future__ import annotations

import itertools
import threading

import pytest

from controller.realtime import RealtimeLoop
from tests.conftest import wait_until


class FakeClock:
    """Time moves only when slept, spun (a little per read) or worked (by the step)."""

    def __init__(self, spin_step: float = 1e-5):
        self.now, self.spin_step, self.slept = 0.0, spin_step, []

    def clock(self) -> float:
        self.now += self.spin_step
        return self.now

    def sleep(self, dt: float) -> None:
        self.slept.append(dt)
        self.now += dt


def test_ticks_land_on_absolute_deadlines():
    fc = FakeClock()
    loop = RealtimeLoop(1 / 60, spin_s=0.001, clock=fc.clock, sleep=fc.sleep)
    starts = []
    stats = loop.run(lambda k, now: starts.append(now), duration_s=1.0)
    assert stats.ticks == 60 and stats.overruns == 0
    for k, t in enumerate(starts):  # no drift: tick k starts k/60 after tick 0
        assert t - starts[0] == pytest.approx(k / 60, abs=2e-4)
    assert min(stats.lateness_s) >= 0 and max(stats.lateness_s) < 2e-4
    assert all(s <= 1 / 60 for s in fc.slept)  # sleeps stop short, then it spins


def test_overrun_skips_whole_periods_instead_of_bursting():
    fc = FakeClock()
    loop = RealtimeLoop(0.01, spin_s=0.001, clock=fc.clock, sleep=fc.sleep)
    starts = []

    def step(k, now):
        starts.append(now)
        if k == 3:
            fc.now += 0.035  # this tick takes 3.5 periods

    stats = loop.run(step, duration_s=0.2)
    assert stats.overruns == 1 and stats.missed_periods == 3
    (overrun,) = stats.overrun_log  # when it happened, to match against other timelines
    assert overrun.tick == 3 and overrun.missed == 3
    assert overrun.deadline_s == pytest.approx(0.03, abs=3e-4)
    assert overrun.done_s - overrun.deadline_s == pytest.approx(0.035, abs=3e-4)
    gaps = [b - a for a, b in itertools.pairwise(starts)]
    assert gaps[3] == pytest.approx(0.04, abs=3e-4)  # next tick on the next free deadline
    assert all(g == pytest.approx(0.01, abs=3e-4) for i, g in enumerate(gaps) if i != 3)


def test_stops_on_event_and_reports_percentiles():
    fc = FakeClock()
    stop = threading.Event()
    loop = RealtimeLoop(0.01, clock=fc.clock, sleep=fc.sleep)
    stats = loop.run(lambda k, now: stop.set() if k == 9 else None, stop=stop)
    assert stats.ticks == 10
    s = stats.summary()
    assert s["ticks"] == 10 and s["lateness_p99_ms"] <= s["lateness_max_ms"] < 0.2


def test_imu_line_protocol_over_a_pyserial_loopback():
    from hw.imu import SerialImu

    imu = SerialImu("loop://", stale_s=5.0)  # the line protocol here, not the stale limit
    try:
        imu.port.write(b"garbage\n12.5,-3.0\n")
        assert wait_until(imu.fresh, 3)
        pitch, roll = imu.attitude()
        assert pitch == pytest.approx(0.21817, abs=1e-4) and roll == pytest.approx(-0.05236,
                                                                                     abs=1e-4)
        assert imu.bad_lines == 1
    finally:
        imu.close()
