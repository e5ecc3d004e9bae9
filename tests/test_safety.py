"""Nothing lost, nothing left energised: deploy under a lost port and signals, and runs
that resume to the same result after a kill at any instant. Virtual chain only."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import trex
from controller import genome as genome_io
from controller.errors import TrexError
from controller.realtime import RealtimeLoop
from hw import protocol as p
from hw.control_table import MODELS
from hw.virtual.bus import VirtualBus
from hw.virtual.chain import VirtualChain
from hw.virtual.faults import FaultInjector, parse_faults
from tests.conftest import reap, wait_until
from trex.models import calibration_for_model
from trex.run_folder import RunFolder

TAIL = "results/paper/tail/best.npz"
TORQUE_ENABLE, BUS_WATCHDOG = 64, 98


class RecordingChain(VirtualChain):
    """A virtual chain that remembers every write it was sent: (id, address, first byte)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.writes: list[tuple[int, int, int]] = []

    def handle(self, packet, baud=None):
        if packet.instruction == p.WRITE and len(packet.params) >= 3:
            self.writes.append((packet.dxl_id, p.u16(packet.params), packet.params[2]))
        return super().handle(packet, baud)


def rig_chain(tmp_path: Path, faults: str = "", chain_type=VirtualChain):
    calib = calibration_for_model("tail")
    cal = tmp_path / "rig.json"
    calib.save(cal)
    chain = chain_type({j.servo_id: MODELS[j.servo_model] for j in calib.joints},
                       faults=FaultInjector(parse_faults(faults), 0))
    return chain, cal


