"""One candidate of a calibration: simulated by the sweep's machinery, measured per target.

A candidate is a point of the parameter space (:mod:`rigtwin.pipeline.calibrate.space`). It is
evaluated as one sweep chunk (``rigtwin.pipeline.sweep.evaluate.evaluate_chunk``): one sweep
candidate per η the targets need, each run for ``strikes`` strikes with the hyperbolic profile and
its derived constants ``cp``, ``cm`` (the Table I procedure), measured by
``rigtwin.pipeline.analysis.metrics`` (``summary_table``; ``comparison_table`` for α, β). Every
candidate sees the same strike draws (common random numbers: the sweep's ``common_strikes``, so
the objective is a deterministic, smooth-as-the-physics function of the parameters and two
candidates differ by their parameters, not by their draws); a bootstrap replicate changes only the
seed.

Evaluations are stored as the sweep stores its chunks (``rigtwin.pipeline.sweep.store``: one
Parquet file per evaluation in ``DIR/results``, named by the content key of everything the rows
depend on, written atomically), so a re-run finds every evaluation already made and continues
where it stopped. Chunks run on any sweep executor (in-process, the local pool, a Dask cluster).

The objective (:func:`objective_value`) is the weighted mean of the squared standardised
residuals ``r = (twin − value)/scale`` (``scale`` = tolerance or uncertainty), each soft-capped at
:data:`RESIDUAL_CAP` (``C·tanh(r/C)``) so that one absurd statistic does not drown the others; a
statistic the candidate cannot produce (no complete collision, an impossible rig) counts as the
cap. A ``required`` target adds :data:`REQUIRED_PENALTY` × (how many bands it lies outside its
band)² on top: inside its band it counts like any other, outside it every other target gives way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from rigtwin.pipeline.analysis.metrics import comparison_table
from rigtwin.pipeline.calibrate.defaults import DEFAULT_MODEL, DEFAULT_STRIKES
from rigtwin.pipeline.calibrate.space import ParameterSpace
from rigtwin.pipeline.calibrate.targets import Target
from rigtwin.pipeline.errors import PipelineError
from rigtwin.pipeline.storage.thresholds import SegmentThresholds
from rigtwin.pipeline.sweep import store
from rigtwin.pipeline.sweep.evaluate import SweepConfig
from rigtwin.pipeline.sweep.executors import Executor
from rigtwin.pipeline.sweep.grid import Candidate
from rigtwin.twin.errors import ParameterError

__all__ = [
    "REQUIRED_PENALTY",
    "RESIDUAL_CAP",
    "Evaluation",
    "Evaluator",
    "Settings",
    "objective_value",
    "target_statistics",
]

FloatArray = npt.NDArray[np.float64]

RESIDUAL_CAP = 30.0
"""Standardised residuals are soft-capped here (module docstring)."""
REQUIRED_PENALTY = 100.0
"""Added per squared band by which a required target misses its band (module docstring)."""


@dataclass(frozen=True, kw_only=True)
class Settings:
    """How every candidate is simulated (besides its parameters)."""

    model: str = DEFAULT_MODEL
    strikes: int = DEFAULT_STRIKES
    seed: int = 0
    thresholds: SegmentThresholds = field(default_factory=SegmentThresholds)
    paper_dt_s: float = 1e-3
    campaign: str = "calibrate"


@dataclass(frozen=True, kw_only=True, eq=False)
class Evaluation:
    """A simulated candidate and what it gives for every target."""

    values: Mapping[str, float]
    """The free parameters' values."""
    unit: FloatArray
    """The same point in the search's unit cube."""
    key: str
    seed: int
    phase: str
    """Which part of the calibration asked for it (``"restart 1"``, ``"jacobian"``, …)."""
    rows: pd.DataFrame
    """The sweep's result rows: one per η and profile (``RESULT_SCHEMA``)."""
    statistics: FloatArray
    """The twin's value of each target, in the target's unit (NaN: cannot be computed)."""
    residuals: FloatArray
    """``(statistic − value)/scale`` per target (NaN where the statistic is)."""
    objective: float
    gain_scale: float
    feasible: bool
    error: str = ""


