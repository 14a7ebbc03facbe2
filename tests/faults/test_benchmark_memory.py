"""The ingest memory benchmark measures the ingest process alone: the kernel's peak of a child
counts what it held before ``exec``, which for a child of the benchmark is the benchmark's own
memory (an hour's bag just written); the benchmark's launcher keeps that out."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from tests.faults.conftest import REPOSITORY

MB = 1 << 20
HELD_MB = 400


def _bench_ingest() -> object:
    path = REPOSITORY / "benchmarks" / "bench_ingest.py"
    spec = importlib.util.spec_from_file_location("bench_ingest_under_test", path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_peak_of_a_child_leaves_out_the_parents_memory(tmp_path: Path) -> None:
    bench = _bench_ingest()
    held = bytearray(HELD_MB * MB)  # the benchmark's own memory, touched page by page
    for i in range(0, len(held), 4096):
        held[i] = 1
    small = bench.peak_rss_mb([sys.executable, "-c", "pass"])  # type: ignore[attr-defined]
    grown = bench.peak_rss_mb([sys.executable, "-c",  # type: ignore[attr-defined]
                               f"b = bytearray({HELD_MB // 2} * {MB}); b[::4096] = "
                               f"b'1' * len(b[::4096])"])
    del held
    assert small < HELD_MB / 4, f"{small:.0f} MB: the parent's {HELD_MB} MB were counted"
    assert grown > HELD_MB / 2 * 0.9, f"{grown:.0f} MB: the child's own memory was not counted"