def deploy_process(port: str, cal: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "trex.cli", "deploy", "--port", port,
                             "--genome", TAIL, "--calibration", str(cal), "--json", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def running(proc: subprocess.Popen, chain: VirtualChain) -> bool:
    """Torque on everywhere and the legs on their way: the deploy is in its loop."""
    return proc.poll() is None and all(s.torque_on for s in chain.servos) and \
        abs(chain.servos[1].get("present_position") - 2048) > 30


def test_the_watchdog_is_armed_before_torque_on_every_servo(tmp_path):
    chain, cal = rig_chain(tmp_path, chain_type=RecordingChain)
    with VirtualBus(chain) as vbus:
        report = trex.deploy(vbus.path, TAIL, cal, duration_s=0.3)
    assert report.final_torque == "off"
    for s in chain.servos:
        mine = [(a, v) for i, a, v in chain.writes if i == s.dxl_id]
        on = mine.index((TORQUE_ENABLE, 1))
        armed = [k for k, (a, v) in enumerate(mine) if a == BUS_WATCHDOG and v > 0]
        assert armed and armed[-1] < on, (s.dxl_id, mine)


@pytest.mark.parametrize("sig, name", [(signal.SIGTERM, "SIGTERM"), (signal.SIGHUP, "SIGHUP"),
                                       (signal.SIGINT, "SIGINT")])
def test_a_signal_ends_deploy_with_torque_off_and_a_report(tmp_path, sig, name):
    chain, cal = rig_chain(tmp_path)
    with VirtualBus(chain) as vbus:
        proc = deploy_process(vbus.path, cal, "--duration", "60")
        try:
            assert wait_until(lambda: running(proc, chain), 60), proc.stderr.read() \
                if proc.poll() is not None else "not running"
            proc.send_signal(sig)
            out, err = proc.communicate(timeout=30)
        finally:
            reap(proc)
    assert proc.returncode == 0, err
    rep = json.loads(out.strip().splitlines()[-1])
    assert rep["outcome"] == "interrupted" and rep.get("signal") == name
    assert rep["final_torque"] == "off" and 0 < rep["ticks"] < 60 * 60
    assert all(s.get("torque_enable") == 0 for s in chain.servos)
    assert "Traceback" not in err


def test_losing_the_port_mid_deploy_is_a_safe_stop_with_a_report(tmp_path):
    chain, cal = rig_chain(tmp_path)
    vbus = VirtualBus(chain)
    vbus.start()
    proc = deploy_process(vbus.path, cal, "--duration", "60")
    try:
        assert wait_until(lambda: running(proc, chain), 60)
        vbus.stop()  # the emulator is gone: its pty closes under the deploy
        out, err = proc.communicate(timeout=60)
    finally:
        reap(proc)
    assert proc.returncode == 3, err
    assert "Traceback" not in err
    rep = json.loads(out.strip().splitlines()[-1])
    assert "lost the port" in rep["outcome"] or "failed bus cycles" in rep["outcome"], rep
    assert rep["final_torque"] != "off" and "unknown" in rep["final_torque"]
    assert rep["unreachable_servos"] == [1, 2, 3, 4, 5, 6]
    # Unreachable, the servos stop by themselves: every Bus Watchdog trips within 200 ms.
    assert wait_until(lambda: (chain.tick(), all(s.get("bus_watchdog") == 0xFF
                                                 for s in chain.servos))[1], 5)


def test_a_servo_that_stops_answering_is_named_in_final_torque(tmp_path):
    chain, cal = rig_chain(tmp_path, "silent=200@5")
    with VirtualBus(chain) as vbus:
        report = trex.deploy(vbus.path, TAIL, cal, duration_s=5)
    assert report.exit_code == 3 and report.final_torque == "unknown at servo 5"
    assert report.unreachable_servos == [5]
    assert all(s.get("torque_enable") == 0 for s in chain.servos if s.dxl_id != 5)


class CallingLoop(RealtimeLoop):
    """The real-time loop that calls `call()` before its step number `at` (from 0): a
    stall, a stop, a Ctrl-C, a link that dies.

    It counts the steps actually run, not the period index: on a busy machine an overrun
    skips periods, and a hook keyed to a period number could fire late or never."""

    def __init__(self, at: int, call):
        super().__init__()
        self.at, self.call = at, call

    def run(self, step, duration_s=None, stop=None, stats=None):
        calls = 0

        def hooked(k, now):
            nonlocal calls
            if calls == self.at:
                self.call()
            calls += 1
            step(k, now)

        return super().run(hooked, duration_s=duration_s, stop=stop, stats=stats)


def press_ctrl_c() -> None:
    raise KeyboardInterrupt


def test_a_tripped_bus_watchdog_is_a_safe_stop_not_a_silent_freeze(tmp_path):
    """A host stall past the Bus Watchdog's 200 ms stops every servo, which then refuse
    goals without a word (a Sync Write has no reply). The deploy reads the watchdogs back
    and stops safely instead of 'completing' a run in which nothing moved."""
    chain, cal = rig_chain(tmp_path)
    with VirtualBus(chain) as vbus:
        report = trex.deploy(vbus.path, TAIL, cal, duration_s=3,
                             loop=CallingLoop(at=10, call=lambda: time.sleep(0.35)))
    assert report.exit_code == 3, report.outcome
    assert "Bus Watchdog stopped servo(s) 1 (left_hip)" in report.outcome
    assert report.final_torque == "off"
    assert all(s.get("torque_enable") == 0 for s in chain.servos)
    # found at the next watchdog read-back (every 30 ticks), or the one after if that
    # single reply is lost on a busy machine
    assert report.ticks < 90


def test_ctrl_c_in_the_library_is_interrupted_not_completed(tmp_path):
    chain, cal = rig_chain(tmp_path)
    with VirtualBus(chain) as vbus:
        report = trex.deploy(vbus.path, TAIL, cal, duration_s=10,
                             loop=CallingLoop(at=30, call=press_ctrl_c))
    assert report.outcome == "interrupted" and report.ticks == 30
    assert report.final_torque == "off"


# -- runs ------------------------------------------------------------------------------
SMALL = {"population": 8, "steps": 40, "seed": 4, "workers": 1}


class Killed(BaseException):
    """A kill: nothing after it runs (not an Exception, so no handler catches it)."""


class KillingFolder(RunFolder):
    """Dies in generation `at`'s commit after `renames` of its three renames."""

    def __init__(self, path, at: int, renames: int):
        super().__init__(path)
        self.at, self.renames, self.done = at, renames, 0
        self.generation = 0

    def commit(self, cp, best_meta):
        self.generation = cp.generation
        self.done = 0
        if cp.generation == self.at and self.renames == 0:
            for name in ("checkpoint.npz", "best.npz"):  # what a kill mid-write leaves
                (self.path / f".{name}.k1ll3d.npz").write_bytes(b"half a file")
            raise Killed
        super().commit(cp, best_meta)

    def _renamed(self, name):
        self.done += 1
        if self.generation == self.at and self.done == self.renames:
            raise Killed


def rows(folder: Path) -> list[dict]:
    with open(folder / "history.csv") as f:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]


