"""Where chunks are evaluated: in this process, on a local process pool, or on a Dask cluster.

Each back-end takes chunk tasks ``(key, config, candidates)`` and yields ``(key, table)`` as the
chunks finish, in whatever order they finish; the caller writes each table (the driver owns the
store, so cluster workers need no shared file system). ``evaluate_chunk`` is deterministic, so
the rows do not depend on the back-end, the number of workers or the order of completion.

- :class:`InProcess` (``--workers 1``): no pool; simplest to debug and profile.
- :class:`LocalPool` (``--workers N``, default 2): the commands' one process pool
  (:func:`rigtwin.pipeline.pool.process_pool`), the evaluation modules preloaded so each worker
  starts warm.
- :class:`~rigtwin.pipeline.sweep.cluster.DaskCluster` (``--cluster ADDRESS``): chunks as tasks
  on a Dask cluster (its own module: ``dask.distributed`` takes over a second to import).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Protocol

import pyarrow as pa

from rigtwin.pipeline.errors import SweepError
from rigtwin.pipeline.pool import process_pool
from rigtwin.pipeline.sweep.evaluate import SweepConfig, evaluate_chunk
from rigtwin.pipeline.sweep.grid import Candidate

__all__ = ["Executor", "InProcess", "LocalPool", "Task", "make_executor"]

Task = tuple[str, SweepConfig, Sequence[Candidate]]


class Executor(Protocol):
    """A place to evaluate chunks (module docstring)."""

    name: str
    workers: int

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[str, pa.Table]]:
        """Evaluate every task; yield ``(key, rows)`` as each finishes."""
        ...

    def close(self) -> None: ...


class InProcess:
    """Evaluate chunks one after another in this process."""

    name = "in-process"
    workers = 1
    pool = None
    """No pool of futures: other work (the prediction intervals) runs here too."""

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[str, pa.Table]]:
        for key, config, candidates in tasks:
            yield key, evaluate_chunk(config, candidates)

    def close(self) -> None:
        return None


class LocalPool:
    """A local process pool of ``workers`` processes (``forkserver`` start method)."""

    name = "local pool"

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise SweepError(f"--workers {workers}: need at least 1")
        self.workers = workers
        self._pool = process_pool(workers, preload=(
            "rigtwin.pipeline.sweep.evaluate", "rigtwin.twin.paper", "rigtwin.twin.physical"))

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[str, pa.Table]]:
        pending: dict[Future[pa.Table], str] = {}
        todo = list(tasks)
        # Keep only a few chunks queued per worker, so an interrupted run has little in flight.
        limit = 2 * self.workers
        try:
            while todo or pending:
                while todo and len(pending) < limit:
                    key, config, candidates = todo.pop(0)
                    pending[self._pool.submit(evaluate_chunk, config, candidates)] = key
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in sorted(done, key=lambda f: pending[f]):
                    key = pending.pop(future)
                    yield key, future.result()
        finally:
            for future in pending:
                future.cancel()

    @property
    def pool(self) -> ProcessPoolExecutor:
        """The pool itself, for work other than chunks (the prediction intervals)."""
        return self._pool

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def make_executor(*, workers: int = 2) -> Executor:
    """The local back-end ``--workers`` asks for (1: in this process)."""
    if workers == 1:
        return InProcess()
    return LocalPool(workers)
