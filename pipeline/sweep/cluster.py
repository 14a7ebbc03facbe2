"""The sweep on a Dask cluster: chunks as tasks of an existing ``dask.distributed`` scheduler.

:class:`DaskCluster` (``--cluster ADDRESS``) is a ``dask.distributed.Client`` connected to an
existing scheduler (``tcp://host:8786``, :func:`rigtwin.pipeline.cluster.connect`); one task
per chunk, named by its content key (so a task submitted twice is computed once), retried if
its worker is lost. Every worker needs rigtwin installed, in the same version as the driver. It
takes the tasks and yields the tables as the other back-ends of
:mod:`rigtwin.pipeline.sweep.executors` do.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import pyarrow as pa
from distributed import as_completed

from rigtwin.pipeline.cluster import connect
from rigtwin.pipeline.sweep.evaluate import evaluate_chunk
from rigtwin.pipeline.sweep.executors import Task

__all__ = ["DaskCluster"]


class DaskCluster:
    """Chunks as tasks on an existing Dask distributed cluster at ``address``."""

    name = "dask"

    def __init__(self, address: str, *, timeout_s: float = 10.0) -> None:
        self.address = address
        connection = connect(address, timeout_s=timeout_s)  # its errors say what to do
        self._client: Any = connection.client
        self.workers = connection.threads

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[str, pa.Table]]:
        futures = {}
        for key, config, candidates in tasks:
            future = self._client.submit(
                evaluate_chunk, config, list(candidates), key=f"rigtwin-sweep-chunk-{key}",
                pure=False, retries=2,
            )
            futures[future.key] = (key, future)
        try:
            batch = [f for _, f in futures.values()]
            for future, table in as_completed(batch, with_results=True):  # type: ignore[no-untyped-call]
                yield futures[future.key][0], table
        finally:
            self._client.cancel([f for _, f in futures.values()])

    @property
    def pool(self) -> Any:
        """The cluster as a ``concurrent.futures`` executor, for work other than chunks (the
        prediction intervals)."""
        return self._client.get_executor(pure=False)

    def close(self) -> None:
        self._client.close()
