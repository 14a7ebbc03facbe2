"""What a sweep found: which designs the rig can test, the smallest ``Cvr`` (paper eq. 9) with its
uncertainty, the designs it cannot tell apart from the best, and a Pareto front of what differs.

Everything works on the result rows (``rigtwin.pipeline.sweep.evaluate.RESULT_SCHEMA``: one per
design and profile). The designs searched are the hyperbolic rows; the derived constants are
their comparisons. :func:`analyse` puts the pieces together:

1. **Force constraint.** A design is *feasible* when the largest peak force of any strike of any
   of its three profiles (``peak_force_max``) is below the limit: the campaign's
   ``load_cell_range_n`` (a reading above it saturates the cell), or ``--max-force-n`` where that
   is lower (a margin below the range). Testing a design on the rig means running its derived
   constants too (Table I), so a constant that overloads the cell rules the design out. A design
   with a profile that never struck completely is *unmeasured*: neither feasible nor counted as
   infeasible. Only feasible designs enter the optimum, the indistinguishable set and the front.
2. **Bootstrap intervals.** Per row, the strikes are resampled with replacement
   (:data:`DEFAULT_BOOTSTRAP` times) and the statistics recomputed as docs/metrics.md defines
   them (mean, sample std, ``cv``, ``Cvr = CvF + Cvv + Cvd``, eqs. 7–8). Rows drawn from the same
   strikes (the same strike seed: the three profiles of a design always, every design under
   common strikes) are resampled with the *same* strike indices, so their differences keep the
   pairing of the strikes; rows from different strike seeds are resampled independently. Each
   stream is seeded from the sweep seed and the strike seed only, so a design's interval does
   not depend on the grid around it. ``cvr_ci95`` is the 2.5th–97.5th percentile of the
   resampled ``Cvr``; ``<objective>_se`` the standard deviation of its resampled values.
3. **Indistinguishable from the best** (not a test in the paper): for each feasible design the
   resampled difference ``Cvr(design) − Cvr(best)`` (a *paired* bootstrap wherever the two share
   strikes, as above; otherwise the two resample independently), and its 95 % percentile
   interval. A design whose interval reaches 0 is not distinguishable from the best at this
   number of strikes. Each design is tested on its own, with no correction for testing many.
4. **Pareto front over objectives that differ.** Of :data:`PARETO_OBJECTIVES`, an objective whose
   spread over the feasible designs (largest minus smallest estimate) is below its own noise (the
   median bootstrap standard error of one design's estimate: what ``--collisions`` strikes resolve)
   is dropped: its differences are sampling noise, and on it every design would be "optimal" in
   some digit. The front is the feasible designs that no other dominates on the objectives kept;
   with none kept, no design dominates another and the front is every feasible design.
5. **Decisions that do not hinge on the last bit.** Each verdict above compares two numbers
   (a peak force with the limit, two ``Cvr``, an interval's end with 0, a spread with its noise,
   objectives for dominance). Where the two are within :data:`KNIFE_EDGE` of each other
   (relative to the quantity's scale: far below any sampling noise, far above the last-bit
   differences between numpy's SIMD levels or BLAS builds), the verdict is taken the cautious
   way — infeasible (a peak at the limit may be a saturated reading), a tie for the optimum
   broken by the lowest candidate index, indistinguishable from the best, the objective kept,
   no dominance — and is *reported* as a knife edge (``designs.csv``'s and ``optimum.json``'s
   ``knife_edges``), so a result that another machine could decide otherwise says so instead of
   flipping silently.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from rigtwin.pipeline.errors import SweepError
from rigtwin.pipeline.sweep.evaluate import STRIKE_COLUMNS
from rigtwin.pipeline.sweep.grid import GridSpec

__all__ = [
    "CI_LEVEL",
    "DEFAULT_BOOTSTRAP",
    "INDISTINGUISHABLE_METHOD",
    "KNIFE_EDGE",
    "NEAR_LIMIT",
    "PARETO_OBJECTIVES",
    "ForceLimit",
    "ObjectiveNoise",
    "SweepAnalysis",
    "analyse",
    "argmin_cvr",
    "bootstrap_rows",
    "force_limit",
    "on_edge",
    "pareto_front",
    "pareto_mask",
    "prune_objectives",
    "resample_counts",
]

FloatArray = npt.NDArray[np.float64]

PARETO_OBJECTIVES: tuple[str, ...] = ("peak_force_mean", "cvr", "rms_power_mean")
"""The trade-off the lab weighs: peak force, its variability (``Cvr``) and the RMS power, all
minimised."""

DEFAULT_BOOTSTRAP = 2000
"""Resamples per row for the intervals and standard errors."""

CI_LEVEL = 0.95

INDISTINGUISHABLE_METHOD = (
    "paired bootstrap of the Cvr difference to the best feasible design (strikes resampled "
    "jointly where the designs share strikes): indistinguishable when its 95 % interval reaches 0"
)
"""How :attr:`SweepAnalysis.indistinguishable` is decided (module docstring, point 3)."""

KNIFE_EDGE = 1e-9
"""Relative margin within which two compared numbers count as equal for a verdict (module
docstring, point 5): last-bit differences are ~1e-15 relative, sampling noise ~1e-2."""

NEAR_LIMIT = 0.9
"""Fraction of the force limit above which the optimum's largest peak force gets a warning."""

