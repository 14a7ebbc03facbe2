"""Two ingests into one dataset at once, of overlapping logs under two campaign names: each log
lands exactly once, and clean-up never touches another run's live files or foreign files."""

from __future__ import annotations

import os
import subprocess
import time
from collections import Counter
from pathlib import Path

import pytest

from rigtwin.pipeline.emulation.logwriters import recording_from_signals, write_rosbag2
from rigtwin.pipeline.storage import atomic
from rigtwin.pipeline.storage.dataset import (
    TEMP_DIR_NAME,
    read_logs,
    remove_stale_partials,
)
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical
from rigtwin.twin.variation import StrikeVariation
from tests.faults.conftest import REPOSITORY, child_env, rigtwin_cmd

N_LOGS = 5


def _manifest(folder: Path, name: str, logs: range) -> Path:
    entries = "".join(f'[[log]]\npath = "logs/b{i}"\nprofile = "hyperbolic"\neta = 1.0\n\n'
                      for i in logs)
    path = folder / f"{name}.toml"
    path.write_text(f'[campaign]\nname = "{name}"\n\n{entries}')
    return path


@pytest.mark.slow
def test_two_concurrent_ingests_leave_each_log_once(tmp_path: Path) -> None:
    rig = RigParams()
    for i in range(N_LOGS):
        signals = simulate_physical(rig, Hyperbolic(eta=1.0),
                                    duration_s=rig.trajectory.duration_for(2),
                                    variation=StrikeVariation(seed=20 + i))
        write_rosbag2(tmp_path / "logs" / f"b{i}", recording_from_signals(signals, t0_s=1000.0))
    # two campaign names over overlapping logs: the content keys overlap in b1..b3
    first = _manifest(tmp_path, "alpha", range(4))
    second = _manifest(tmp_path, "beta", range(1, N_LOGS))
    dataset = tmp_path / "ds"
    foreign = dataset / "notes" / ".draft.partial"  # a .partial file rigtwin did not write
    foreign.parent.mkdir(parents=True)
    foreign.write_text("someone else's")
    procs = [subprocess.Popen(rigtwin_cmd("ingest", str(m), "--dataset", str(dataset),
                                          "--no-progress"),
                              cwd=REPOSITORY, env=child_env(), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
             for m in (first, second)]
    outcomes = [p.communicate() for p in procs]
    for proc, (_, err) in zip(procs, outcomes, strict=True):
        assert proc.returncode == 0, err
    keys = Counter(r.meta.key for r in read_logs(dataset))
    assert len(keys) == N_LOGS, keys
    assert set(keys.values()) == {1}, f"a log was written twice: {keys}"
    assert foreign.read_text() == "someone else's"
    assert not list((dataset / TEMP_DIR_NAME).iterdir())


def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


def test_clean_up_removes_only_dead_writers_files(tmp_path: Path) -> None:
    temp = tmp_path / TEMP_DIR_NAME
    temp.mkdir()
    dead = temp / f".a.parquet.rigtwin-{_dead_pid()}-0123abcd.partial"
    live = temp / f".b.parquet.rigtwin-{os.getppid()}-0123abcd.partial"  # our parent: alive
    old_live = temp / f".c.parquet.rigtwin-{os.getppid()}-4567abcd.partial"
    foreign = temp / ".d.parquet.partial"
    for path in (dead, live, old_live, foreign):
        path.write_bytes(b"x")
    ancient_s = time.time() - atomic.STALE_AFTER_S - 60
    os.utime(old_live, (ancient_s, ancient_s))
    assert remove_stale_partials(tmp_path) == 2
    assert sorted(p.name for p in temp.iterdir()) == sorted([live.name, foreign.name])
