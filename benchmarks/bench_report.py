"""``report_seconds_per_100_collisions``: the full ``rigtwin report`` per 100 collisions.

Set-up (not timed): the paper's protocol on the PyBullet twin twice, 12 conditions × N strikes
(N = 10, ``--quick`` 5), the second run relabelled ``source = "hardware"`` so the report has the
shape of the shipped campaign's (hardware beside twin: two sources, 12 overlays).

Timed: :func:`rigtwin.pipeline.report.build.make_report` as the command runs it — reading both
datasets, segmentation and metrics, the bootstrap (2000 resamples), every table as CSV and Parquet,
every figure, and ``index.html``. ``value`` = wall seconds ÷ (complete collisions / 100), the best
of the repeats (these machines are shared; the best is the least disturbed).

Honesty about the ratio: the goal is absolute (≤ 10 s per 100 collisions), not a
speed-up, so ``ratio`` is ``value`` itself, in seconds, against the goal ``"<= 10"``; it is a
wall time on a shared machine and moves with its load. ``baseline`` is the same report without
figures and page (tables + bootstrap only), measured in the same run, per 100 collisions, so the
cost of the figures can be read off as ``value − baseline``.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path
from typing import Any

from rigtwin.pipeline.report.build import make_report
from rigtwin.pipeline.simulation.runs import run_protocol
from rigtwin.pipeline.storage.dataset import read_logs, write_log
from rigtwin.pipeline.storage.schema import content_key

GOAL_S_PER_100 = 10.0


def _datasets(root: Path, n_collisions: int) -> list[Path]:
    twin, hardware, staging = root / "twin", root / "hardware", root / "staging"
    run_protocol(model="twin", n_collisions=n_collisions, seed=0, dataset=twin)
    run_protocol(model="twin", n_collisions=n_collisions, seed=1, dataset=staging)
    for record in read_logs(staging):
        meta = dataclasses.replace(record.meta, source="hardware",
                                   key=content_key("bench-hardware", record.meta.key))
        write_log(hardware, meta, record.table)
    return [hardware, twin]


def _timed(datasets: list[Path], out: Path, *, figures: bool) -> tuple[float, int]:
    start = time.perf_counter()
    result = make_report(datasets, out, figures=figures, html=figures)
    seconds = time.perf_counter() - start
    return seconds, int(result.tables.trials["complete"].sum())


def report_seconds_per_100_collisions(quick: bool) -> dict[str, Any]:
    repeats = 1 if quick else 2
    with tempfile.TemporaryDirectory(prefix="bench_report_") as tmp:
        root = Path(tmp)
        datasets = _datasets(root, 5 if quick else 10)
        full, tables = [], []
        n = 0
        for i in range(repeats):
            seconds, n = _timed(datasets, root / f"full{i}", figures=True)
            full.append(seconds)
            seconds, _ = _timed(datasets, root / f"tables{i}", figures=False)
            tables.append(seconds)
    per_100 = 100.0 / max(n, 1)
    value = min(full) * per_100
    return {
        "value": round(value, 3),
        "unit": "s per 100 collisions (all figures + page)",
        "baseline": round(min(tables) * per_100, 3),
        "ratio": round(value, 3),
        "goal": f"<= {GOAL_S_PER_100:g}",
        "collisions": n,
    }


BENCHMARKS = [("report_seconds_per_100_collisions", report_seconds_per_100_collisions)]
