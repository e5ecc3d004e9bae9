"""Shared fixtures: built models are cached per session (compiling costs ~10 ms each)."""

from __future__ import annotations

import functools
import os
import signal

import pytest
from hypothesis import settings

os.environ.setdefault("MUJOCO_GL", "egl")

# A test run must not pass or fail by the draw: by default every run tries the same
# examples (cases found while exploring are pinned with @example). HYPOTHESIS_PROFILE=explore
# draws fresh ones.
settings.register_profile("repeatable", derandomize=True, database=None)
settings.register_profile("explore")
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))


@functools.cache
def built(name: str, scale: float | None = None):
    from sim.variants import build_variant

    return build_variant(name, scale=scale)


@pytest.fixture(params=["tail", "biped", "anatomical"])
def variant(request):
    return built(request.param)


def wait_until(predicate, timeout: float = 5.0, poll: float = 0.01) -> bool:
    """Poll a condition until it holds or `timeout` passes (every wait in the tests is
    bounded and waits on state, not on a guessed duration)."""
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll)
    return bool(predicate())


def _sigint_as_a_terminal_gives_it() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


# Popen keyword arguments for a child that a test stops with SIGINT (Ctrl-C). A shell
# starts a background job with SIGINT ignored, and a child inherits that: pytest run
# from `nohup … &` (or a CI runner that does the same) would otherwise send SIGINT to a
# process that cannot hear it. The child gets SIGINT's default before it starts, as from
# a terminal, and Python then turns it into KeyboardInterrupt as usual.
CTRL_C_ABLE = {"preexec_fn": _sigint_as_a_terminal_gives_it}


def reap(proc) -> None:
    """Kill a child a failed test left running, and collect it (no server or run outlives
    its test)."""
    if proc.poll() is None:
        proc.kill()
        proc.communicate()


PATIENT_ALLOWANCE_MS = 100.0


def patient_timeout(self, packet_length):
    """dynamixel-sdk's PortHandler.setPacketTimeout with 100 ms allowed twice (below)."""
    self.packet_start_time = self.getCurrentTime()
    self.packet_timeout = (self.tx_time_per_byte * packet_length
                           + 2 * PATIENT_ALLOWANCE_MS + 2.0)


def patient_port(path: str):
    """A dynamixel-sdk PortHandler that allows a reply 100 ms twice instead of the SDK's
    about 34 ms (its 16 ms USB latency allowance twice, plus 2 ms). A virtual servo's
    thread starved of CPU on a loaded machine can miss 34 ms, and a read returns 0 (seen
    in CI while evaluations ran beside it). Tests that check what the firmware answers,
    not how fast, use this; a timeout then takes ~202 ms to be declared."""
    import dynamixel_sdk as sdk

    class PatientPort(sdk.PortHandler):
        setPacketTimeout = patient_timeout

    return PatientPort(path)


def be_patient(port) -> None:
    """The same allowance on an opened port handler (e.g. DynamixelBus.port)."""
    import types

    port.setPacketTimeout = types.MethodType(patient_timeout, port)
