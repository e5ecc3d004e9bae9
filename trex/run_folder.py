"""The run folder: a lock, the configuration, the checkpoint and the files derived from it.

    config.toml      what the run is (trex.run_config.RunConfig)
    checkpoint.npz   the run's whole state after its last complete generation: the
                     optimiser, history, counters, best genome — the commit point
    history.csv      one row per generation   } derived from the checkpoint: prepared
    best.npz         the best genome so far   } with it, renamed right after it, and
                                                re-derived from it on every resume
    fitness.png      the plot (at the end)

A generation is committed by preparing all three files as temporary files, then renaming
the checkpoint first and the two derived files after it, so a kill at any instant leaves
either the old generation or the new one in the checkpoint; a resume deletes temporary
leftovers and rewrites the derived files from the checkpoint before it goes on. The
folder is locked (flock on the folder itself) while a run holds it; `.lock` says who.
A checkpoint is checked field by field against the configuration before anything is
written.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import io
import json
import math
import os
import signal
import socket
import tempfile
import threading
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller import genome as genome_io
from controller.atomic import write_text_atomic
from controller.errors import ConfigError, FileFormatError

CONFIG, CHECKPOINT, HISTORY, BEST, PLOT, LOCK = (
    "config.toml", "checkpoint.npz", "history.csv", "best.npz", "fitness.png", ".lock")
HISTORY_COLUMNS = ("generation", "best", "mean", "std", "best_so_far", "evaluations",
                   "physics_steps", "wall_s")
OWN_FILES = (CONFIG, CHECKPOINT, HISTORY, BEST, PLOT)


@dataclass
class Checkpoint:
    """A run's state after its last complete generation."""

    history: list[dict[str, Any]]
    evaluations: int
    physics_steps: int
    wall_s: float
    best_fitness: float
    best_genome: np.ndarray
    optimizer: dict[str, np.ndarray]  # the optimiser's own state arrays

    @property
    def generation(self) -> int:
        return len(self.history)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Ctrl-C and SIGTERM wait until the block is done, then are delivered: an interrupt
    between the renames would leave checkpoint.npz at one generation and history.csv and
    best.npz at the one before. (A signal mask would not do: Python runs its handlers in
    the main thread whichever thread the kernel picks, so the handlers are swapped
    instead.) Handlers can only be set in the main thread; elsewhere nothing is held, nor
    is a signal whose handler was installed from C (it could not be put back). If the
    first held signal's handler raises, the others are not delivered; a generation split
    by a harder kill is repaired on resume all the same."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    held = [s for s in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(s) is not None]
    before = {s: signal.signal(s, lambda signum, _frame: pending.append(signum))
              for s in held}
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)
        for signum in pending:
            signal.raise_signal(signum)


