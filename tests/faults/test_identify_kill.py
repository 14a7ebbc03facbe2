"""``rigtwin identify`` killed with SIGKILL, while its workers hold shards or while it writes its
outputs, leaves no live worker and no visible partial output, and the next run succeeds."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from rigtwin.pipeline.fit.evaluator import TASKS_SUBMITTED
from rigtwin.pipeline.testhook import PAUSE_AT_ENV
from tests.faults.conftest import (
    REPOSITORY,
    alive,
    child_env,
    descendants,
    outliving,
    rigtwin_cmd,
    session_members,
)
from tests.pipeline.emulated_logs import emulate_dataset

OUTPUTS = ("identification.json", "identified.toml", "index.html")


def _identify(dataset: Path, out: Path) -> list[str]:
    return rigtwin_cmd("identify", str(dataset), "--out", str(out), "--structure", "viscous",
                       "--params", "kr", "--nuisance", "none", "--max-nfev", "2",
                       "--workers", "2", "--quiet")


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize("point", [TASKS_SUBMITTED, "before-rename"])
def test_kill_9_of_identify_leaves_no_worker_and_no_partial_output(
        tmp_path: Path, point: str) -> None:
    dataset = tmp_path / "dataset"
    emulate_dataset(dataset, conditions=(("hyperbolic", 1.0, None),), n_collisions=4, seed=2)
    out = tmp_path / "fit"
    proc = subprocess.Popen(_identify(dataset, out), cwd=REPOSITORY,
                            env=child_env(**{PAUSE_AT_ENV: point}), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    _, status = os.waitpid(proc.pid, os.WUNTRACED)  # stopped at the point: an event
    if not os.WIFSTOPPED(status):
        stdout, stderr = proc.communicate()
        pytest.fail(f"identify ended (status {status}) without stopping at {point!r}:\n"
                    f"{stdout.decode()}{stderr.decode()}")
    below = {pid for pid in descendants(proc.pid) if alive(pid)}
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL
    if point == TASKS_SUBMITTED:  # the forkserver and two workers holding their shards
        assert len(below) >= 3, f"no pool of 2 workers below identify: {sorted(below)}"

    assert not outliving(below), f"processes outlived identify killed at {point!r}"

    visible = sorted(p.relative_to(out).as_posix() for p in out.rglob("*")
                     if not p.name.startswith(".")) if out.exists() else []
    assert not any(name in visible for name in OUTPUTS), visible
    if point == "before-rename":  # in the hidden staging folder beside ``out``, left there
        assert [p.name for p in tmp_path.glob(".fit.rigtwin-*.staging/.*.partial")]

    done = subprocess.run(_identify(dataset, out), cwd=REPOSITORY, env=child_env(),
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert all((out / name).is_file() for name in OUTPUTS)
    assert json.loads((out / "identification.json").read_text())["parameters"]["kr_nm_per_rad"]
    assert not [p for p in out.rglob(".*") if p.name.endswith(".partial")]
    assert not list(tmp_path.glob(".fit.rigtwin-*"))  # the killed run's staging folder is gone


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_a_dataset_identify_cannot_read_ends_the_pool_it_started_while_reading(
        tmp_path: Path) -> None:
    """The local pool starts while the dataset is read: when the read fails (exit 2, the error
    naming the folder), the pool's processes end with the command, none left behind."""
    bad = tmp_path / "not-a-dataset"
    bad.mkdir()
    proc = subprocess.Popen(_identify(bad, tmp_path / "fit"), cwd=REPOSITORY, env=child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 2, stderr
    assert "rigtwin: error:" in stderr
    assert str(bad) in stderr
    assert not (tmp_path / "fit").exists()
    left = session_members(proc.pid)
    for _ in range(50):  # the forkserver sees its pipe close and exits on its own
        if not left:
            break
        time.sleep(0.1)
        left = session_members(proc.pid)
    assert not left, f"processes of the failed identify still running: {sorted(left)}"
