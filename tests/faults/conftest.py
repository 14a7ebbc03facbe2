"""Shared helpers of the fault suite: real processes, stopped at named steps, then killed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from rigtwin.pipeline.storage.atomic import PAUSE_AT_ENV

REPOSITORY = Path(__file__).resolve().parents[2]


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
