"""Prediction benchmark on the shipped (emulated) campaign.

- ``predict_seconds``: wall time of ``rigtwin predict`` (the Python call, ``--workers 2``) of the
  shipped campaign's 12 conditions, 20 strikes each, 20 drawn twins (4 800 strikes in the
  batched strike integrator, then measured and summarised), on the twin ``rigtwin identify
  --structure viscous`` identified from ``data/campaign`` (made first, not timed). Goal ≤ 60 s on
  2 cores. An absolute budget, NOT a ratio measured in the same run: ``value`` is the time in
  seconds and ``ratio`` that same number, so the verdict depends on how busy this shared machine
  is. ``--quick``: 5 strikes per condition.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from rigtwin.pipeline.demo import find_campaign
from rigtwin.pipeline.fit.identify import identify
from rigtwin.pipeline.ingest.batch import ingest
from rigtwin.pipeline.predict.run import predict
from rigtwin.pipeline.storage.manifest import load_manifest


def predict_seconds(quick: bool) -> dict[str, Any]:
    tmp = Path(tempfile.mkdtemp(prefix="rigtwin-bench-predict-"))
    manifest = find_campaign()
    ingest(load_manifest(manifest), tmp / "dataset", progress=False)
    identify(tmp / "dataset", tmp / "fit", structure="viscous", page=False)
    started = time.perf_counter()
    predict(tmp / "fit", manifest, collisions=5 if quick else 20, workers=2)
    seconds = time.perf_counter() - started
    return {"value": seconds, "unit": "s (absolute budget, not a same-run ratio)",
            "baseline": None, "ratio": seconds, "goal": "<= 60"}


BENCHMARKS = [("predict_seconds", predict_seconds)]