_SALT = 0x5EEDC0DE  # keeps the bootstrap's stream apart from the strikes' own draws

_BLOCK_ROWS = 256  # rows resampled at once: a few block × resamples arrays in memory


# ---------------------------------------------------------------- the force limit


@dataclass(frozen=True, kw_only=True)
class ForceLimit:
    """The largest peak force a design may reach [N], and where it comes from."""

    limit_n: float
    load_cell_range_n: float
    max_force_n: float | None = None
    """``--max-force-n``, if given."""

    @property
    def source(self) -> str:
        """``"load_cell_range_n"`` or ``"--max-force-n"``: which of the two sets the limit."""
        if self.max_force_n is not None and self.max_force_n < self.load_cell_range_n:
            return "--max-force-n"
        return "load_cell_range_n"

    def describe(self) -> str:
        """The limit in words: ``"50 N, the load cell's range (load_cell_range_n)"``."""
        if self.source == "--max-force-n":
            return (f"{self.limit_n:g} N, --max-force-n (the load cell's range is "
                    f"{self.load_cell_range_n:g} N)")
        return f"{self.limit_n:g} N, the load cell's range (load_cell_range_n)"


def force_limit(load_cell_range_n: float, max_force_n: float | None = None) -> ForceLimit:
    """The force limit of a sweep: the load cell's range, or ``max_force_n`` where lower.

    Raises :class:`~rigtwin.pipeline.errors.SweepError` for a ``max_force_n`` that is not a
    positive number.
    """
    if max_force_n is not None and not (math.isfinite(max_force_n) and max_force_n > 0):
        raise SweepError(f"--max-force-n {max_force_n!r}: the force limit must be a number "
                            "> 0 [N]")
    limit = float(load_cell_range_n)
    if max_force_n is not None:
        limit = min(limit, float(max_force_n))
    return ForceLimit(limit_n=limit, load_cell_range_n=float(load_cell_range_n),
                      max_force_n=None if max_force_n is None else float(max_force_n))


# ---------------------------------------------------------------- argmin and Pareto


def _eligible(frame: pd.DataFrame, profile: str | None, columns: Sequence[str]) -> pd.DataFrame:
    rows = frame if profile is None else frame[frame["profile"] == profile]
    values = rows[list(columns)].to_numpy(dtype=float)
    return rows[np.isfinite(values).all(axis=1)]


def argmin_cvr(frame: pd.DataFrame, *, profile: str | None = "hyperbolic") -> pd.Series:
    """The row of smallest ``cvr`` (eq. 9: ``argmin Cvr`` over the designs).

    ``profile=None`` searches every row (the constants too). Ties go to the lowest candidate
    index, so the answer does not depend on row order. Raises if no row has a finite ``cvr``.
    No constraint is applied here: :func:`analyse` passes only the feasible designs.
    """
    rows = _eligible(frame, profile, ["cvr"])
    if rows.empty:
        raise SweepError(
            "sweep: no candidate has a finite Cvr (each needs >= 2 complete strikes); check that "
            "the trajectory reaches the robot, or raise --collisions"
        )
    return rows.loc[_cvr_ties(rows)].sort_values(["candidate", "profile"], kind="stable").iloc[0]


def _cvr_ties(rows: pd.DataFrame) -> pd.Index:
    """The rows whose ``cvr`` is the smallest within :data:`KNIFE_EDGE` (one row, unless the
    smallest are on a knife edge)."""
    cvr = rows["cvr"].to_numpy(dtype=float)
    low = float(cvr.min())
    return rows.index[cvr <= low + KNIFE_EDGE * abs(low)]


