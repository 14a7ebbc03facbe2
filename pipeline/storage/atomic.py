"""Atomic file output: what every writer of the pipeline uses, so no reader sees a partial file.

A file is written to a hidden temporary name beside its destination, or in a temporary folder
on the same file system (``.<name>.rigtwin-<pid>-<token>.partial``: rigtwin's mark, the writing
process and a random token), flushed to disk, renamed onto the destination (atomic on one file
system) and the folder is flushed too, so the rename survives a power cut. On any failure,
``KeyboardInterrupt`` included, the temporary file is deleted; a process killed outright leaves
at most such a ``.partial`` file, which every reader ignores and :func:`remove_stale_partials`
clears once its writer is gone.

Whether a writer is gone is judged by a lock, not by its pid: the writer holds an exclusive
``flock`` on its temporary file (and on its staging and working folders) for as long as it
writes, and the kernel drops the lock when the process ends, however it ends. Clean-up removes
only what no process holds, so a live writer in another PID namespace (another container on the
same dataset volume), whose pid means nothing here, keeps its files; on NFS the lock of a file is
the server's, so this holds across hosts too (a folder's, where NFS has none, falls back to the
pid rule). Where a file system offers no ``flock``, the pid rule
remains: a file whose pid runs here, and younger than :data:`STALE_AFTER_S`, stays. ``.partial``
files rigtwin did not name are never touched.

A write the system refuses (permission denied, read-only file system, full disk, a folder of the
path that is a file) raises :class:`~rigtwin.pipeline.errors.OutputError` naming the path and
the remedy (:func:`write_failure`), the temporary file deleted.

For tests, :func:`pause_point` marks the protocol's steps (``PAUSE_POINTS``): with the environment
variable ``RIGTWIN_TEST_PAUSE_AT`` naming one, the writing process stops itself (``SIGSTOP``) there,
so a test can kill it at exactly that step rather than after a guessed delay.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import fcntl
import json
import os
import re
import secrets
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextvars import ContextVar
from pathlib import Path
from typing import Any, BinaryIO

from rigtwin.pipeline.errors import OutputError
from rigtwin.pipeline.testhook import pause_point

__all__ = [
    "PARTIAL_SUFFIX",
    "STALE_AFTER_S",
    "atomic_output",
    "atomic_write",
    "fsync_folder",
    "held_by_someone",
    "make_folder",
    "remove_stale_partials",
    "replaced_folder",
    "scratch_dir",
    "scratch_folder",
    "scratch_in",
    "scratch_prefix",
    "write_failure",
    "write_json",
]

PARTIAL_SUFFIX = ".partial"
STALE_AFTER_S = 24 * 3600.0
"""Age (s, by modification time) past which a temporary file counts as abandoned even when a
process of its owner's pid is alive: pids are reused, and no write of rigtwin takes a day."""
_OWN_PARTIAL = re.compile(
    rf"\..+\.rigtwin-(?P<pid>[0-9]+)-[0-9a-f]{{8}}{re.escape(PARTIAL_SUFFIX)}")

# The test hook's points (:mod:`rigtwin.pipeline.testhook`; not part of the API).
PAUSE_POINTS = ("before-temp", "after-temp-write", "before-fsync", "before-rename",
                "after-rename")
FOLDER_PAUSE_POINTS = ("folder-staged", "folder-swapped")
"""The steps of a folder replacement (:func:`replaced_folder`): the new folder written beside the
old one, not yet swapped in; swapped in, the old one not yet deleted."""
"""The steps of an atomic write, in order: nothing made yet; the caller's write returned (the
handle still open, so the temporary file may hold only part of it); the temporary file closed;
fsync'ed; renamed onto the destination (the folder not yet fsync'ed)."""


def fsync_folder(path: Path) -> None:
    """Flush ``path`` (a folder: its entries) to disk."""
    _fsync_path(path)


def _fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


WRITE_ERRNOS = frozenset({errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOSPC, errno.EDQUOT,
                          errno.EFBIG, errno.ENOTDIR, errno.EISDIR, errno.EEXIST, errno.EIO,
                          errno.ENAMETOOLONG, errno.ELOOP, errno.EMLINK})
"""The errors of a write that say something about the destination, not about rigtwin."""

DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})

