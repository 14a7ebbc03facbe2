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


_KIND_WORDS: Mapping[str, str] = {
    "published": "Table I's published constants",
    "derived": "the constants derived from its own hyperbolic runs",
    "both": "constants that are both Table I's and its own derived ones",
    "other": "constants that are neither Table I's nor derived from its own hyperbolic runs",
    "mixed": "several dampings per constant profile",
}
"""How :func:`describe` names each kind of constants, for a group of η."""


def describe(constants: pd.DataFrame, source: str) -> str | None:
    """One sentence on which constants ``source``'s constant-damping runs used, the η grouped
    by kind (``None`` when ``constants`` has no :data:`USED_COLUMNS` or no row of ``source``)."""
    if "constants_used" not in constants.columns:
        return None
    mine = constants[constants["source"] == source].sort_values("eta")
    if mine.empty:
        return None
    rows = [r for r in mine.itertuples(index=False) if str(r.constants_used) != "none"]
    if not rows:
        return f"{source}: {CONSTANTS_USED['none']}."
    kinds = {str(r.constants_used) for r in rows}
    if kinds <= {"published", "both"} or kinds <= {"derived", "both"}:
        # one kind, or one kind and η where it coincides with the other (η = 0: both are c0)
        label = next(iter(kinds - {"both"}), "both")
        return (f"{source}: the constant-damping runs used {CONSTANTS_USED[label]} "
                f"({_values(rows)}).")
    groups: dict[str, list[Any]] = {}
    for r in rows:
        zero = str(r.constants_used) == "both" and math.isclose(float(r.eta), 0.0, abs_tol=1e-12)
        groups.setdefault("c0" if zero else str(r.constants_used), []).append(r)
    parts = []
    for kind, group in sorted(groups.items(), key=lambda item: item[0] == "c0"):
        etas = _etas(group)
        if kind == "c0":  # at η = 0 every profile is c0: Table I's and derived alike
            parts.append(f"at η = 0, c0 = {_value(group[0].cp_run_nms_per_rad)} (Table I's and "
                         "its own alike)")
        elif kind == "mixed":
            parts.append(f"at η = {etas}, {_KIND_WORDS[kind]}")
        else:
            parts.append(f"at η = {etas}, {_KIND_WORDS.get(kind, kind)} (cp "
                         f"{', '.join(_value(r.cp_run_nms_per_rad) for r in group)}; cm "
                         f"{', '.join(_value(r.cm_run_nms_per_rad) for r in group)})")
    return f"{source}: the constant-damping runs used, {'; and '.join(parts)}."


def _etas(rows: Any) -> str:
    values = [f"{float(r.eta):g}" for r in rows]
    return values[0] if len(values) == 1 else ", ".join(values[:-1]) + " and " + values[-1]


def _values(rows: Any) -> str:
    """``η = 0.5: cp 1, cm 0.6; η = 1: cp 1.6, cm 0.9``."""
    return "; ".join(f"η = {float(r.eta):g}: cp {_value(r.cp_run_nms_per_rad)}, "
                     f"cm {_value(r.cm_run_nms_per_rad)}" for r in rows)


def _value(x: Any) -> str:
    v = float(x)
    return f"{v:g}" if math.isfinite(v) else "—"
