"""Crash safety: ingest killed with SIGKILL at random points leaves a readable dataset, no
partial file visible, and a re-run completes with the same content as an uninterrupted run."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from rigtwin.pipeline.emulation.logwriters import (
    Recording,
    write_csv_trio,
    write_mcap,
    write_ros1,
    write_rosbag2,
)
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.twin.params import RigParams

pytestmark = pytest.mark.slow


def _cmd(manifest: Path, dataset: Path) -> list[str]:
    return [sys.executable, "-m", "rigtwin.pipeline.cli", "ingest", str(manifest), "--dataset",
            str(dataset), "--no-progress"]


def _content(dataset: Path) -> dict[str, object]:
    return {r.meta.key: (r.meta.log, r.table.drop_columns([]).to_pydict())
            for r in read_logs(dataset)}


def test_kill_9_at_random_points(tmp_path: Path, campaign: Callable[..., Path],
                                 recording: Recording) -> None:
    logs = tmp_path / "logs"
    paths = []
    for i in range(3):
        write_ros1(logs / f"r{i}.bag", recording)
        write_rosbag2(logs / f"s{i}", recording)
        write_mcap(logs / f"m{i}.mcap", recording)
        paths += [f"logs/r{i}.bag", f"logs/s{i}", f"logs/m{i}.mcap"]
    write_csv_trio(logs / "trio", recording, RigParams())
    paths.append("logs/trio")
    manifest = campaign(paths)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[3])}

    reference = tmp_path / "reference"
    subprocess.run(_cmd(manifest, reference), check=True, env=env, capture_output=True)
    expected = _content(reference)
    assert len(expected) == len(paths)

    dataset = tmp_path / "ds"
    rng = random.Random(7)
    for _ in range(4):
        proc = subprocess.Popen(_cmd(manifest, dataset), env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.8, 4.0))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        if dataset.exists():
            records = read_logs(dataset)  # readable, every visible file complete
            for r in records:
                assert r.meta.key in expected
    done = subprocess.run(_cmd(manifest, dataset), env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert not [p for p in dataset.rglob("*") if p.name.endswith(".partial")]
    assert _content(dataset) == expected