_REMEDIES = {
    errno.EACCES: "make it writable by this user, or choose another folder",
    errno.EPERM: "make it writable by this user, or choose another folder",
    errno.EROFS: "the file system is mounted read-only: choose a folder on a writable one",
    errno.ENOSPC: "the disk is full: free space on it (or choose a folder on another file "
                  "system) and run again",
    errno.EDQUOT: "the disk quota is exhausted: free space (or choose a folder on another file "
                  "system) and run again",
    errno.EFBIG: "the file exceeds this system's file-size limit (ulimit -f): raise it, or "
                 "choose a folder on another file system, and run again",
    errno.ENOTDIR: "a part of that path is a file, not a folder: choose another path",
    errno.EISDIR: "a folder is in the way of a file of that name: move it, or choose another path",
    errno.EEXIST: "a file is in the way of a folder of that name: move it, or choose another path",
    errno.ENAMETOOLONG: "choose a shorter path",
}

_ERRNO_IN_TEXT = re.compile(r"errno (\d+)|\[Errno (\d+)\]")


def error_number(err: OSError) -> int | None:
    """``err``'s errno, also when a library put it only in the message (pyarrow's ``IOError``)."""
    if err.errno is not None:
        return int(err.errno)
    found = _ERRNO_IN_TEXT.search(str(err))
    return None if found is None else int(found[1] or found[2])


def is_write_failure(err: BaseException) -> bool:
    """Whether ``err`` is an OS error that says the destination refused a write."""
    return isinstance(err, OSError) and error_number(err) in WRITE_ERRNOS


def write_failure(path: Path, err: OSError) -> OutputError:
    """The error to raise when writing ``path`` failed with ``err``: the path the system named
    (else ``path``), what it said, and the remedy."""
    number = error_number(err)
    where = err.filename if isinstance(err.filename, str) and err.filename else str(path)
    what = err.strerror or (os.strerror(number) if number is not None else str(err))
    remedy = _REMEDIES.get(number or -1, "check that folder and run again")
    if Path(where).name.endswith(PARTIAL_SUFFIX):  # rigtwin's temporary name: say the real one
        where = str(path)
    message = f"{where}: cannot write ({what}); {remedy}"
    if number in DISK_FULL_ERRNOS or number == errno.EIO:
        message += "; nothing was replaced: what was there before is kept"
    return OutputError(message)


