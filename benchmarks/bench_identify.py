"""Identification benchmarks on the shipped (emulated) campaign.

- ``identify_seconds``: wall time of ``rigtwin identify`` (default ``--params kr,cir,cie``
  with the default ``--nuisance kc,dc``: five fitted parameters; 2 workers, no fit page) on
  ``data/campaign`` ingested into a temporary dataset. Its goal, ≤ 60 s on 2 cores, is an
  absolute budget, NOT a ratio measured in the same run: ``value`` is the time in seconds
  and ``ratio`` is that same number (``baseline`` null), so the verdict depends on how busy
  this shared machine is.
- ``identify_parallel_speedup``: the same fit with 1 worker ÷ with 2 workers, both in this run
  (goal ≥ 1.7). ``--quick`` fits 4 of the 12 logs and stops after 3 evaluations.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from rigtwin.pipeline.demo import find_campaign
from rigtwin.pipeline.fit.identify import fit
from rigtwin.pipeline.fit.problem import build_problem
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


def _fit_seconds(workers: int, quick: bool) -> float:
    problem = build_problem(_records(quick), holdout=0.2)
    started = time.perf_counter()
    fit(problem, workers=workers, max_nfev=3 if quick else None)
    return time.perf_counter() - started


def identify_seconds(quick: bool) -> dict[str, Any]:
    seconds = _fit_seconds(2, quick)
    _CACHE["two"] = seconds
    return {"value": seconds, "unit": "s (absolute budget, not a same-run ratio)",
            "baseline": None, "ratio": seconds, "goal": "<= 60"}


def identify_parallel_speedup(quick: bool) -> dict[str, Any]:
    one = _fit_seconds(1, quick)
    two = _fit_seconds(2, quick)
    return {"value": one / two, "unit": "x (1 worker ÷ 2 workers)", "baseline": one,
            "ratio": one / two, "goal": ">= 1.7"}


BENCHMARKS = [
    ("identify_seconds", identify_seconds),
    ("identify_parallel_speedup", identify_parallel_speedup),
]