def _per_eta(target: Target, eta: float,
             by_condition: Mapping[tuple[float, str], Mapping[str, Any]],
             comparison: pd.DataFrame, gain_scale: float) -> float:
    def row(profile: str) -> Mapping[str, Any] | None:
        for (e, p), found in by_condition.items():
            if p == profile and math.isclose(e, eta, abs_tol=1e-9):
                return found
        return None

    stat = target.statistic
    if stat in ("mean", "std", "cv", "cvr"):
        found = row(str(target.profile))
        column = "cvr" if stat == "cvr" else f"{target.quantity}_{stat}"
        return math.nan if found is None else float(found[column])
    if stat in ("cp", "cm"):
        found = row("peak_constant" if stat == "cp" else "medium_constant")
        return math.nan if found is None else float(found["damping_nms_per_rad"]) / gain_scale
    mine = comparison[np.isclose(comparison["eta"].astype(float), eta)
                      & (comparison["quantity"] == target.quantity)
                      & (comparison["statistic"] == target.of)]
    if mine.empty:
        return math.nan
    return float(mine.iloc[0]["alpha_pct" if stat == "alpha" else "beta_pct"])


def target_statistics(rows: pd.DataFrame, targets: Sequence[Target], *,
                      gain_scale: float = 1.0) -> FloatArray:
    """The twin's value of every target from one candidate's sweep rows.

    ``mean``/``std``/``cv``/``cvr``: the summary statistic of that (η, profile); ``alpha``/``beta``:
    ``comparison_table``'s α, β (paper Tables II–IV); ``cp``/``cm``: the derived constant of that η
    ÷ ``gain_scale``. A target over several η combines them by its ``reduce``; NaN if any is NaN.
    """
    if rows.empty:
        return np.full(len(targets), math.nan)
    by_condition = {(float(r["eta"]), str(r["profile"])): r for r in rows.to_dict("records")}
    comparison = comparison_table(rows)
    out = np.empty(len(targets))
    for i, target in enumerate(targets):
        values = [_per_eta(target, e, by_condition, comparison, gain_scale) for e in target.etas]
        if any(not math.isfinite(v) for v in values):
            out[i] = math.nan
        elif target.reduce == "min":
            out[i] = min(values)
        elif target.reduce == "max":
            out[i] = max(values)
        else:
            out[i] = float(np.mean(values))
    return out


def standardised(statistics: FloatArray, targets: Sequence[Target]) -> FloatArray:
    """``(statistic − value)/scale`` per target."""
    values = np.array([t.value for t in targets], dtype=float)
    scales = np.array([t.scale for t in targets], dtype=float)
    return np.asarray((statistics - values) / scales, dtype=float)


def objective_value(residuals: FloatArray, weights: FloatArray,
                    required: FloatArray | None = None, bands: FloatArray | None = None) -> float:
    """Weighted mean of the soft-capped squared residuals (module docstring); NaN → the cap.

    ``required`` (0/1 per target) and ``bands`` (each target's band in units of its scale: 1 for
    a tolerance, 2 for an uncertainty) add the penalty of the required targets outside their band.
    """
    capped = np.where(np.isfinite(residuals),
                      RESIDUAL_CAP * np.tanh(np.nan_to_num(residuals) / RESIDUAL_CAP),
                      RESIDUAL_CAP)
    total = float(np.sum(weights))
    if total <= 0:
        return math.nan
    value = float(np.sum(weights * capped * capped) / total)
    if required is not None and bands is not None and np.any(required):
        outside = np.clip(np.abs(capped) - bands, 0.0, None)
        value += REQUIRED_PENALTY * float(np.sum(required * outside * outside))
    return value


