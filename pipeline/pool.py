"""The one process-pool policy of every command that runs in parallel (``--workers N``).

:func:`process_pool` makes the pool: ``workers`` processes started by ``forkserver`` (a fresh
interpreter forked from a small server, never from the command's own process: forking a process
that runs threads, such as a progress bar's monitor, can deadlock), the ``preload`` modules
imported once in the server so each worker starts warm, and ``initializer(*initargs)`` run in
each worker. A command with ``--workers 1`` runs in its own process and makes no pool.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

__all__ = ["START_METHOD", "process_pool"]

START_METHOD = "forkserver"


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
    return ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=initializer,
                               initargs=initargs)