def evolve_in(folder, generations: int, resume: bool = False):
    from trex.evolution import EvolutionRun, make_evaluation
    from trex.run_config import config_from_dict

    cfg = config_from_dict({**SMALL, "generations": generations})
    evaluate, close = make_evaluation(cfg)
    try:
        run = EvolutionRun(folder, cfg, calibration_for_model("tail").joint_names, evaluate,
                           resume)
        return run.run()
    finally:
        close()


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "run"
    trex.evolve({**SMALL, "generations": 4}, out=out)
    return out


@pytest.mark.parametrize("at, renames", [(1, 0), (2, 0), (2, 1), (2, 2), (4, 1), (4, 2)])
def test_a_kill_at_any_instant_resumes_to_the_uninterrupted_result(tmp_path, whole, at,
                                                                   renames):
    out = tmp_path / "run"
    folder = KillingFolder(out, at, renames)
    folder.acquire()
    with pytest.raises(Killed):
        if at == 1 and renames == 0:
            folder.mark_held()
        evolve_in(folder, 4)
    os.close(folder._lock_fd)  # the killed process's lock goes with it
    summary = trex.evolve(None, out=out, resume=True)
    assert rows(out) == rows(whole)
    a, meta_a = genome_io.load(out / "best.npz")
    b, meta_b = genome_io.load(whole / "best.npz")
    np.testing.assert_array_equal(a, b)
    assert meta_a.fitness == meta_b.fitness == summary.best_fitness
    assert not RunFolder(out).leftovers() and not (out / ".lock").exists()


class CtrlCFolder(RunFolder):
    """Ctrl-C arrives after the first rename of generation 2's commit."""

    generation = 0

    def commit(self, cp, best_meta):
        self.generation = cp.generation
        super().commit(cp, best_meta)

    def _renamed(self, name):
        super()._renamed(name)
        if name == "checkpoint.npz" and self.generation == 2:
            os.kill(os.getpid(), signal.SIGINT)


def test_ctrl_c_between_the_renames_waits_until_all_three_are_done(tmp_path):
    out = tmp_path / "run"
    folder = CtrlCFolder(out)
    folder.acquire()
    # Python's own Ctrl-C handler: a shell that starts pytest in the background starts it
    # with SIGINT ignored (POSIX), and Python then installs none (CI failed so)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            evolve_in(folder, 4)
    finally:
        signal.signal(signal.SIGINT, previous)
        os.close(folder._lock_fd)
    # the interrupt landed after the commit: history and best at generation 2, as the
    # checkpoint is, and nothing half-done
    assert len(rows(out)) == 2
    _, meta = genome_io.load(out / "best.npz")
    cp = np.load(out / "checkpoint.npz", allow_pickle=False)
    assert json.loads(str(cp["meta"]))["generation"] == 2
    assert meta.fitness == pytest.approx(json.loads(str(cp["meta"]))["best_fitness"])
    assert not RunFolder(out).leftovers()


