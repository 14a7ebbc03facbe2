"""Atomic file output: what every writer of the pipeline uses, so no reader sees a partial file.

A file is written to a hidden temporary name beside its destination
(``.<name>.<random>.partial``), flushed to disk, renamed onto the destination (atomic on one file
system) and the folder is flushed too, so the rename survives a power cut. On any failure,
``KeyboardInterrupt`` included, the temporary file is deleted; a process killed outright leaves
at most a ``.partial`` file, which :func:`remove_stale_partials` clears and every reader ignores.

For tests, :func:`pause_point` marks the protocol's steps (``PAUSE_POINTS``): with the environment
variable ``RIGTWIN_TEST_PAUSE_AT`` naming one, the writing process stops itself (``SIGSTOP``) there,
so a test can kill it at exactly that step rather than after a guessed delay.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import signal
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, BinaryIO

__all__ = [
    "PARTIAL_SUFFIX",
    "atomic_output",
    "atomic_write",
    "remove_stale_partials",
    "write_json",
]

PARTIAL_SUFFIX = ".partial"

# The test hook (not part of the API, hence not in __all__).
PAUSE_AT_ENV = "RIGTWIN_TEST_PAUSE_AT"
PAUSE_POINTS = ("before-temp", "after-temp-write", "before-fsync", "before-rename",
                "after-rename")
"""The steps of an atomic write, in order: nothing made yet; the caller's write returned (the
handle still open, so the temporary file may hold only part of it); the temporary file closed;
fsync'ed; renamed onto the destination (the folder not yet fsync'ed)."""


def pause_point(point: str) -> None:
    """Test hook: stop this process with ``SIGSTOP`` if ``RIGTWIN_TEST_PAUSE_AT`` is ``point``.

    Read at every call (one dictionary look-up), so a test process can arm it between writes.
    """
    if os.environ.get(PAUSE_AT_ENV) == point:
        os.kill(os.getpid(), signal.SIGSTOP)


def _fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` to write to; on success it becomes ``path``.

    The caller writes the temporary file by any means (``savefig``, ``to_parquet``, …); it is
    then fsync'ed, renamed onto ``path`` and the folder fsync'ed. On failure it is deleted.
    """
    path = Path(path)
    folder = path.parent
    pause_point("before-temp")
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / f".{path.name}.{secrets.token_hex(4)}{PARTIAL_SUFFIX}"
    try:
        yield tmp
        pause_point("before-fsync")
        _fsync_path(tmp)
        pause_point("before-rename")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    pause_point("after-rename")
    _fsync_path(folder)


def atomic_write(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Atomically write ``path`` with ``write(handle)`` on a binary file handle."""
    with atomic_output(path) as tmp, open(tmp, "wb") as handle:
        write(handle)
        pause_point("after-temp-write")


def write_json(path: Path, document: Any, *, sort_keys: bool = False,
               default: Callable[[Any], Any] | None = None) -> Path:
    """Atomically write ``document`` as JSON to ``path`` (indented by 2, a final newline; NaN as
    ``NaN``; ``default`` turns what JSON cannot hold into what it can); return ``path``."""
    text = json.dumps(document, indent=2, sort_keys=sort_keys, default=default) + "\n"
    atomic_write(Path(path), lambda handle: handle.write(text.encode("utf-8")))
    return Path(path)


def remove_stale_partials(folder: Path) -> int:
    """Delete the temporary files killed writers left below ``folder``; return how many."""
    count = 0
    for path in Path(folder).rglob(f".*{PARTIAL_SUFFIX}"):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
            count += 1
    return count
