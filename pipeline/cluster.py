"""The one connection to a Dask cluster of every command with ``--cluster ADDRESS``.

:func:`connect` makes a ``dask.distributed.Client`` of an existing scheduler (``tcp://host:8786``)
and counts the threads of its workers; a scheduler that cannot be reached, or a missing
``dask.distributed``, is a :class:`~rigtwin.pipeline.errors.ClusterError` saying what to do.
``dask.distributed`` is imported only here and only when asked for: it takes over a second to
import, and no command needs it without ``--cluster``. :func:`dask_executor` is the client as a
``concurrent.futures`` executor, for work that is a list of independent tasks
(``rigtwin identify --cluster``); ``rigtwin sweep`` and ``rigtwin calibrate`` submit their
chunks on the client itself (``rigtwin.pipeline.sweep.cluster``). Every worker needs rigtwin
installed, in the same version as the command.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from concurrent.futures import Executor
from typing import Any

from rigtwin.pipeline.errors import ClusterError

__all__ = ["Connection", "connect", "dask_executor"]


class Connection:
    """A client of the Dask scheduler at ``address`` and the threads its workers have."""

    def __init__(self, client: Any, address: str) -> None:
        self.client = client
        self.address = address
        info = client.scheduler_info()
        self.threads = sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values())

    def close(self) -> None:
        self.client.close()


def connect(address: str, *, timeout_s: float = 10.0) -> Connection:
    """Connect to the scheduler at ``address`` (module docstring)."""
    try:
        # deferred: dask.distributed takes over a second to import (module docstring)
        from distributed import Client
    except ImportError as err:
        raise ClusterError("--cluster needs dask.distributed: pip install 'dask[distributed]' "
                           f"(import failed: {err})") from err
    try:
        client = Client(address, timeout=f"{timeout_s}s")  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError) as err:
        raise ClusterError(
            f"--cluster {address!r}: cannot reach a Dask scheduler there ({err}); start one "
            "(`dask scheduler` and `dask worker ADDRESS` on each machine) or fix the address"
        ) from err
    return Connection(client, address)


@contextlib.contextmanager
def dask_executor(address: str) -> Iterator[tuple[Executor, int]]:
    """``(executor, threads)``: the cluster at ``address`` as a ``concurrent.futures`` executor
    (each task computed afresh, never taken from another run's results) and how many tasks it
    runs at once; the connection is closed after the block."""
    connection = connect(address)
    if connection.threads < 1:
        connection.close()
        raise ClusterError(f"--cluster {address!r}: the scheduler has no worker; start one "
                           f"(`dask worker {address}`) and run again")
    try:
        yield connection.client.get_executor(pure=False), connection.threads
    finally:
        connection.close()