def test_a_real_sigkill_then_resume_matches(tmp_path):
    flags = ["--population", "8", "--steps", "600", "--seed", "4", "--workers", "1",
             "--generations", "6"]
    reference, out = tmp_path / "whole", tmp_path / "run"
    trex_cli = [sys.executable, "-m", "trex.cli", "evolve", *flags]
    subprocess.run([*trex_cli, "--out", str(reference)], check=True, capture_output=True,
                   timeout=300)
    proc = subprocess.Popen([*trex_cli, "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        assert wait_until(lambda: (out / "history.csv").exists() and len(rows(out)) >= 2, 120)
    finally:
        proc.kill()  # SIGKILL: no handler runs, whatever the run was writing
        proc.wait(timeout=30)
    r = subprocess.run([sys.executable, "-m", "trex.cli", "evolve", "--out", str(out),
                        "--resume"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert rows(out) == rows(reference)
    a, meta_a = genome_io.load(out / "best.npz")
    b, meta_b = genome_io.load(reference / "best.npz")
    np.testing.assert_array_equal(a, b)
    assert meta_a == meta_b


def test_a_held_folder_is_refused_naming_its_holder(tmp_path):
    out = tmp_path / "run"
    trex.evolve({**SMALL, "generations": 1}, out=out)
    holder = RunFolder(out)
    with holder.held():
        holder.mark_held()
        before = {f.name: f.read_bytes() for f in out.iterdir()}
        r = subprocess.run([sys.executable, "-m", "trex.cli", "evolve", "--out", str(out),
                            "--resume", "--generations", "2"], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 2 and f"held by pid {os.getpid()}" in r.stderr, r.stderr
        assert r.stderr.count("\n") == 1
        assert {f.name: f.read_bytes() for f in out.iterdir()} == before


def test_a_foreign_checkpoint_is_refused_before_anything_is_written(tmp_path):
    out = tmp_path / "run"
    trex.evolve({**SMALL, "population": 12, "generations": 2}, out=out)
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    with pytest.raises(TrexError, match="different run"):
        trex.evolve({**SMALL, "population": 8, "generations": 3}, out=out, resume=True)
    # A checkpoint whose best genome has 3 genes, under a config that matches.
    with np.load(out / "checkpoint.npz", allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    data["best_genome"] = np.zeros(3)
    with open(out / "checkpoint.npz", "wb") as f:
        np.savez(f, **data)
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    with pytest.raises(TrexError, match="best_genome must be 81"):
        trex.evolve(None, out=out, resume=True)
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before


# -- after the review ------------------------------------------------------------------
def test_hold_never_survives_a_safe_stop(tmp_path):
    chain, cal = rig_chain(tmp_path, "overload=60@3")
    with VirtualBus(chain) as vbus:
        report = trex.deploy(vbus.path, TAIL, cal, duration_s=4, hold=True)
    assert report.exit_code == 3 and "overload" in report.outcome
    assert report.final_torque == "off"
    assert all(s.get("torque_enable") == 0 for s in chain.servos)


def test_a_stop_event_is_interrupted_and_a_stop_before_torque_energises_nothing(tmp_path):
    chain, cal = rig_chain(tmp_path, chain_type=RecordingChain)
    stop = threading.Event()
    stop.set()
    with VirtualBus(chain) as vbus:
        report = trex.deploy(vbus.path, TAIL, cal, duration_s=5, stop=stop)
        assert report.outcome == "interrupted" and report.ticks == 0
        assert (TORQUE_ENABLE, 1) not in [(a, v) for _, a, v in chain.writes]
        stop = threading.Event()  # set from inside the loop at step 30: no timer races
        report = trex.deploy(vbus.path, TAIL, cal, duration_s=5, stop=stop,
                             loop=CallingLoop(at=30, call=stop.set))
    assert report.outcome == "interrupted" and 30 <= report.ticks < 300
    assert report.final_torque == "off"


def test_a_lost_body_link_is_a_safe_stop(tmp_path):
    with trex.emulate(model="rig", plant="twin") as emu:
        body = emu.body_path
        report = trex.deploy(emu.port, _rig_genome(tmp_path), emu.calibration_path,
                             duration_s=5, body=f"twin:{body}", max_speed=6,
                             loop=CallingLoop(at=30, call=emu.body.close))  # dies mid-run
    assert report.exit_code == 3, report.outcome
    assert "body state" in report.outcome or "lost" in report.outcome
    assert report.final_torque == "off" and report.ticks < 5 * 60


def _rig_genome(tmp_path):
    from tests.conftest import built

    g = tmp_path / "rig.npz"
    genome_io.save(g, np.zeros(genome_io.N_GENES),
                   genome_io.GenomeMeta("rig", list(built("rig").joint_names),
                                        extra={"scale": 0.05}))
    return g


def test_resume_of_a_missing_folder_creates_nothing(tmp_path):
    out = tmp_path / "not" / "there"
    with pytest.raises(TrexError, match="no such run folder"):
        trex.evolve(None, out=out, resume=True)
    assert not (tmp_path / "not").exists()


def test_an_extended_run_reruns_from_its_config(tmp_path):
    out = tmp_path / "run"
    trex.evolve({**SMALL, "generations": 2}, out=out)
    extended = trex.evolve({**SMALL, "generations": 3}, out=out, resume=True)
    again = trex.evolve(out / "config.toml", out=tmp_path / "again")
    assert again.generations == 3 and again.best_fitness == extended.best_fitness


def test_nested_leftovers_are_cleaned_on_resume(tmp_path):
    out = tmp_path / "run"
    trex.evolve({**SMALL, "generations": 1}, out=out)
    (out / "..best.npz.abc.npz.def.npz").write_bytes(b"half")
    (out / ".checkpoint.npz.xyz.npz").write_bytes(b"half")
    trex.evolve(None, out=out, resume=True)
    assert not RunFolder(out).leftovers()
