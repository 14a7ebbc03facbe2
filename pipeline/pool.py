"""The one process-pool policy of every command that runs in parallel (``--workers N``).

:func:`process_pool` makes the pool: ``workers`` processes started by ``forkserver`` (a fresh
interpreter forked from a small server, never from the command's own process: forking a process
that runs threads, such as a progress bar's monitor, can deadlock), the ``preload`` modules
imported once in the server so each worker starts warm, and ``initializer(*initargs)`` run in
each worker. A command with ``--workers 1`` runs in its own process and makes no pool.

Workers never outlive the command, ``kill -9`` of it included: each worker starts a daemon
thread that waits for the command's process to end (a Linux ``pidfd``, readable once it has
ended; elsewhere polling) and then exits at once. Watching the parent would not do: a worker's
parent is the forkserver, which stays alive as long as any worker holds its pipe. On Linux a
worker is also given ``prctl(PR_SET_PDEATHSIG, SIGKILL)``, so it dies with the forkserver too.
Once the workers are gone the forkserver and the resource tracker see their pipes close and exit.

A killed command leaves the forkserver's folder (``pymp-*`` in the temporary folder, holding its
listening socket) behind: :func:`remove_dead_pool_folders`, run before each pool is made,
removes those of this user whose sockets no process listens on any more (the kernel's table of
bound sockets, ``/proc/net/unix``), and nothing else: a live forkserver's folder, a folder with
anything but sockets in it, and other users' folders stay.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing
import os
import select
import shutil
import signal
import stat
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

from rigtwin.pipeline.testhook import PAUSE_AT_ENV

__all__ = ["START_METHOD", "PendingPool", "die_with", "process_pool", "remove_dead_pool_folders"]

START_METHOD = "forkserver"
_PR_SET_PDEATHSIG = 1
_POLL_PERIOD_S = 0.5


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _watch(command_pid: int) -> None:
    try:
        fd = os.pidfd_open(command_pid)
    except (AttributeError, OSError):  # not Linux >= 5.3, or the command is already gone
        while _running(command_pid):
            time.sleep(_POLL_PERIOD_S)
    else:
        select.select([fd], [], [])  # readable once the process has ended
    os._exit(1)  # the command is gone: no result of this worker can reach anyone


def die_with(command_pid: int) -> None:
    """Make this worker end when the process ``command_pid`` ends (module docstring)."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    threading.Thread(target=_watch, args=(command_pid,), daemon=True,
                     name="rigtwin-command-watchdog").start()


def _start_worker(command_pid: int, initializer: Callable[..., object] | None,
                  initargs: tuple[Any, ...]) -> None:
    die_with(command_pid)
    # the kill tests' hook stops the command at a point of its own; a worker stopped there
    # would leave the command waiting for its task instead
    os.environ.pop(PAUSE_AT_ENV, None)
    if initializer is not None:
        initializer(*initargs)


def _bound_sockets() -> set[str] | None:
    """The paths of the Unix sockets bound on this host (its network namespace), or ``None``
    where the kernel does not say (no ``/proc/net/unix``)."""
    try:
        lines = Path("/proc/net/unix").read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return None
    return {fields[7] for fields in (line.split() for line in lines[1:]) if len(fields) > 7}


def remove_dead_pool_folders(folder: Path | None = None) -> int:
    """Delete the ``pymp-*`` folders of killed pools in ``folder`` (default: the temporary
    folder) that belong to this user and hold only sockets no process has bound (module
    docstring); return how many."""
    bound = _bound_sockets()
    if bound is None:
        return 0
    where = Path(folder if folder is not None else tempfile.gettempdir())
    count = 0
    try:
        candidates = list(where.glob("pymp-*"))
    except OSError:
        return 0
    for path in candidates:
        try:
            info = path.lstat()
            if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid():
                continue
            entries = list(path.iterdir())
            if not entries or not all(stat.S_ISSOCK(e.lstat().st_mode) for e in entries):
                continue
        except OSError:
            continue
        if any(str(e) in bound for e in entries):
            continue  # a live forkserver (or anyone) listens there
        shutil.rmtree(path, ignore_errors=True)
        count += 1
    return count


def process_pool(
    workers: int,
    *,
    preload: Sequence[str] = (),
    initializer: Callable[..., object] | None = None,
    initargs: tuple[Any, ...] = (),
) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes (module docstring); the caller shuts it down."""
    remove_dead_pool_folders()
    context = multiprocessing.get_context(START_METHOD)
    if preload:
        context.set_forkserver_preload(list(preload))
    return ProcessPoolExecutor(max_workers=workers, mp_context=context,
                               initializer=_start_worker,
                               initargs=(os.getpid(), initializer, initargs))


_P = ParamSpec("_P")
_T = TypeVar("_T")


class PendingPool(Executor):
    """A pool being made in the background by ``start`` (a worker process takes a second or two
    to start and import): the caller goes on at once, and its first task waits for the pool.

    ``start`` runs in a thread of its own; if it fails, the first task raises its error.
    :meth:`shutdown` waits for ``start`` to end and shuts the pool down (nothing to do if it
    failed)."""

    def __init__(self, start: Callable[[], Executor]) -> None:
        self._ready: Future[Executor] = Future()
        threading.Thread(target=self._start, args=(start,), daemon=True,
                         name="rigtwin-pool-start").start()

    def _start(self, start: Callable[[], Executor]) -> None:
        try:
            self._ready.set_result(start())
        except BaseException as err:  # handed to whoever waits for the pool
            self._ready.set_exception(err)

    def pool(self) -> Executor:
        """The pool, once made (``start``'s error if it failed)."""
        return self._ready.result()

    def submit(self, fn: Callable[_P, _T], /, *args: _P.args, **kwargs: _P.kwargs
               ) -> Future[_T]:
        return self.pool().submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        try:
            pool = self._ready.result()
        except BaseException:  # it was never made: nothing to shut down
            return
        pool.shutdown(wait=wait, cancel_futures=cancel_futures)
