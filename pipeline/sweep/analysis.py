"""What a sweep found: the design of smallest ``Cvr`` (paper eq. 9) and the Pareto front.

Both work on the result rows (``rigtwin.pipeline.sweep.evaluate.RESULT_SCHEMA``), by default on the
hyperbolic rows — the designs searched; the derived constants are their comparisons. A row takes
part only if its statistics are finite (``n ≥ 2`` complete strikes).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from rigtwin.pipeline.errors import SweepError

__all__ = ["PARETO_OBJECTIVES", "argmin_cvr", "pareto_front", "pareto_mask"]

PARETO_OBJECTIVES: tuple[str, ...] = ("peak_force_mean", "cvr", "rms_power_mean")
"""The trade-off the lab weighs: peak force, its variability (``Cvr``) and the RMS power, all
minimised."""


def _eligible(frame: pd.DataFrame, profile: str | None, columns: Sequence[str]) -> pd.DataFrame:
    rows = frame if profile is None else frame[frame["profile"] == profile]
    values = rows[list(columns)].to_numpy(dtype=float)
    return rows[np.isfinite(values).all(axis=1)]


def argmin_cvr(frame: pd.DataFrame, *, profile: str | None = "hyperbolic") -> pd.Series:
    """The row of smallest ``cvr`` (eq. 9: ``argmin Cvr`` over the designs).

    ``profile=None`` searches every row (the constants too). Ties go to the lowest candidate
    index, so the answer does not depend on row order. Raises if no row has a finite ``cvr``.
    """
    rows = _eligible(frame, profile, ["cvr"])
    if rows.empty:
        raise SweepError(
            "sweep: no candidate has a finite Cvr (each needs >= 2 complete strikes); check that "
            "the trajectory reaches the robot, or raise --collisions"
        )
    ordered = rows.sort_values(["cvr", "candidate", "profile"], kind="stable")
    return ordered.iloc[0]


def pareto_mask(values: np.ndarray) -> np.ndarray:
    """Which rows of ``values`` (``n × k``, all minimised) no other row dominates.

    Row ``j`` dominates ``i`` when it is ``<=`` in every objective and ``<`` in at least one;
    duplicates of a non-dominated point are all kept.
    """
    values = np.asarray(values, dtype=float)
    n = len(values)
    keep = np.ones(n, dtype=bool)
    order = np.lexsort(values.T[::-1])  # by the first objective, then the next, …
    for i in order:
        if not keep[i]:
            continue
        # every point that i dominates is dropped; i itself survives unless dominated earlier
        dominated = np.all(values[i] <= values, axis=1) & np.any(values[i] < values, axis=1)
        keep &= ~dominated
    return keep


def pareto_front(
    frame: pd.DataFrame,
    *,
    objectives: Sequence[str] = PARETO_OBJECTIVES,
    profile: str | None = "hyperbolic",
) -> pd.DataFrame:
    """The non-dominated rows over ``objectives`` (all minimised), sorted by the first one."""
    rows = _eligible(frame, profile, objectives)
    if rows.empty:
        return rows
    mask = pareto_mask(rows[list(objectives)].to_numpy(dtype=float))
    front = rows[mask]
    return front.sort_values([*objectives, "candidate"], kind="stable").reset_index(drop=True)