def make_folder(path: Path) -> Path:
    """``path`` as a folder, made with its parents if missing; a refusal is an
    :class:`OutputError` naming it (:func:`write_failure`)."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError as err:  # a file of that name
        raise OutputError(f"{path}: is a file, not a folder; move it, or choose another path"
                          ) from err
    except OSError as err:
        raise write_failure(path, err) from err
    return path


def _open_for_lock(path: Path) -> int:
    """``path`` opened for its lock: read-write where it can be (NFS emulates ``flock`` by a
    write lock, which needs a descriptor open for writing), else read-only (a folder)."""
    flags = getattr(os, "O_CLOEXEC", 0)
    try:
        return os.open(path, os.O_RDWR | flags)
    except OSError:
        return os.open(path, os.O_RDONLY | flags)


def _hold(path: Path) -> int | None:
    """An open descriptor of ``path`` holding an exclusive ``flock`` on it (module docstring),
    or ``None`` where the file system has no such lock."""
    try:
        fd = _open_for_lock(path)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def _release(fd: int | None) -> None:
    if fd is not None:
        with contextlib.suppress(OSError):
            os.close(fd)  # closing the last descriptor drops the lock


def held_by_someone(path: Path) -> bool | None:
    """Whether some process (of any PID namespace or, on NFS, host) holds ``path``'s lock:
    ``True``, ``False``, or ``None`` where it cannot be told (no such file, no ``flock``)."""
    try:
        fd = _open_for_lock(path)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return None
    else:
        return False
    finally:
        os.close(fd)


def partial_name(name: str) -> str:
    """The temporary file name of a write of ``name`` by this process (module docstring)."""
    return f".{name}.rigtwin-{os.getpid()}-{secrets.token_hex(4)}{PARTIAL_SUFFIX}"


@contextlib.contextmanager
def atomic_output(path: Path, *, temp_dir: Path | None = None) -> Iterator[Path]:
    """Yield a temporary path to write to; on success it becomes ``path``.

    The temporary file is beside ``path``, or in ``temp_dir`` (which must be on the same file
    system, so the rename stays atomic). The caller writes it by any means (``savefig``,
    ``to_parquet``, …); it is then fsync'ed, renamed onto ``path`` and the folder fsync'ed. On
    failure it is deleted.
    """
    path = Path(path)
    folder = path.parent
    pause_point("before-temp")
    make_folder(folder)
    where = folder if temp_dir is None else make_folder(Path(temp_dir))
    if path.is_dir():
        raise OutputError(f"{path}: is a folder; a file of that name is to be written there: "
                          "move the folder, or choose another path")
    tmp = where / partial_name(path.name)
    lock: int | None = None
    try:
        try:
            # made and locked before the caller writes: the lock says "live writer" to any
            # clean-up, whatever its PID namespace (module docstring)
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
            lock = _hold(tmp)
        except OSError as err:
            raise write_failure(path, err) from err
        try:
            yield tmp
            pause_point("before-fsync")
            _fsync_path(tmp)
            pause_point("before-rename")
            os.replace(tmp, path)
        except OSError as err:
            if is_write_failure(err):
                raise write_failure(path, err) from err
            raise
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        _release(lock)
        raise
    _release(lock)
    pause_point("after-rename")
    try:
        _fsync_path(folder)
    except OSError as err:
        raise write_failure(folder, err) from err


def atomic_write(path: Path, write: Callable[[BinaryIO], object], *,
                 temp_dir: Path | None = None) -> None:
    """Atomically write ``path`` with ``write(handle)`` on a binary file handle (the temporary
    file in ``temp_dir`` if given, see :func:`atomic_output`)."""
    with atomic_output(path, temp_dir=temp_dir) as tmp, open(tmp, "wb") as handle:
        write(handle)
        pause_point("after-temp-write")


def write_json(path: Path, document: Any, *, sort_keys: bool = False,
               default: Callable[[Any], Any] | None = None) -> Path:
    """Atomically write ``document`` as JSON to ``path`` (indented by 2, a final newline; NaN as
    ``NaN``; ``default`` turns what JSON cannot hold into what it can); return ``path``."""
    text = json.dumps(document, indent=2, sort_keys=sort_keys, default=default) + "\n"
    atomic_write(Path(path), lambda handle: handle.write(text.encode("utf-8")))
    return Path(path)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def is_stale_partial(path: Path, *, now_s: float | None = None) -> bool:
    """Whether ``path`` is a temporary file of rigtwin whose writer is gone.

    True only for rigtwin's own name pattern (module docstring) that no process holds locked
    and whose pid is not running here or which is older than :data:`STALE_AFTER_S` (the pid
    rule alone where the file system has no ``flock``); never for a file a live writer holds,
    whatever its PID namespace, nor for a ``.partial`` file some other program wrote.
    """
    match = _OWN_PARTIAL.fullmatch(path.name)
    if match is None:
        return False
    return _abandoned(path, int(match["pid"]), now_s=now_s)


def _abandoned(path: Path, pid: int, *, now_s: float | None = None) -> bool:
    """Whether the writer of ``path`` (named ``pid`` in its name) is gone: no one holds its lock,
    and its pid is not running here or the file is older than :data:`STALE_AFTER_S`. A writer
    that has made its file but not yet locked it runs here under that pid, so the pid rule
    covers that instant."""
    if held_by_someone(path):
        return False
    try:
        age_s = (time.time() if now_s is None else now_s) - path.stat().st_mtime
    except FileNotFoundError:
        return False
    return age_s > STALE_AFTER_S or (pid != os.getpid() and not _pid_alive(pid))


def remove_stale_partials(folder: Path, *, recursive: bool = True) -> int:
    """Delete the temporary files killed rigtwin writers left in ``folder`` (and below it when
    ``recursive``); return how many. See :func:`is_stale_partial` for what is left alone."""
    folder = Path(folder)
    pattern = f".*{PARTIAL_SUFFIX}"
    candidates = folder.rglob(pattern) if recursive else folder.glob(pattern)
    count = 0
    for path in candidates:
        if not is_stale_partial(path):
            continue
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
            count += 1
    return count


_AT_FDCWD = -100
_RENAME_EXCHANGE = 2
_STAGING_SUFFIX = ".staging"
_OWN_STAGING = re.compile(
    rf"\..+\.rigtwin-(?P<pid>[0-9]+)-[0-9a-f]{{8}}(?:{re.escape(_STAGING_SUFFIX)}|\.old)")


def _exchange(a: Path, b: Path) -> bool:
    """Swap the names ``a`` and ``b`` atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False
    where the system or the file system cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):  # a C library older than glibc 2.28
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_uint]
    done = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    return bool(done == 0)


