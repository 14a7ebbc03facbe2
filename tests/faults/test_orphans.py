"""A sweep killed with SIGKILL leaves no live worker process: the pool's workers die with it."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.faults.conftest import REPOSITORY, child_env, rigtwin_cmd

WAIT_S = 60.0  # an upper bound for the events polled below, never a measured duration


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, counts as gone)."""
    try:
        os.kill(pid, 0)
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (ProcessLookupError, FileNotFoundError):
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _descendants(root: int) -> set[int]:
    """Every process below ``root`` (from /proc's parent links)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (FileNotFoundError, ProcessLookupError):
            continue
        parents[int(entry.name)] = int(fields[1])
    found: set[int] = set()
    frontier = {root}
    while frontier:
        frontier = {pid for pid, ppid in parents.items() if ppid in frontier} - found
        found |= frontier
    return found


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
            pool = {pid for pid in _descendants(proc.pid) if _alive(pid)}
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep ended before its workers were seen"
        assert len(pool) >= 3, f"no pool of 2 workers below the sweep: {sorted(pool)}"
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + WAIT_S
    while any(_alive(pid) for pid in pool) and time.monotonic() < deadline:
        time.sleep(0.05)
    orphans = sorted(pid for pid in pool if _alive(pid))
    for pid in orphans:  # leave the machine clean whatever the verdict
        os.kill(pid, signal.SIGKILL)
    assert not orphans, f"worker processes {orphans} outlived the killed sweep"
