"""The one process-pool policy of every command that runs in parallel (``--workers N``).

:func:`process_pool` makes the pool: ``workers`` processes started by ``forkserver`` (a fresh
interpreter forked from a small server, never from the command's own process: forking a process
that runs threads, such as a progress bar's monitor, can deadlock), the ``preload`` modules
imported once in the server so each worker starts warm, and ``initializer(*initargs)`` run in
each worker. A command with ``--workers 1`` runs in its own process and makes no pool.

Workers never outlive the command: each one first arranges to die with its parent (on Linux
``prctl(PR_SET_PDEATHSIG, SIGKILL)``, so the kernel kills it when the parent dies, ``kill -9``
included; elsewhere a daemon thread that polls ``os.getppid()`` and exits once the parent is
gone), so a killed sweep or identify leaves no orphaned worker holding memory.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

__all__ = ["START_METHOD", "die_with_parent", "process_pool"]

START_METHOD = "forkserver"
_PR_SET_PDEATHSIG = 1
_WATCHDOG_PERIOD_S = 0.5


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(_WATCHDOG_PERIOD_S)
    os._exit(1)  # the parent is gone: no clean-up can matter to anyone now


def die_with_parent() -> None:
    """Make this process end when its parent dies (module docstring).

    A worker's parent is the forkserver, which itself exits when the command dies (it reads the
    end of its pipe from the command), so the worker follows the command.
    """
    parent_pid = os.getppid()
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
            # the parent may have died before prctl took effect
            if os.getppid() != parent_pid:
                os._exit(1)
            return
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True,
                     name="rigtwin-parent-watchdog").start()


def _start_worker(initializer: Callable[..., object] | None, initargs: tuple[Any, ...]) -> None:
    die_with_parent()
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
                               initargs=(initializer, initargs))