def _remove_stale_stagings(parent: Path, name: str) -> None:
    for path in parent.glob(f".{glob_escape(name)}.rigtwin-*"):
        match = _OWN_STAGING.fullmatch(path.name)
        if match is None or not path.is_dir():
            continue
        if _abandoned(path, int(match["pid"])):
            shutil.rmtree(path, ignore_errors=True)


def glob_escape(text: str) -> str:
    """``text`` with the pattern characters of :meth:`pathlib.Path.glob` made literal."""
    return re.sub(r"([*?\[])", r"[\1]", text)


@contextlib.contextmanager
def replaced_folder(out: Path) -> Iterator[Path]:
    """Yield a new, empty folder beside ``out`` to write; on success it replaces ``out`` whole.

    The new folder (``.<name>.rigtwin-<pid>-<token>.staging``) is fsync'ed and swapped with the
    old one in one step (``renameat2(RENAME_EXCHANGE)`` on Linux; elsewhere the old one is renamed
    aside first, so for an instant there is no ``out``, never a mixed one), then the old one is
    deleted. A reader, or a process killed at any point, sees the old folder or the new one,
    never half of each. On failure the new folder is deleted and ``out`` is untouched; what a
    killed run left beside ``out`` is deleted by the next run.
    """
    out = Path(os.path.abspath(out))
    parent = out.parent
    make_folder(parent)
    _remove_stale_stagings(parent, out.name)
    token = f".{out.name}.rigtwin-{os.getpid()}-{secrets.token_hex(4)}"
    stage = parent / f"{token}{_STAGING_SUFFIX}"
    try:
        stage.mkdir()
    except OSError as err:
        raise write_failure(out, err) from err
    lock = _hold(stage)  # the staging folder is live while this process holds it
    try:
        try:
            yield stage
            _fsync_path(stage)
            pause_point("folder-staged")
            if not out.exists():
                os.rename(stage, out)
                old = None
            elif _exchange(stage, out):
                old = stage
            else:
                old = parent / f"{token}.old"
                os.rename(out, old)
                os.rename(stage, out)
        except OSError as err:
            if is_write_failure(err):
                raise write_failure(out, err) from err
            raise
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        _release(lock)
        raise
    _release(lock)
    _fsync_path(parent)
    pause_point("folder-swapped")
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


_SCRATCH: ContextVar[Path | None] = ContextVar("rigtwin_scratch", default=None)
_OWN_SCRATCH = re.compile(r"rigtwin-(?P<pid>[0-9]+)-.+")


@contextlib.contextmanager
def scratch_in(folder: Path) -> Iterator[Path]:
    """Within this block, temporary working copies (:func:`scratch_dir`) go to ``folder``."""
    token = _SCRATCH.set(Path(folder))
    try:
        yield Path(folder)
    finally:
        _SCRATCH.reset(token)


def scratch_dir() -> Path | None:
    """Where temporary working copies go (a ``dir=`` for :mod:`tempfile`): the folder of the
    enclosing :func:`scratch_in`, or ``None`` for the system's temporary folder."""
    return _SCRATCH.get()


def scratch_prefix(what: str) -> str:
    """The name prefix of a temporary working folder: rigtwin's mark and this process's pid,
    so :func:`remove_stale_scratch` knows whose it is."""
    return f"rigtwin-{os.getpid()}-{what}-"


@contextlib.contextmanager
def scratch_folder(what: str) -> Iterator[Path]:
    """A temporary working folder (in :func:`scratch_dir`), held locked while in use (module
    docstring) and deleted afterwards."""
    with tempfile.TemporaryDirectory(prefix=scratch_prefix(what), dir=scratch_dir()) as tmp:
        lock = _hold(Path(tmp))
        try:
            yield Path(tmp)
        finally:
            _release(lock)


def remove_stale_scratch(folder: Path) -> int:
    """Delete the temporary working folders of gone rigtwin processes directly in ``folder``;
    return how many. Others' folders and folders a live process holds stay."""
    count = 0
    for path in Path(folder).iterdir():
        match = _OWN_SCRATCH.fullmatch(path.name)
        if match is None or not path.is_dir():
            continue
        if _abandoned(path, int(match["pid"])):
            shutil.rmtree(path, ignore_errors=True)
            count += 1
    return count
