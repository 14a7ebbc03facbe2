"""The one process-pool policy: forkserver workers, preloaded modules, an initializer."""

from __future__ import annotations

import os

from rigtwin.pipeline.pool import START_METHOD, process_pool

_STATE: list[int] = []


def _remember(value: int) -> None:
    _STATE.append(value)


def _report(offset: int) -> tuple[int, list[int]]:
    return os.getpid(), [v + offset for v in _STATE]


def test_workers_run_the_initializer_in_their_own_processes() -> None:
    with process_pool(2, preload=("rigtwin.pipeline.pool",), initializer=_remember,
                      initargs=(40,)) as pool:
        results = list(pool.map(_report, [1, 2, 3, 4]))
    assert {pid for pid, _ in results} - {os.getpid()}  # not this process
    assert os.getpid() not in {pid for pid, _ in results}
    assert [values for _, values in results] == [[41], [42], [43], [44]]
    assert _STATE == []  # the initializer ran in the workers, not here
    assert START_METHOD == "forkserver"