class Evaluator:
    """Evaluates candidates through a sweep executor, storing each in ``out``'s chunk store
    (``rigtwin.pipeline.sweep.store``).

    ``progress(n)`` is called as evaluations finish (cached ones at once). Every evaluation is
    kept in :attr:`history`, in the order asked.
    """

    def __init__(self, targets: Sequence[Target], space: ParameterSpace, settings: Settings,
                 out: Path, executor: Executor, *,
                 progress: Callable[[int], object] | None = None) -> None:
        self.targets = tuple(targets)
        self.space = space
        self.settings = settings
        self.out = Path(out)
        self.executor = executor
        self.progress = progress or (lambda n: None)
        self.etas = tuple(sorted({e for t in self.targets for e in t.etas}))
        self.weights = np.array([t.weight for t in self.targets], dtype=float)
        self.required = np.array([t.required for t in self.targets], dtype=float)
        self.bands = np.array([t.band / t.scale for t in self.targets], dtype=float)
        self.history: list[Evaluation] = []
        self.computed = 0
        self.cached = 0
        self._rows: dict[str, pd.DataFrame] = {}
        self._done = store.done_keys(self.out)
        self.keys: set[str] = set()
        """The chunks this calibration's evaluations read (computed or from the store)."""

    def _task(self, values: Mapping[str, float], seed: int) -> tuple[str, SweepConfig, list[
            Candidate], float]:
        real = self.space.realise(values)
        s = self.settings
        config = SweepConfig(model=s.model, strikes=s.strikes, seed=seed, rig=real.rig,
                             variation=real.variation, thresholds=s.thresholds,
                             campaign=s.campaign, paper_dt_s=s.paper_dt_s, common_strikes=True)
        traj = real.rig.trajectory
        candidates = [
            Candidate(index=i, eta=eta, c0_nms_per_rad=real.rig.c0_nms_per_rad,
                      cmax_nms_per_rad=real.rig.cmax_nms_per_rad,
                      amplitude_rad=traj.amplitude_rad, frequency_hz=traj.frequency_hz)
            for i, eta in enumerate(self.etas)
        ]
        key = store.chunk_key(config.fingerprint(), candidates)
        return key, config, candidates, real.gain_scale

    def evaluate(self, points: Sequence[Mapping[str, float]], *, phase: str,
                 seeds: Sequence[int] | None = None) -> list[Evaluation]:
        """Evaluate every point (free-parameter values) with the strikes of its seed (default:
        the settings' seed); the stored ones are read, not rerun."""
        if seeds is None:
            seeds = [self.settings.seed] * len(points)
        tasks: dict[str, tuple[SweepConfig, list[Candidate]]] = {}
        planned: list[tuple[Mapping[str, float], str, float, str, int]] = []
        for values, seed in zip(points, seeds, strict=True):
            try:
                key, config, candidates, scale = self._task(values, seed)
            except (ParameterError, PipelineError) as err:
                planned.append((values, "", 1.0, str(err), seed))
                continue
            planned.append((values, key, scale, "", seed))
            self.keys.add(key)
            if key not in self._rows and key not in self._done:
                tasks.setdefault(key, (config, candidates))
        cached = sum(1 for _, key, *_ in planned if key and key not in tasks)
        self.cached += cached
        self.progress(cached + sum(1 for _, key, *_ in planned if not key))
        if tasks:
            work = [(key, config, candidates) for key, (config, candidates) in tasks.items()]
            for key, table in self.executor.run(work):
                store.write_chunk(self.out, key, table)
                self._done.add(key)
                self._rows[key] = _sorted(table.to_pandas())
                self.computed += 1
                self.progress(1)
        out = [self._evaluation(values, key, scale, error, seed, phase)
               for values, key, scale, error, seed in planned]
        self.history += out
        return out

    def _rows_of(self, key: str) -> pd.DataFrame:
        if key not in self._rows:
            self._rows[key] = store.read_chunks(self.out, [key])
        return self._rows[key]

    def _evaluation(self, values: Mapping[str, float], key: str, scale: float, error: str,
                    seed: int, phase: str) -> Evaluation:
        unit = self.space.unit(values)
        if error:
            nan = np.full(len(self.targets), math.nan)
            return Evaluation(values=dict(values), unit=unit, key="", seed=seed, phase=phase,
                              rows=pd.DataFrame(), statistics=nan, residuals=nan,
                              objective=self._objective(nan), gain_scale=scale,
                              feasible=False, error=error)
        rows = self._rows_of(key)
        stats = target_statistics(rows, self.targets, gain_scale=scale)
        residuals = standardised(stats, self.targets)
        return Evaluation(values=dict(values), unit=unit, key=key, seed=seed, phase=phase,
                          rows=rows, statistics=stats, residuals=residuals,
                          objective=self._objective(residuals), gain_scale=scale,
                          feasible=bool(len(rows)) and bool((rows["n"] > 0).all()))

    def _objective(self, residuals: FloatArray, chosen: npt.NDArray[np.bool_] | None = None
                   ) -> float:
        mask = np.ones(len(residuals), dtype=bool) if chosen is None else chosen
        return objective_value(residuals[mask], self.weights[mask], self.required[mask],
                               self.bands[mask])

    def subset_objective(self, evaluation: Evaluation, mask: Iterable[bool]) -> float:
        """The objective of ``evaluation`` over the targets where ``mask`` is true."""
        return self._objective(evaluation.residuals, np.asarray(list(mask), dtype=bool))


def _sorted(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.sort_values(["candidate", "profile"], kind="stable").reset_index(drop=True)
