"""Identification benchmarks on the shipped (emulated) campaign.

- ``identify_seconds``: wall time of ``rigtwin identify --structure viscous`` (default ``--params
  kr,cir,cie`` with the default ``--nuisance kc,dc``: five fitted parameters on the batched inner
  loop, then the PyBullet confirmation in 2 workers; no fit page) on ``data/campaign`` ingested
  into a temporary dataset. Goal ≤ 30 s on 2 cores.
- ``identify_auto_seconds``: the same with ``--structure auto`` (five candidate structures;
  for each of the two loop structures its 32-point grid profiled by two batched Gauss–Newton
  steps, every grid point in one numpy batch per step; the comparison; only the selected one
  confirmed by PyBullet). Goal ≤ 60 s.

Both goals are absolute budgets, NOT ratios measured in the same run: ``value`` is the time in
seconds and ``ratio`` is that same number (``baseline`` null), so the verdict depends on how busy
this shared machine is. ``--quick`` fits 4 of the 12 logs and stops after 3 evaluations.

- ``identify_long_log_speedup``: ``rigtwin identify --structure viscous`` of ONE emulated log of
  600 collisions (:mod:`long_log`, made once and cached in the system's temporary folder) with
  ``--workers 1`` (the baseline) and ``--workers 2``, each the whole command in its own process;
  ratio = time(1) / time(2), goal ≥ 1.7. Work is split by collision windows, so the one log's
  windows are shared by both workers. Three pairs, paired and interleaved (this shared machine's
  load drifts by a third within minutes): the ratio is the median of the pairs' ratios. The
  machine's own 2-process CPU scaling, measured after each pair, is the ceiling (other work on
  the machine lowers it). ``--quick``: 60 collisions, 3 evaluations, one pair.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_sweep import _cpu_ceiling
from long_log import long_log_dataset

from rigtwin.pipeline.demo import find_campaign
from rigtwin.pipeline.fit.identify import fit_structures
from rigtwin.pipeline.fit.problem import build_problem
from rigtwin.pipeline.fit.structures import parse_structures
from rigtwin.pipeline.ingest.batch import ingest
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest

_CACHE: dict[str, Any] = {}


def _records(quick: bool) -> list[Any]:
    if "records" not in _CACHE:
        tmp = Path(tempfile.mkdtemp(prefix="rigtwin-bench-identify-"))
        ingest(load_manifest(find_campaign()), tmp / "dataset", progress=False)
        _CACHE["records"] = read_logs(tmp / "dataset")
    records = _CACHE["records"]
    return records[:4] if quick else records


def _fit_seconds(structure: str, quick: bool) -> float:
    problem = build_problem(_records(quick), holdout=0.2)
    started = time.perf_counter()
    fit_structures(problem, parse_structures(structure), workers=2,
                   max_nfev=3 if quick else None)
    return time.perf_counter() - started


def identify_seconds(quick: bool) -> dict[str, Any]:
    seconds = _fit_seconds("viscous", quick)
    return {"value": seconds, "unit": "s (absolute budget, not a same-run ratio)",
            "baseline": None, "ratio": seconds, "goal": "<= 30"}


def identify_auto_seconds(quick: bool) -> dict[str, Any]:
    seconds = _fit_seconds("auto", quick)
    return {"value": seconds, "unit": "s (absolute budget, not a same-run ratio)",
            "baseline": None, "ratio": seconds, "goal": "<= 60"}


_LONG_LOG_CACHE = Path(tempfile.gettempdir()) / "rigtwin-bench-identify-long-log"


def _identify_command_seconds(dataset: Path, workers: int, quick: bool) -> float:
    out = Path(tempfile.mkdtemp(prefix="rigtwin-bench-identify-out-"))
    cmd = [sys.executable, "-m", "rigtwin.pipeline.cli", "identify", str(dataset), "--out",
           str(out / "fit"), "--structure", "viscous", "--workers", str(workers), "--quiet"]
    if quick:
        cmd += ["--max-nfev", "3"]
    started = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - started


def identify_long_log_speedup(quick: bool) -> dict[str, Any]:
    dataset = long_log_dataset(_LONG_LOG_CACHE, 60 if quick else 600)
    ones, twos, ratios, ceilings = [], [], [], []
    for _ in range(1 if quick else 3):  # paired and interleaved: the machine's load drifts
        one = _identify_command_seconds(dataset, 1, quick)
        two = _identify_command_seconds(dataset, 2, quick)
        ones.append(one)
        twos.append(two)
        ratios.append(one / two)
        ceilings.append(_cpu_ceiling(5_000_000 if quick else 10_000_000))
    pairs = ", ".join(f"{a:.1f}/{b:.1f}" for a, b in zip(ones, twos, strict=True))
    return {"value": round(statistics.median(twos), 2),
            "unit": f"s with 2 workers (median of {len(ratios)} interleaved pairs, 1 worker/"
                    f"2 workers: {pairs} s; the machine's own 2-process CPU scaling, same run: "
                    f"{min(ceilings):.2f}-{max(ceilings):.2f})",
            "baseline": round(statistics.median(ones), 2),
            "ratio": round(statistics.median(ratios), 3), "goal": ">= 1.7"}


BENCHMARKS = [
    ("identify_seconds", identify_seconds),
    ("identify_auto_seconds", identify_auto_seconds),
    ("identify_long_log_speedup", identify_long_log_speedup),
]
