"""Write files atomically: a temp file beside the target, then one rename.

A crash or Ctrl-C mid-write leaves the old file (or none), never half a file.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from controller.errors import TrexError


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str | None = None) -> Iterator[Path]:
    """Yield a temp path to write; on success it replaces `path` in one rename.

    `suffix` keeps the extension for writers that infer the format from it
    (matplotlib, numpy's savez which appends ``.npz``).
    """
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        what = "is a file, not a folder" if directory.exists() else "does not exist"
        raise TrexError(f"cannot write {target}: {directory} {what}")
    try:
        fd, tmp = tempfile.mkstemp(
            prefix=f".{target.name}.", suffix=suffix or target.suffix, dir=directory
        )
    except OSError as e:
        raise TrexError(f"cannot write {target}: {e.strerror}; choose a writable path") from None
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; a result file is not secret
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    except OSError as e:
        raise TrexError(f"cannot write {target}: {e.strerror}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def check_writable(path: str | os.PathLike[str], parameter: str = "path",
                   suffixes: tuple[str, ...] | None = None) -> None:
    """Refuse, before any work, a path that cannot be written (or has the wrong extension).

    Tries what `atomic_path` will do: create and remove a temp file in the folder.
    """
    target = Path(path)
    if not str(path) or target.name in ("", ".", ".."):
        raise TrexError(f"{parameter} {str(path)!r}: give a file name")
    if suffixes is not None and target.suffix.lower() not in suffixes:
        raise TrexError(f"{parameter} {str(path)!r}: the file name must end in "
                        f"{' or '.join(suffixes)}")
    if target.is_dir():
        raise TrexError(f"{parameter} {target}: is a folder; give a file name")
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        what = "is a file, not a folder" if directory.exists() else "does not exist"
        raise TrexError(f"{parameter} {target}: {directory} {what}")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=directory)
    except OSError as e:
        raise TrexError(f"{parameter} {target}: cannot write there ({e.strerror})") from None
    os.close(fd)
    os.unlink(tmp)
