"""A sweep killed with SIGKILL leaves no live worker process: the pool's workers die with it."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.faults.conftest import (
    REPOSITORY,
    WAIT_S,
    alive,
    child_env,
    descendants,
    outliving,
    rigtwin_cmd,
)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_kill_9_of_sweep_leaves_no_worker(tmp_path: Path) -> None:
    cmd = rigtwin_cmd("sweep", "--grid", "eta=0:1.5:40,cmax=4:5:10", "--collisions", "3",
                      "--out", str(tmp_path / "sweep"), "--workers", "2", "--quiet")
    proc = subprocess.Popen(cmd, cwd=REPOSITORY, env=child_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + WAIT_S
        pool: set[int] = set()
        # the forkserver and its two workers: three processes below the command
        while len(pool) < 3 and proc.poll() is None and time.monotonic() < deadline:
            pool = {pid for pid in descendants(proc.pid) if alive(pid)}
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep ended before its workers were seen"
        assert len(pool) >= 3, f"no pool of 2 workers below the sweep: {sorted(pool)}"
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert not outliving(pool), "worker processes outlived the killed sweep"
