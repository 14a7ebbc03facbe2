"""``rigtwin predict``: the conditions of a manifest (or the designs of a grid) predicted on the
identified twin, with 95 % prediction intervals for what N new strikes will measure.

The identified twin is read from a ``rigtwin identify`` folder: ``identified.toml``'s ``[rig]`` (the
campaign's parameters with the identified ones put in) and ``identification.json``'s
``"parameter_covariance"``, ``"variation"`` and ``"discrepancy"`` (the twin's structural misfit on
the conditions it was fitted to, which corrects every prediction and widens its interval; a folder
without it, from an older rigtwin identify, predicts with the twin's own uncertainty only). The
manifest gives the conditions (``profile``, η, the constant damping of each ``[[log]]``), the test's
settings that are not the rig's own (the trajectory, ``c0``, ``cmax``), the segmentation thresholds
and the nominal ``kr``, ``cir`` that docs/metrics.md's RMS power takes (as the hardware logs'
metrics do). ``--grid`` predicts a sweep's designs instead (``rigtwin sweep``'s grammar): each
design's hyperbolic profile and its two constants derived by the Table I procedure from each drawn
twin's own hyperbolic strikes. How one prediction is made: :mod:`rigtwin.pipeline.fit.prediction`.

``OUT/predictions.csv`` has one row per condition and statistic; ``OUT/index.html`` shows them
beside what the identified dataset measured where it holds the condition.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from rigtwin.pipeline.errors import PredictError
from rigtwin.pipeline.fit.holdout import measured
from rigtwin.pipeline.fit.identified import load_twin
from rigtwin.pipeline.fit.prediction import (
    DEFAULT_DRAWS,
    STATISTICS,
    Condition,
    Prediction,
    predict_conditions,
)
from rigtwin.pipeline.predict.page import write_page
from rigtwin.pipeline.progress import progress_bar
from rigtwin.pipeline.storage.atomic import atomic_output, write_json
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest
from rigtwin.pipeline.storage.outputs import check_output, owned_output
from rigtwin.pipeline.sweep.grid import parse_grid
from rigtwin.pipeline.sweep.identified import design_conditions
from rigtwin.twin.params import RigParams

__all__ = ["COLUMNS", "PredictOutcome", "load_twin", "predict"]

COLUMNS = ("profile", "eta", "damping_nms_per_rad", "statistic", "predicted", "pi95_low",
           "pi95_high")
"""The columns of ``predictions.csv``, in order."""


@dataclass(frozen=True, kw_only=True, eq=False)
class PredictOutcome:
    """What ``rigtwin predict`` made: the predictions (``rows``: :data:`COLUMNS`, plus
    ``measured`` and ``n_measured`` where the dataset has the condition), the files."""

    rows: pd.DataFrame
    prediction: Prediction
    out: Path | None
    csv: Path | None
    index_html: Path | None
    seconds: float
    dataset: str | None


def _grid_conditions(spec_text: str, base: RigParams) -> list[Condition]:
    return design_conditions(parse_grid(spec_text, base=base).candidates())


def _measured_rows(dataset: Path | None) -> dict[tuple[str, float, float | None],
                                                  dict[str, Any]]:
    if dataset is None or not Path(dataset).is_dir():
        return {}
    hardware = [r for r in read_logs(Path(dataset)) if r.meta.source == "hardware"]
    return measured(hardware) if hardware else {}


def _match(found: dict[tuple[str, float, float | None], dict[str, Any]],
           cond: Condition) -> dict[str, Any] | None:
    if cond.overrides:
        return None
    for (profile, eta, damping), values in found.items():
        if profile != cond.profile or not math.isclose(eta, cond.eta, abs_tol=1e-9):
            continue
        if cond.damping_nms_per_rad is None or damping is None:
            if cond.damping_nms_per_rad is None and damping is None:
                return values
            continue
        if math.isclose(damping, cond.damping_nms_per_rad, abs_tol=1e-9):
            return values
    return None


def predict(
    identified: Path,
    campaign: Path,
    *,
    collisions: int = 20,
    out: Path | None = None,
    grid: str | None = None,
    draws: int = DEFAULT_DRAWS,
    seed: int = 0,
    workers: int = 2,
    executor: Executor | None = None,
    dataset: Path | None = None,
    progress: bool = False,
) -> PredictOutcome:
    """Predict the conditions of ``campaign`` (or the designs of ``grid``) on the twin
    identified in ``identified`` for ``collisions`` new strikes each (module docstring); write
    ``predictions.csv`` and ``index.html`` to ``out`` when given. The work runs in ``executor``
    (``workers`` tasks at once), else in a local pool of ``workers`` processes (1: here)."""
    started = time.perf_counter()
    if collisions < 2:
        raise PredictError(f"--collisions {collisions}: a prediction needs at least 2 strikes "
                           "per condition (a spread)")
    if workers < 1:
        raise PredictError(f"--workers {workers}: must be >= 1")
    manifest = load_manifest(Path(campaign), require_paths=False)
    twin, doc = load_twin(Path(identified), manifest.rig, manifest.thresholds)
    if grid is not None:
        conditions = _grid_conditions(grid, twin.params)
    else:
        conditions = [Condition(profile=p, eta=e, damping_nms_per_rad=d)
                      for p, e, d in manifest.conditions()]
    if not conditions:
        raise PredictError(f"{campaign}: no [[log]] condition to predict; list the conditions "
                           "as [[log]] entries (profile, eta, damping_nms_per_rad) or give --grid")
    source = dataset if dataset is not None else (Path(doc["dataset"]) if doc.get("dataset")
                                                  else None)
    from rigtwin.pipeline.pool import process_pool

    inputs = [Path(identified), Path(campaign), *([source] if source is not None else [])]
    if out is not None:  # a folder not ours is refused before the work, not after it
        check_output(Path(out), "predict", inputs=inputs)
    pool = process_pool(workers) if executor is None and workers > 1 else None
    total = len(conditions) * draws
    try:
        with progress_bar(desc="predict: conditions x draws", unit="series", total=total,
                          show=progress) as bar:
            prediction = predict_conditions(
                twin, conditions, n_strikes=collisions, draws=draws, seed=seed,
                executor=executor or pool, workers=workers, tick=bar.update,
                derive_constants=grid is not None)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    rows = prediction.rows.copy()
    found = _measured_rows(source)
    values, counts = [], []
    for i in range(len(rows)):
        row = rows.iloc[i]
        cond = prediction.conditions[i // len(STATISTICS)]
        got = _match(found, cond)
        values.append(math.nan if got is None else got[str(row["statistic"])])
        counts.append(0 if got is None else got["n"])
    rows["measured"] = values
    rows["n_measured"] = counts
    csv = page = None
    seconds = time.perf_counter() - started
    if out is not None:
        out = Path(out)
        # written into a new folder that replaces ``out`` whole (rigtwin.pipeline.storage.outputs)
        with owned_output(out, "predict", inputs=inputs, checked=True) as stage:
            with atomic_output(stage / "predictions.csv") as tmp:
                rows.loc[:, list(COLUMNS)].to_csv(tmp, index=False)
            write_page(stage, rows, prediction, identified=Path(identified),
                       campaign=Path(campaign), dataset=source, grid=grid)
            write_json(stage / "predict.json", {
                "identified": str(identified), "campaign": str(campaign), "grid": grid,
                "collisions": collisions, "draws": draws, "seed": seed, "workers": workers,
                "dataset": None if source is None else str(source), "seconds": seconds,
                "rows": rows.to_dict(orient="records")}, default=float)
        csv, page = out / "predictions.csv", out / "index.html"
    return PredictOutcome(rows=rows, prediction=prediction, out=out, csv=csv, index_html=page,
                          seconds=seconds, dataset=None if source is None else str(source))


def summary_lines(outcome: PredictOutcome, stats: Sequence[str] = ("peak_force_mean_n", "cvr")
                  ) -> list[str]:
    """A short table of the predictions for the terminal."""
    lines = []
    for _, row in outcome.rows[outcome.rows["statistic"].isin(stats)].iterrows():
        d = row["damping_nms_per_rad"]
        cond = f"{row['profile']} η={row['eta']:g}" + ("" if not math.isfinite(d)
                                                        else f" c={d:g}")
        meas = ("" if not math.isfinite(row["measured"])
                else f"  measured {row['measured']:.4g} (n={row['n_measured']})")
        lines.append(f"  {cond:32s} {row['statistic']:18s} {row['predicted']:.4g} "
                     f"[{row['pi95_low']:.4g}, {row['pi95_high']:.4g}]{meas}")
    return lines