def pareto_mask(values: np.ndarray) -> np.ndarray:
    """Which rows of ``values`` (``n × k``, all minimised) no other row dominates.

    Row ``j`` dominates ``i`` when it is ``<=`` in every objective and ``<`` in at least one,
    each beyond :data:`KNIFE_EDGE` of the objective's largest magnitude (closer values count as
    equal); duplicates of a non-dominated point are all kept. With ``k = 0`` no row dominates
    another.
    """
    values = np.asarray(values, dtype=float)
    n = len(values)
    keep = np.ones(n, dtype=bool)
    if values.ndim != 2 or values.shape[1] == 0:
        return keep
    # objectives within KNIFE_EDGE of each other (of that objective's scale) count as equal
    finite = np.where(np.isfinite(values), np.abs(values), 0.0)
    tol = KNIFE_EDGE * finite.max(axis=0) if n else np.zeros(values.shape[1])
    order = np.lexsort(values.T[::-1])  # by the first objective, then the next, …
    for i in order:
        if not keep[i]:
            continue
        # every point that i dominates is dropped; i itself survives unless dominated earlier
        dominated = (np.all(values[i] <= values + tol, axis=1)
                     & np.any(values[i] < values - tol, axis=1))
        keep &= ~dominated
    return keep


def pareto_front(
    frame: pd.DataFrame,
    *,
    objectives: Sequence[str] = PARETO_OBJECTIVES,
    profile: str | None = "hyperbolic",
) -> pd.DataFrame:
    """The non-dominated rows over ``objectives`` (all minimised), sorted by them then candidate.

    Rows with a non-finite objective take no part. No constraint is applied here: :func:`analyse`
    passes only the feasible designs and the objectives :func:`prune_objectives` keeps.
    """
    rows = _eligible(frame, profile, [*objectives, "cvr"])
    if rows.empty:
        return rows
    mask = pareto_mask(rows[list(objectives)].to_numpy(dtype=float))
    front = rows[mask]
    return front.sort_values([*objectives, "candidate"], kind="stable").reset_index(drop=True)


# ---------------------------------------------------------------- bootstrap


def _strikes(frame: pd.DataFrame, quantity: str) -> FloatArray:
    """rows × strikes values of one quantity (NaN-padded where rows hold fewer strikes)."""
    lists = [np.asarray(v, dtype=float) for v in frame[STRIKE_COLUMNS[quantity]]]
    width = max((len(v) for v in lists), default=0)
    out = np.full((len(lists), width), math.nan)
    for i, v in enumerate(lists):
        out[i, :len(v)] = v
    return out


def _groups(frame: pd.DataFrame) -> Iterator[tuple[int, npt.NDArray[np.int64]]]:
    """``(strike seed, row positions)`` of the rows drawn from the same strikes, in seed order."""
    seeds = frame["seed"].to_numpy(dtype=np.int64)
    for seed in np.unique(seeds):
        yield int(seed), np.flatnonzero(seeds == seed)


def resample_counts(seed: int, strike_seed: int, *, n_boot: int,
                    strikes: int) -> npt.NDArray[np.float64]:
    """How often each strike is drawn in each resample (``n_boot × strikes``; rows sum to
    ``strikes``) for the rows of one strike seed: the same for every such row, so their
    resamples stay paired (module docstring, point 2)."""
    rng = np.random.default_rng([int(seed), int(strike_seed), _SALT])
    idx = rng.integers(0, strikes, size=(n_boot, strikes))
    counts = np.zeros((n_boot, strikes))
    np.add.at(counts, (np.repeat(np.arange(n_boot), strikes), idx.ravel()), 1.0)
    return counts