class RunFolder:
    """One run's folder on disk (see the module docstring for its files)."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        self._lock_fd: int | None = None

    def file(self, name: str) -> Path:
        return self.path / name

    # -- the lock -------------------------------------------------------------------
    def acquire(self, create: bool = True) -> None:
        """Lock the folder (creating it if `create`); refuse if another run holds it."""
        if self.path.exists() and not self.path.is_dir():
            raise ConfigError(f"out {self.path}: is a file, not a run folder; choose a "
                              f"folder name")
        if not create and not self.path.is_dir():
            raise FileFormatError(f"out {self.path}: no such run folder to resume")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDONLY)
        except OSError as e:
            raise ConfigError(f"out {self.path}: cannot create or open the folder "
                              f"({e.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            who = "another run"
            with contextlib.suppress(OSError):
                who = self.file(LOCK).read_text().strip() or who
            raise ConfigError(f"out {self.path}: held by {who}; wait for it to end or "
                              f"choose another folder") from None
        self._lock_fd = fd

    def mark_held(self) -> None:
        """Say in `.lock` who holds the folder (for the refusal a second run gets)."""
        write_text_atomic(self.file(LOCK), f"pid {os.getpid()} on {socket.gethostname()}\n")

    def release(self) -> None:
        if self._lock_fd is None:
            return
        with contextlib.suppress(OSError):
            self.file(LOCK).unlink()
        os.close(self._lock_fd)  # closing drops the flock
        self._lock_fd = None

    @contextlib.contextmanager
    def held(self, create: bool = True) -> Iterator[RunFolder]:
        self.acquire(create)
        try:
            yield self
        finally:
            self.release()

    # -- contents -------------------------------------------------------------------
    def leftovers(self) -> list[Path]:
        """Temporary files a killed run left behind (controller.atomic's `.NAME.*`)."""
        return [p for name in (*OWN_FILES, LOCK) for p in self.path.glob(f".*{name}.*")]

    def clean(self) -> None:
        for p in self.leftovers():
            with contextlib.suppress(OSError):
                p.unlink()

    def holds_files(self) -> bool:
        ignored = {LOCK, *(p.name for p in self.leftovers())}
        return any(p.name not in ignored for p in self.path.iterdir())

    def read_config(self) -> dict[str, Any]:
        from trex.run_config import load_config

        return load_config(self.file(CONFIG))

    def write_config(self, settings: dict[str, Any]) -> None:
        import tomli_w

        write_text_atomic(self.file(CONFIG), tomli_w.dumps(settings))

    # -- the checkpoint -------------------------------------------------------------
    def read_checkpoint(self, population: int, optimizer: str) -> Checkpoint | None:
        """The checkpoint, every field checked; None when the run has none yet."""
        path = self.file(CHECKPOINT)
        if not path.exists():
            return None
        where = str(path)

        def bad(why: str) -> FileFormatError:
            return FileFormatError(f"{where}: {why}; it was not used. Restore it, or start "
                                   f"afresh in another folder")

        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
            meta = json.loads(str(data.pop("meta")))
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile,
                json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
            raise bad(f"corrupt or truncated checkpoint ({type(e).__name__})") from None
        if not isinstance(meta, dict):
            raise bad("meta is not an object")
        for key, kind in (("history", list), ("evaluations", int), ("physics_steps", int),
                          ("wall_s", float), ("best_fitness", float)):
            value = meta.get(key)
            ok = isinstance(value, kind) if kind is not float else (
                isinstance(value, int | float) and not isinstance(value, bool))
            if not ok or isinstance(value, bool):
                raise bad(f"meta.{key} is missing or not a {kind.__name__}")
        history = meta["history"]
        for i, row in enumerate(history):
            if not isinstance(row, dict) or set(row) != set(HISTORY_COLUMNS) or \
                    row.get("generation") != i + 1:
                raise bad(f"meta.history[{i}] is not generation {i + 1}'s row")
        if not math.isfinite(meta["best_fitness"]) and history:
            raise bad("meta.best_fitness is not finite")
        best = data.get("best_genome")
        if best is None or best.shape != (genome_io.N_GENES,) or \
                not np.issubdtype(best.dtype, np.floating) or not np.all(np.isfinite(best)) \
                or np.any(np.abs(best) > genome_io.GENE_BOUND):
            raise bad(f"best_genome must be {genome_io.N_GENES} finite genes within "
                      f"±{genome_io.GENE_BOUND:g}")
        state = {k[4:]: v for k, v in data.items() if k.startswith("opt_")}
        _check_optimizer_state(state, optimizer, population, len(history), bad)
        return Checkpoint(history, meta["evaluations"], meta["physics_steps"],
                          float(meta["wall_s"]), float(meta["best_fitness"]),
                          np.asarray(best, dtype=float), state)

    def commit(self, cp: Checkpoint, best_meta: genome_io.GenomeMeta) -> None:
        """Write one generation: all three files prepared, then renamed checkpoint first."""
        meta = {"history": cp.history, "evaluations": cp.evaluations,
                "physics_steps": cp.physics_steps, "wall_s": cp.wall_s,
                "best_fitness": cp.best_fitness, "generation": cp.generation}
        arrays: dict[str, Any] = {"meta": np.array(json.dumps(meta)),
                                  "best_genome": cp.best_genome,
                                  **{f"opt_{k}": v for k, v in cp.optimizer.items()}}
        prepared: list[tuple[str, Path]] = []
        try:
            check = self._temp(CHECKPOINT)
            prepared.append((CHECKPOINT, check))
            with open(check, "wb") as f:
                np.savez(f, **arrays)
            hist = self._temp(HISTORY)
            prepared.append((HISTORY, hist))
            hist.write_text(history_csv(cp.history))
            best = self._temp(BEST)
            prepared.append((BEST, best))
            with open(best, "wb") as f:
                genome_io.write(f, cp.best_genome, best_meta)
            with _signals_held():
                for name, tmp in list(prepared):
                    os.replace(tmp, self.file(name))
                    prepared.remove((name, tmp))
                    self._renamed(name)
        except OSError as e:
            raise FileFormatError(f"{self.path}: cannot write the run's files "
                                  f"({e.strerror})") from None
        finally:
            for _, tmp in prepared:
                with contextlib.suppress(OSError):
                    tmp.unlink()

    def _temp(self, name: str) -> Path:
        # The name pattern of controller.atomic's temporaries, so `clean()` finds both.
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=Path(name).suffix,
                                   dir=self.path)
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a result file is not secret
        return Path(tmp)

    def _renamed(self, name: str) -> None:
        """Called after each of commit()'s renames (a seam for kill-at-any-instant tests)."""

    def derive(self, cp: Checkpoint, best_meta: genome_io.GenomeMeta) -> None:
        """Rewrite history.csv and best.npz from the checkpoint (after a kill)."""
        write_text_atomic(self.file(HISTORY), history_csv(cp.history))
        genome_io.save(self.file(BEST), cp.best_genome, best_meta)


def history_csv(history: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=HISTORY_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(history)
    return buf.getvalue()


def _check_optimizer_state(state: dict[str, np.ndarray], optimizer: str, population: int,
                           generations: int, bad: Any) -> None:
    if optimizer == "rex":
        pop, fit = state.get("population"), state.get("fitness")
        if pop is None or pop.shape != (population, genome_io.N_GENES):
            raise bad(f"the optimiser's population is not {population} × "
                      f"{genome_io.N_GENES} genes (shape "
                      f"{None if pop is None else pop.shape})")
        if fit is None or fit.shape != (population,):
            raise bad(f"the optimiser's fitness is not {population} values")
        if not np.all(np.isfinite(pop)):
            raise bad("the optimiser's population holds non-finite genes")
        for key in ("generation", "rng", "config"):
            if key not in state:
                raise bad(f"the optimiser's {key} is missing")
        try:
            bred = int(state["generation"])  # breedings: one fewer than evaluated generations
        except (TypeError, ValueError, OverflowError):
            raise bad("the optimiser's generation is not a whole number") from None
        if bred != max(generations - 1, 0):
            raise bad(f"the optimiser has bred {bred} generations, the history holds "
                      f"{generations}")
    elif optimizer == "cmaes":
        hist = state.get("history")
        if hist is None or hist.ndim != 2 or hist.shape != (generations, population):
            raise bad(f"the CMA-ES history is not {generations} generations × {population}")
