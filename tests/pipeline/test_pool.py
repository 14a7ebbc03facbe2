"""The one process-pool policy: forkserver workers, preloaded modules, an initializer."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from concurrent.futures import Executor
from pathlib import Path

import pytest

from rigtwin.pipeline.pool import START_METHOD, PendingPool, process_pool
from rigtwin.pipeline.testhook import PAUSE_AT_ENV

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


def test_a_pending_pool_lets_the_caller_go_on_and_its_first_task_waits_for_it() -> None:
    """The pool is made in a thread of its own: the caller is not held up (it reaches the
    release below while the pool is still being made), and a task submitted before the pool
    exists runs in its workers once it does."""
    release = threading.Event()

    def start() -> Executor:
        if not release.wait(timeout=10):  # a constructor that waited for start() lands here
            raise RuntimeError("the caller was held up until the pool was made")
        return process_pool(2)

    pending = PendingPool(start)
    try:
        release.set()  # reached only because the constructor did not wait for start()
        pid, values = pending.submit(_report, 5).result(timeout=120)
        assert pid != os.getpid()
        assert values == []
    finally:
        pending.shutdown()


def test_a_pending_pool_that_fails_to_start_raises_its_error_at_the_first_task() -> None:
    def start() -> Executor:
        raise OSError("no processes today")

    pending = PendingPool(start)
    with pytest.raises(OSError, match="no processes today"):
        pending.submit(_report, 1)
    pending.shutdown()  # nothing was made: nothing to shut down, no error


_HOOK_IN_A_WORKER = """
import os
from rigtwin.pipeline.pool import process_pool
from rigtwin.pipeline.testhook import PAUSE_AT_ENV

def armed():
    return os.environ.get(PAUSE_AT_ENV)

if __name__ == "__main__":
    with process_pool(1) as pool:
        print(pool.submit(armed).result(timeout=120), os.environ.get(PAUSE_AT_ENV))
"""


def test_workers_never_stop_at_the_kill_tests_hook(tmp_path: Path) -> None:
    """The hook is for the command's own process: a worker that inherited it would stop at a
    point and leave the command waiting for its task. (A command of its own, armed before its
    pool's server starts, as a kill test's command is.)"""
    script = tmp_path / "hook.py"
    script.write_text(_HOOK_IN_A_WORKER, encoding="utf-8")
    env = {**os.environ, PAUSE_AT_ENV: "before-rename",
           "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    done = subprocess.run([sys.executable, str(script)], env=env, capture_output=True,
                          text=True, timeout=180, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["None", "before-rename"]