def _resampled(values: FloatArray, counts: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Mean and sample std (ddof = 1) of ``values`` (rows × strikes; NaN: no complete strike,
    skipped) under each resample of ``counts`` (resamples × strikes): rows × resamples each.

    Weighted sums by matrix products rather than a gather of every resample (memory rows ×
    resamples, not × strikes too); each row is centred on its own mean first, so the sum of
    squares loses no digits to a large mean.
    """
    finite = np.isfinite(values)
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)  # a row without a complete strike
        centre = np.nanmean(values, axis=1, keepdims=True)
        x = np.where(finite, values - centre, 0.0)
        n = finite.astype(float) @ counts.T
        s1 = x @ counts.T
        s2 = (x * x) @ counts.T
        mean = np.where(n > 0, centre + s1 / n, math.nan)
        var = np.where(n > 1, (s2 - s1 * s1 / n) / (n - 1), math.nan)
    return mean, np.sqrt(np.clip(var, 0.0, None))


def bootstrap_rows(
    frame: pd.DataFrame,
    *,
    n_boot: int = DEFAULT_BOOTSTRAP,
    seed: int = 0,
) -> dict[str, FloatArray]:
    """Resampled statistics of every row of ``frame`` (module docstring, point 2).

    Returns ``"cvr"``, ``"peak_force_mean"`` and ``"rms_power_mean"``, each ``len(frame) ×
    n_boot``; resample ``b`` of every row sharing a strike seed drew the same strikes
    (:func:`resample_counts`). The same ``seed`` and rows draw the same strikes, in any row order.
    """
    if n_boot < 1:
        raise SweepError(f"bootstrap resamples {n_boot}: need at least 1")
    n = len(frame)
    out = {name: np.full((n, n_boot), math.nan)
           for name in ("cvr", "peak_force_mean", "rms_power_mean")}
    quantities = ("peak_force", "peak_velocity", "peak_displacement", "rms_power")
    values = {q: _strikes(frame, q) for q in quantities}
    width = values["peak_force"].shape[1]
    if n == 0 or width == 0:
        return out
    for strike_seed, rows in _groups(frame):
        counts = resample_counts(seed, strike_seed, n_boot=n_boot, strikes=width)
        for start in range(0, len(rows), _BLOCK_ROWS):
            block = rows[start:start + _BLOCK_ROWS]
            cvr = np.zeros((len(block), n_boot))
            for q in quantities:
                mean, std = _resampled(values[q][block], counts)
                if q == "peak_force":
                    out["peak_force_mean"][block] = mean
                if q == "rms_power":
                    out["rms_power_mean"][block] = mean
                else:
                    with np.errstate(invalid="ignore", divide="ignore"):
                        cvr += std / mean
            out["cvr"][block] = cvr
    return out


def _interval(samples: FloatArray) -> tuple[float, float]:
    """The 95 % percentile interval of one row's resamples; NaN when most are undefined."""
    finite = samples[np.isfinite(samples)]
    if finite.size < max(2, samples.size // 2):
        return (math.nan, math.nan)
    tail = 100.0 * (1.0 - CI_LEVEL) / 2.0
    low, high = np.percentile(finite, [tail, 100.0 - tail])
    return (float(low), float(high))


def _se(samples: FloatArray) -> float:
    finite = samples[np.isfinite(samples)]
    if finite.size < max(2, samples.size // 2):
        return math.nan
    return float(finite.std(ddof=1))


# ---------------------------------------------------------------- objectives


@dataclass(frozen=True, kw_only=True)
class ObjectiveNoise:
    """Whether one Pareto objective separates the feasible designs beyond its sampling noise."""

    objective: str
    spread: float
    """Largest minus smallest estimate over the feasible designs (the objective's unit)."""
    noise_se: float
    """Median bootstrap standard error of one design's estimate (same unit)."""

    @property
    def kept(self) -> bool:
        """The spread is at least the noise, within :data:`KNIFE_EDGE` (an undefined noise
        keeps the objective)."""
        return not (self.spread < self.noise_se * (1.0 - KNIFE_EDGE))

    @property
    def knife_edge(self) -> bool:
        """The spread and the noise are within :data:`KNIFE_EDGE` of each other."""
        return _within(self.spread, self.noise_se, abs(self.noise_se))

    def as_dict(self) -> dict[str, object]:
        return {"objective": self.objective, "spread": _finite_or_none(self.spread),
                "noise_se": _finite_or_none(self.noise_se), "kept": self.kept,
                "knife_edge": self.knife_edge}


def prune_objectives(
    designs: pd.DataFrame, objectives: Sequence[str] = PARETO_OBJECTIVES
) -> tuple[ObjectiveNoise, ...]:
    """The noise verdict of each objective over ``designs`` (module docstring, point 4).

    ``designs`` holds one row per design with the objective columns and their ``<objective>_se``.
    """
    out = []
    for objective in objectives:
        values = designs[objective].to_numpy(dtype=float)
        errors = designs[f"{objective}_se"].to_numpy(dtype=float)
        values, errors = values[np.isfinite(values)], errors[np.isfinite(errors)]
        spread = float(values.max() - values.min()) if values.size else math.nan
        noise = float(np.median(errors)) if errors.size else math.nan
        out.append(ObjectiveNoise(objective=objective, spread=spread, noise_se=noise))
    return tuple(out)


# ---------------------------------------------------------------- the analysis


@dataclass(frozen=True, kw_only=True)
class SweepAnalysis:
    """What :func:`analyse` found over a sweep's rows (module docstring)."""

    rows: pd.DataFrame
    """Every result row with ``cvr_ci95_low``, ``cvr_ci95_high``, ``cvr_se``,
    ``peak_force_mean_se``, ``rms_power_mean_se`` and its design's ``design_peak_force_max``,
    ``feasible`` and ``status`` (``"feasible"`` | ``"infeasible"`` | ``"unmeasured"``)."""
    designs: pd.DataFrame
    """The hyperbolic rows (one per design) of :attr:`rows`, by candidate, plus
    ``cvr_diff_ci95_low``/``_high`` (the difference to the best; NaN where not computed),
    ``indistinguishable``, ``ci_overlaps_best`` and ``on_front``."""
    limit: ForceLimit
    optimum: pd.Series | None
    """The feasible design of smallest ``Cvr``; ``None`` where no design is feasible."""
    unconstrained: pd.Series | None
    """The design of smallest ``Cvr`` ignoring the force limit (for the notes; never a
    recommendation when infeasible)."""
    best_including_constants: pd.Series | None
    """The row of smallest ``Cvr`` over every profile of the feasible designs."""
    objectives: tuple[ObjectiveNoise, ...]
    front: pd.DataFrame
    n_boot: int
    seed: int
    predicted: pd.DataFrame | None = None
    """A sweep on the identified rig (``rigtwin.pipeline.sweep.identified``): the prediction
    intervals computed, one row per design and profile; ``None`` otherwise."""

    @property
    def n_designs(self) -> int:
        return len(self.designs)

    @property
    def n_feasible(self) -> int:
        return int((self.designs["status"] == "feasible").sum())

    @property
    def n_infeasible(self) -> int:
        return int((self.designs["status"] == "infeasible").sum())

    @property
    def n_unmeasured(self) -> int:
        return int((self.designs["status"] == "unmeasured").sum())

    @property
    def indistinguishable(self) -> pd.DataFrame:
        """The feasible designs whose ``Cvr`` the sweep cannot tell from the best's (the best
        included), by ``Cvr``."""
        rows = self.designs[self.designs["indistinguishable"]]
        return rows.sort_values(["cvr", "candidate"], kind="stable")

    @property
    def overlapping(self) -> pd.DataFrame:
        """The feasible designs whose ``Cvr`` interval overlaps the best's (the best included), by
        ``Cvr``: what separate tests of the same number of strikes each, without common strikes
        (as on the rig), could not rank. A wider set than :attr:`indistinguishable`."""
        rows = self.designs[self.designs["ci_overlaps_best"]]
        return rows.sort_values(["cvr", "candidate"], kind="stable")

    @property
    def kept_objectives(self) -> tuple[str, ...]:
        return tuple(o.objective for o in self.objectives if o.kept)

    @property
    def dropped_objectives(self) -> tuple[ObjectiveNoise, ...]:
        return tuple(o for o in self.objectives if not o.kept)

    @property
    def margin_note(self) -> str | None:
        """A warning when the optimum's largest peak force is within :data:`NEAR_LIMIT` of the
        limit: it is the largest of a few strikes, and a longer test meets larger ones."""
        best = self.optimum
        if best is None or float(best["design_peak_force_max"]) <= NEAR_LIMIT * self.limit.limit_n:
            return None
        return (f"the optimum's largest peak force, {float(best['design_peak_force_max']):.4g} N "
                f"over {int(best['strikes'])} strikes, is within "
                f"{100 * (1 - NEAR_LIMIT):.0f} % of the {self.limit.limit_n:g} N limit: a longer "
                "test will meet larger peaks; give --max-force-n for a margin")

    @property
    def note(self) -> str | None:
        """Why there is no optimum (``None`` when there is one)."""
        if self.optimum is not None:
            return None
        forces = self.designs["design_peak_force_max"].to_numpy(dtype=float)
        failed = (self.designs[self.designs["pi_checked"] & ~self.designs["pi_feasible"]
                               .fillna(True).astype(bool)]
                  if self.predicted is not None else self.designs.iloc[:0])
        if self.n_feasible == 0 and len(failed):
            lowest = failed.iloc[int(np.nanargmin(
                failed["design_peak_force_pi95_high"].to_numpy(dtype=float)))]
            return (f"no design is feasible on the identified rig: the {len(failed)} whose "
                    f"simulated strikes stay within {self.limit.describe()} have a peak-force "
                    "prediction interval reaching above it; the lowest upper end, candidate "
                    f"{int(lowest['candidate'])}'s, is "
                    f"{float(lowest['design_peak_force_pi95_high']):.4g} N. Lower the impact "
                    "(amplitude, frequency), identify from more strikes (narrower intervals), or "
                    "sweep a campaign whose load cell covers the force.")
        if self.n_feasible == 0 and np.isfinite(forces).any():
            lowest = self.designs.iloc[int(np.nanargmin(forces))]
            unmeasured = (f"; {self.n_unmeasured} more had a profile without a complete strike"
                          if self.n_unmeasured else "")
            return (f"no design is feasible: each of the {self.n_infeasible} measured designs "
                    f"reaches a peak force above {self.limit.describe()}{unmeasured}. The lowest, "
                    f"candidate {int(lowest['candidate'])}, peaks at "
                    f"{float(lowest['design_peak_force_max']):.4g} N. Lower the impact "
                    "(amplitude, frequency), or sweep a campaign (--campaign) whose load cell "
                    "covers the force.")
        return ("no feasible design has a finite Cvr (each needs >= 2 complete strikes of every "
                "profile); check that the trajectory reaches the robot, or raise --collisions")

    @property
    def knife_edges(self) -> list[str]:
        """Each verdict taken within :data:`KNIFE_EDGE` of its threshold (module docstring,
        point 5), as a sentence; empty when every verdict has room to spare."""
        out = []
        what = {"feasibility": "its largest peak force equals the force limit (taken as "
                               "infeasible)",
                "optimum": "its Cvr ties the smallest (the lowest candidate index is taken)",
                "indistinguishable": "its Cvr difference interval ends at 0 (taken as "
                                     "indistinguishable)",
                "pi_feasibility": "the upper end of its peak-force prediction interval equals "
                                  "the force limit (taken as infeasible)"}
        for _, row in self.designs.iterrows():
            for name in filter(None, str(row.get("knife_edges", "")).split(";")):
                out.append(f"candidate {int(row['candidate'])}: {what[name]}, within "
                           f"{KNIFE_EDGE:g} relative; another machine may decide it otherwise")
        for objective in self.objectives:
            if objective.knife_edge:
                out.append(f"objective {objective.objective}: its spread equals its noise within "
                           f"{KNIFE_EDGE:g} relative (kept on the front)")
        return out

    def document(self, spec: GridSpec) -> dict[str, Any]:
        """``optimum.json``: what scripts need, JSON-ready (README, "Design sweeps").

        ``argmin_cvr`` is the feasible design of smallest ``Cvr`` or ``None`` (then ``note``
        says why); every reported design carries ``cvr_ci95`` ``[low, high]`` and ``feasible``.
        """
        return {
            "argmin_cvr": _record(self.optimum),
            "note": self.note,
            "on_grid_edge": [] if self.optimum is None else on_edge(spec, self.optimum),
            "best_including_constants": _record(self.best_including_constants),
            "indistinguishable_candidates": [int(c) for c in self.indistinguishable["candidate"]],
            "indistinguishable_method": INDISTINGUISHABLE_METHOD,
            "ci_overlap_candidates": [int(c) for c in self.overlapping["candidate"]],
            "n_designs": self.n_designs,
            "n_feasible": self.n_feasible,
            "n_infeasible": self.n_infeasible,
            "n_unmeasured": self.n_unmeasured,
            "force_limit_n": self.limit.limit_n,
            "force_limit": {"limit_n": self.limit.limit_n,
                            "load_cell_range_n": self.limit.load_cell_range_n,
                            "max_force_n": self.limit.max_force_n,
                            "source": self.limit.source},
            "pareto_objectives": list(self.kept_objectives),
            "pareto_objectives_dropped": [o.as_dict() for o in self.dropped_objectives],
            "pareto_objective_noise": [o.as_dict() for o in self.objectives],
            "pareto_front_candidates": [int(c) for c in self.front["candidate"]],
            "knife_edges": self.knife_edges,
            "bootstrap": {"resamples": self.n_boot, "seed": self.seed, "level": CI_LEVEL},
            **self._prediction_document(),
        }

    def _prediction_document(self) -> dict[str, Any]:
        """``optimum.json``'s ``"prediction"`` on the identified rig (nothing otherwise)."""
        if self.predicted is None:
            return {}
        checked = self.designs[self.designs["pi_checked"]]
        return {"prediction": {
            "rule": ("feasible only when the upper end of the 95 % prediction interval of the "
                     "mean peak force of each of the design's three profiles is below the force "
                     "limit, besides its simulated strikes"),
            "level": CI_LEVEL,
            **{k: v for k, v in self.predicted.attrs.items() if k != "budget"},
            "budget": self.predicted.attrs.get("budget"),
            "checked_candidates": [int(c) for c in checked["candidate"]],
            "failed_candidates": [int(c) for c in
                                  checked[~checked["pi_feasible"].astype(bool)]["candidate"]],
            "unchecked_feasible": int((self.designs["feasible"]
                                       & ~self.designs["pi_checked"]).sum()),
        }}


RECORD_SKIP: tuple[str, ...] = (*STRIKE_COLUMNS.values(), "cvr_ci95_low", "cvr_ci95_high",
                                 "cvr_pi95_low", "cvr_pi95_high", "peak_force_pi95_low",
                                 "peak_force_pi95_high")
"""Columns a reported design leaves out of ``optimum.json`` (the strikes are in the results;
the interval is given as ``cvr_ci95``)."""


def _record(row: pd.Series | None) -> dict[str, Any] | None:
    if row is None:
        return None
    out = {str(k): _plain(v) for k, v in row.items() if k not in RECORD_SKIP}
    out["cvr_ci95"] = [_plain(row["cvr_ci95_low"]), _plain(row["cvr_ci95_high"])]
    for name in ("cvr_pi95", "peak_force_pi95"):  # on the identified rig only
        if f"{name}_low" in row.index:
            out[name] = [_plain(row[f"{name}_low"]), _plain(row[f"{name}_high"])]
    out["feasible"] = bool(row["feasible"])
    return out


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def on_edge(spec: GridSpec, design: pd.Series) -> list[str]:
    """The swept parameters at whose first or last value ``design`` sits (``"eta = 2 (max)"``)."""
    out = []
    for axis in spec.swept:
        value = float(design[axis.column])
        if value == min(axis.values):
            out.append(f"{axis.name} = {value:g} (min)")
        elif value == max(axis.values):
            out.append(f"{axis.name} = {value:g} (max)")
    return out


def _design_columns(rows: pd.DataFrame, limit: ForceLimit,
                    failed: pd.Series | None = None) -> pd.DataFrame:
    """Per candidate: the largest peak force over its profiles, and its status (infeasible
    too where ``failed``, by candidate, is true: its prediction interval is above the limit)."""
    by = rows.groupby("candidate", sort=True)
    force = by["peak_force_max"].agg(lambda s: float(s.max()) if s.notna().all() else math.nan)
    measured = by["n"].min() > 0
    status = np.where(~measured | ~np.isfinite(force.to_numpy(float)), "unmeasured",
                      np.where(force.to_numpy(float) < limit.limit_n * (1.0 - KNIFE_EDGE),
                               "feasible", "infeasible"))
    if failed is not None:
        out = failed.reindex(force.index).fillna(False).astype(bool).to_numpy()
        status = np.where((status == "feasible") & out, "infeasible", status)
    return pd.DataFrame({"candidate": force.index, "design_peak_force_max": force.to_numpy(float),
                         "status": status}).astype({"candidate": "int64"})


def analyse(
    results: pd.DataFrame,
    *,
    limit: ForceLimit,
    n_boot: int = DEFAULT_BOOTSTRAP,
    seed: int = 0,
    predicted: pd.DataFrame | None = None,
) -> SweepAnalysis:
    """Constraint, intervals, the indistinguishable set and the front (module docstring).

    ``results`` are a sweep's rows (``rigtwin.pipeline.sweep.store.read_chunks``); ``seed``
    seeds the bootstrap (the sweep's ``--seed``). ``predicted``: the prediction intervals of a
    sweep on the identified rig (``rigtwin.pipeline.sweep.identified.predict_designs``), merged
    into the rows; a design whose ``pi_feasible`` is false is infeasible.
    """
    rows = results.reset_index(drop=True)
    boot = bootstrap_rows(rows, n_boot=n_boot, seed=seed)
    lows, highs = zip(*(_interval(b) for b in boot["cvr"]), strict=True) if len(rows) else ((), ())
    rows = rows.assign(
        cvr_ci95_low=np.asarray(lows, dtype=float),
        cvr_ci95_high=np.asarray(highs, dtype=float),
        **{f"{name}_se": np.asarray([_se(b) for b in boot[name]], dtype=float)
           for name in PARETO_OBJECTIVES},
    )
    failed = None
    if predicted is not None:
        by_design = predicted.drop_duplicates("candidate").set_index("candidate")
        failed = ~by_design["pi_feasible"].astype(bool)
        rows = rows.merge(predicted, on=["candidate", "profile"], how="left",
                          validate="one_to_one")
        rows["pi_checked"] = rows["pi_checked"].astype("boolean").fillna(False).astype(bool)
        rows["pi_feasible"] = rows["pi_feasible"].astype("boolean")
    rows = rows.merge(_design_columns(rows, limit, failed), on="candidate", how="left",
                      validate="many_to_one")
    rows["feasible"] = rows["status"] == "feasible"

    hyper = rows[rows["profile"] == "hyperbolic"]
    candidates = _eligible(hyper[hyper["feasible"]], None, ["cvr"])
    optimum = argmin_cvr(candidates) if len(candidates) else None
    measured = _eligible(hyper, None, ["cvr"])
    unconstrained = argmin_cvr(measured) if len(measured) else None
    feasible_rows = _eligible(rows[rows["feasible"]], None, ["cvr"])
    best_all = argmin_cvr(feasible_rows, profile=None) if len(feasible_rows) else None

    designs = hyper.assign(cvr_diff_ci95_low=math.nan, cvr_diff_ci95_high=math.nan,
                           indistinguishable=False, ci_overlaps_best=False, on_front=False)
    edges: dict[int, list[str]] = {int(i): [] for i in designs.index}
    for position, row in designs.iterrows():
        force = float(row["design_peak_force_max"])
        if _within(force, limit.limit_n, limit.limit_n):
            edges[int(position)].append("feasibility")
        if predicted is not None and _within(float(row["design_peak_force_pi95_high"]),
                                             limit.limit_n, limit.limit_n):
            edges[int(position)].append("pi_feasibility")
    if optimum is not None:
        ties = _cvr_ties(candidates)
        if len(ties) > 1:
            for position in ties:
                edges[int(position)].append("optimum")
    if optimum is not None:
        designs.loc[candidates.index, "ci_overlaps_best"] = (
            (candidates["cvr_ci95_low"] <= optimum["cvr_ci95_high"])
            & (candidates["cvr_ci95_high"] >= optimum["cvr_ci95_low"]))
        designs.loc[optimum.name, "ci_overlaps_best"] = True
        best = boot["cvr"][int(optimum.name)]
        for position in candidates.index:
            low, high = _interval(boot["cvr"][position] - best)
            designs.loc[position, ["cvr_diff_ci95_low", "cvr_diff_ci95_high"]] = (low, high)
            scale = KNIFE_EDGE * abs(float(optimum["cvr"]))
            designs.loc[position, "indistinguishable"] = bool(low <= scale)
            if position != optimum.name and abs(low) <= scale:
                edges[int(position)].append("indistinguishable")
        designs.loc[optimum.name, "indistinguishable"] = True
    objectives = prune_objectives(candidates)
    kept = tuple(o.objective for o in objectives if o.kept)
    front = pareto_front(candidates, objectives=kept)
    designs.loc[designs["candidate"].isin(front["candidate"]), "on_front"] = True
    designs["knife_edges"] = [";".join(edges[int(i)]) for i in designs.index]
    return SweepAnalysis(
        rows=rows,
        designs=designs.sort_values("candidate", kind="stable").reset_index(drop=True),
        limit=limit,
        optimum=None if optimum is None else rows.loc[optimum.name],
        unconstrained=None if unconstrained is None else rows.loc[unconstrained.name],
        best_including_constants=None if best_all is None else rows.loc[best_all.name],
        objectives=objectives,
        front=front,
        n_boot=n_boot,
        seed=seed,
        predicted=predicted,
    )


def _within(a: float, b: float, scale: float) -> bool:
    """``a`` and ``b`` are within :data:`KNIFE_EDGE` of ``scale`` (both finite)."""
    return bool(math.isfinite(a) and math.isfinite(b) and abs(a - b) <= KNIFE_EDGE * abs(scale))


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
