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
"""

from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from typing import Any, ParamSpec, TypeVar

from rigtwin.pipeline.testhook import PAUSE_AT_ENV

__all__ = ["START_METHOD", "PendingPool", "die_with", "process_pool"]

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


def process_pool(
    workers: int,
    *,
    preload: Sequence[str] = (),
    initializer: Callable[..., object] | None = None,
    initargs: tuple[Any, ...] = (),
) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes (module docstring); the caller shuts it down."""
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
