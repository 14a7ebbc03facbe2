"""Which constants a source's constant-damping runs used: Table I's or its own derived ones.

The paper ran its constant profiles at Table I's measured ``cp``, ``cm`` for its simulation
(Table II, Fig. 4); ``rigtwin simulate --constants published`` does the same, ``--constants
derived`` runs the constants the model's own hyperbolic runs give (docs/rig.md). A report says
which, per ``source, eta``, from what the logs' metadata hold: the constant runs'
``damping_nms_per_rad`` beside Table I's values and beside the derived ``cp``, ``cm`` of the
same report (:func:`constants_used`; :func:`describe` for the page).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from rigtwin.pipeline.analysis.metrics import CONSTANT_DECIMALS

__all__ = ["CONSTANTS_USED", "USED_COLUMNS", "constants_used", "describe"]

USED_COLUMNS: tuple[str, ...] = ("cp_run_nms_per_rad", "cm_run_nms_per_rad", "constants_used")
"""Columns the report adds to ``constants.csv``: the damping the source's peak- and
medium-constant runs at that η used (their logs' ``damping_nms_per_rad``; empty where there is
none, or several), and where it came from (:data:`CONSTANTS_USED`). ``comparison.csv`` gets
``constants_used`` too, per ``source, eta``."""

CONSTANTS_USED: Mapping[str, str] = {
    "published": "Table I's published constants",
    "derived": "the constants derived from its own hyperbolic runs",
    "both": "Table I's constants, which its own hyperbolic runs give too",
    "other": "constants that are neither Table I's nor derived from its hyperbolic runs",
    "mixed": "several dampings per profile",
    "none": "no constant-damping runs",
}
"""The values of ``constants_used`` and what each says. ``both``: Table I's and the derived
constants agree (at η = 0 both are ``c0``)."""

_DERIVED_TOLERANCE = 0.5 * 10.0**-CONSTANT_DECIMALS + 1e-9
"""How far a run's damping may be from a derived constant and still be it: ``rigtwin simulate``
rounds derived constants to ``CONSTANT_DECIMALS`` decimals before it runs them."""


def constants_used(constants: pd.DataFrame, trials: pd.DataFrame) -> pd.DataFrame:
    """Table I (``constants``, :data:`rigtwin.pipeline.analysis.metrics.CONSTANTS_COLUMNS`) with
    :data:`USED_COLUMNS` added from the source's constant-damping ``trials`` at each η."""
    out = constants.copy()
    cp_run, cm_run, used = [], [], []
    for row in constants.itertuples(index=False):
        at = trials[(trials["source"] == row.source)
                    & np.isclose(trials["eta"].astype(float), float(row.eta))]
        runs: dict[str, float] = {}
        mixed = False
        for profile in ("peak_constant", "medium_constant"):
            values = sorted({float(v) for v in at.loc[at["profile"] == profile,
                                                       "damping_nms_per_rad"].dropna()})
            mixed |= len(values) > 1
            if len(values) == 1:
                runs[profile] = values[0]
        cp_run.append(math.nan if mixed else runs.get("peak_constant", math.nan))
        cm_run.append(math.nan if mixed else runs.get("medium_constant", math.nan))
        used.append("mixed" if mixed else _origin(row, runs))
    out["cp_run_nms_per_rad"] = pd.Series(cp_run, index=out.index, dtype=float)
    out["cm_run_nms_per_rad"] = pd.Series(cm_run, index=out.index, dtype=float)
    out["constants_used"] = pd.Series(used, index=out.index, dtype=object)
    return out


def _origin(row: Any, runs: Mapping[str, float]) -> str:
    """``published``, ``derived``, ``both``, ``other`` or ``none`` for one row of Table I."""
    if not runs:
        return "none"
    published = {"peak_constant": float(row.paper_cp_nms_per_rad),
                 "medium_constant": float(row.paper_cm_nms_per_rad)}
    derived = {"peak_constant": float(row.cp_nms_per_rad),
               "medium_constant": float(row.cm_nms_per_rad)}
    is_published = all(math.isclose(v, published[p], abs_tol=1e-9) for p, v in runs.items())
    is_derived = all(abs(v - derived[p]) <= _DERIVED_TOLERANCE for p, v in runs.items())
    if is_published and is_derived:
        return "both"
    if is_published:
        return "published"
    return "derived" if is_derived else "other"


def describe(constants: pd.DataFrame, source: str) -> str | None:
    """One sentence on which constants ``source``'s constant-damping runs used (``None`` when
    ``constants`` has no :data:`USED_COLUMNS` or no row of ``source``)."""
    if "constants_used" not in constants.columns:
        return None
    mine = constants[constants["source"] == source].sort_values("eta")
    if mine.empty:
        return None
    labels = {str(v) for v in mine["constants_used"]} - {"none"}
    if not labels:
        return f"{source}: {CONSTANTS_USED['none']}."
    values = "; ".join(
        f"η = {float(r.eta):g}: cp {_value(r.cp_run_nms_per_rad)}, "
        f"cm {_value(r.cm_run_nms_per_rad)}"
        for r in mine.itertuples(index=False) if str(r.constants_used) != "none")
    for label in ("published", "derived"):
        if labels <= {label, "both"} and label in labels:
            return f"{source}: the constant-damping runs used {CONSTANTS_USED[label]} ({values})."
    if labels == {"both"}:
        return f"{source}: the constant-damping runs used {CONSTANTS_USED['both']} ({values})."
    per_eta = "; ".join(f"η = {float(r.eta):g}: {r.constants_used}"
                        for r in mine.itertuples(index=False))
    return (f"{source}: the constant-damping runs used different kinds of constants "
            f"({per_eta}; {values}).")


def _value(x: Any) -> str:
    v = float(x)
    return f"{v:g}" if math.isfinite(v) else "—"
