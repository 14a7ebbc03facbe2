"""Shared helpers of the fault suite: real processes, stopped at named steps, then killed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rigtwin.pipeline.testhook import PAUSE_AT_ENV

REPOSITORY = Path(__file__).resolve().parents[2]
WAIT_S = 60.0
"""An upper bound for the events the fault tests poll for, never a measured duration."""


def rigtwin_cmd(*args: str) -> list[str]:
    """The command line of ``rigtwin ARGS`` run from this checkout."""
    return [sys.executable, "-m", "rigtwin.pipeline.cli", *args]


def child_env(**extra: str) -> dict[str, str]:
    """This process's environment with the repository importable, the test hook unarmed, and
    ``extra`` on top."""
    env = {k: v for k, v in os.environ.items() if k != PAUSE_AT_ENV}
    return {**env, "PYTHONPATH": str(REPOSITORY), **extra}


def kill_at(cmd: list[str], point: str) -> None:
    """Run ``cmd`` with the test hook armed at ``point``; wait until it stops itself there (an
    event, not a delay), then SIGKILL it."""
    proc = subprocess.Popen(cmd, cwd=REPOSITORY, env=child_env(**{PAUSE_AT_ENV: point}),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _, status = os.waitpid(proc.pid, os.WUNTRACED)
    if not os.WIFSTOPPED(status):
        out, err = proc.communicate()
        pytest.fail(f"{cmd[3:]} ended (status {status}) without stopping at {point!r}:\n"
                    f"{out.decode()}{err.decode()}")
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, counts as gone)."""
    try:
        os.kill(pid, 0)
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (ProcessLookupError, FileNotFoundError):
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def process_stats() -> dict[int, list[str]]:
    """Per running process, the fields of its /proc stat after the command name (state,
    parent, process group, session, ...)."""
    stats: dict[int, list[str]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stats[int(entry.name)] = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (FileNotFoundError, ProcessLookupError):
            continue
    return stats


def session_members(sid: int) -> set[int]:
    """The live (not zombie) processes of session ``sid``."""
    return {pid for pid, fields in process_stats().items()
            if int(fields[3]) == sid and fields[0] != "Z"}


def descendants(root: int) -> set[int]:
    """Every process below ``root`` (from /proc's parent links)."""
    parents = {pid: int(fields[1]) for pid, fields in process_stats().items()}
    found: set[int] = set()
    frontier = {root}
    while frontier:
        frontier = {pid for pid, ppid in parents.items() if ppid in frontier} - found
        found |= frontier
    return found


def outliving(pids: set[int]) -> list[int]:
    """Those of ``pids`` still running once all have had :data:`WAIT_S` to end (polled, so
    this returns as soon as they are gone); they are killed, to leave the machine clean
    whatever the verdict."""
    deadline = time.monotonic() + WAIT_S
    while any(alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    orphans = sorted(pid for pid in pids if alive(pid))
    for pid in orphans:
        os.kill(pid, signal.SIGKILL)
    return orphans
