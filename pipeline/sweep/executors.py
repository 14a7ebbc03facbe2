"""Where chunks are evaluated: in this process, on a local process pool, or on a Dask cluster.

Each back-end takes chunk tasks ``(key, config, candidates)`` and yields ``(key, table)`` as the
chunks finish, in whatever order they finish; the caller writes each table (the driver owns the
store, so cluster workers need no shared file system). ``evaluate_chunk`` is deterministic, so
the rows do not depend on the back-end, the number of workers or the order of completion.

- :class:`InProcess` (``--workers 1``): no pool; simplest to debug and profile.
- :class:`LocalPool` (``--workers N``, default 2): ``concurrent.futures.ProcessPoolExecutor`` with
  the ``forkserver`` start method (safe beside threads such as tqdm's monitor), the evaluation
  modules preloaded into the server so each worker starts warm.
- :class:`DaskCluster` (``--cluster ADDRESS``): a ``dask.distributed.Client`` connected to an
  existing scheduler (``tcp://host:8786``); one task per chunk, named by its content key (so a
  task submitted twice is computed once), retried if its worker is lost. Every worker needs
  rigtwin installed, in the same version as the driver.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Protocol

import pyarrow as pa

from rigtwin.pipeline.errors import PipelineError
from rigtwin.pipeline.sweep.evaluate import SweepConfig, evaluate_chunk
from rigtwin.pipeline.sweep.grid import Candidate

__all__ = ["DaskCluster", "Executor", "InProcess", "LocalPool", "make_executor"]

Task = tuple[str, SweepConfig, Sequence[Candidate]]


class ClusterError(PipelineError):
    """The Dask scheduler cannot be reached, or dask.distributed is not installed."""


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
            raise PipelineError(f"--workers {workers}: need at least 1")
        self.workers = workers
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(
            ["rigtwin.pipeline.sweep.evaluate", "rigtwin.twin.paper", "rigtwin.twin.physical"]
        )
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)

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

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskCluster:
    """Chunks as tasks on an existing Dask distributed cluster at ``address``."""

    name = "dask"

    def __init__(self, address: str, *, timeout_s: float = 10.0) -> None:
        try:
            from distributed import Client
        except ImportError as err:
            raise ClusterError(
                "--cluster needs dask.distributed: pip install 'dask[distributed]' "
                f"(import failed: {err})"
            ) from err
        self.address = address
        try:
            self._client: Any = Client(address, timeout=f"{timeout_s}s")  # type: ignore[no-untyped-call]
        except (OSError, TimeoutError, ValueError) as err:
            raise ClusterError(
                f"--cluster {address!r}: cannot reach a Dask scheduler there ({err}); start one "
                "(`dask scheduler` and `dask worker ADDRESS` on each machine) or fix the address"
            ) from err
        info = self._client.scheduler_info()
        self.workers = sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values())

    def run(self, tasks: Sequence[Task]) -> Iterator[tuple[str, pa.Table]]:
        from distributed import as_completed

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

    def close(self) -> None:
        self._client.close()


def make_executor(*, workers: int = 2, cluster: str | None = None) -> Executor:
    """The back-end ``--workers``/``--cluster`` ask for (``--cluster`` wins)."""
    if cluster:
        return DaskCluster(cluster)
    if workers == 1:
        return InProcess()
    return LocalPool(workers)
