"""The report's verdict: did the hyperbolic profile lower the collision force, its variability
and ``Cvr``, per source and η, and how does that compare with the paper?

Read from ``comparison.csv`` with the page's own significance rule (:func:`direction`): a ratio
α (against cm) or β (against cp) is a *reduction* when its bootstrap 95 % interval excludes 0
and the ratio is negative, an *increase* when it excludes 0 and the ratio is positive, and *no
significant change* when the interval spans 0. The paper's numbers (Tables III and IV, its
experiment) are all reductions; they are counted against the same comparisons.

At η = 0 the three profiles are the same damping (cp = cm = c0), so its comparisons are left out
of the verdict and shown as the noise level instead. Every count is said beside the number of
intervals it comes from, with the multiple-comparison caveat: of ``N`` separate 95 % intervals,
about ``N/20`` exclude 0 by chance alone.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from rigtwin.pipeline.report.paper_tables import PAPER_TABLE_III, PAPER_TABLE_IV

__all__ = [
    "METRICS",
    "Finding",
    "Verdict",
    "direction",
    "findings",
    "verdict",
]

Direction = Literal["lowered", "raised", "unchanged", "unknown"]

METRICS: tuple[tuple[str, str, str], ...] = (
    ("peak_force", "mean", "the peak force"),
    ("peak_force", "std", "its variability"),
    ("cvr", "value", "Cvr"),
)
"""The three numbers that answer the paper's question: (quantity, statistic, words)."""

RATIOS: tuple[tuple[str, str], ...] = (("alpha", "cm"), ("beta", "cp"))
"""α compares the hyperbolic profile with the medium constant cm, β with the peak constant cp."""

_PAPER = {**PAPER_TABLE_III, **PAPER_TABLE_IV}


def direction(value: float, low: float, high: float, significant: bool) -> Direction:
    """The page's rule: ``unknown`` without an interval, ``unchanged`` when it spans 0, else
    the sign of the ratio (``lowered`` for a reduction)."""
    if not (math.isfinite(low) and math.isfinite(high)) or not math.isfinite(value):
        return "unknown"
    if not significant:
        return "unchanged"
    return "lowered" if value < 0 else "raised"


@dataclass(frozen=True, kw_only=True)
class Finding:
    """One α or β of one source at one η."""

    source: str
    eta: float
    quantity: str
    statistic: str
    ratio: str
    """``alpha`` (against cm) or ``beta`` (against cp)."""
    value_pct: float
    low_pct: float
    high_pct: float
    direction: Direction
    paper_pct: float | None
    """The paper's number for the same comparison (Tables III/IV), if it gives one."""

    @property
    def against(self) -> str:
        return dict(RATIOS)[self.ratio]

    def short(self) -> str:
        """``η = 1 against cp: −5.1 %``."""
        return f"η = {self.eta:g} against {self.against}: {_signed(self.value_pct)} %"

    def words(self) -> str:
        """``at η = 1 against cp (−5.1 %)``."""
        return f"at η = {self.eta:g} against {self.against} ({_signed(self.value_pct)} %)"


def _signed(value: float) -> str:
    text = f"{value:+.1f}".replace("-", "−")
    return "0.0" if text in ("+0.0", "−0.0") else text


def _paper(eta: float, quantity: str, statistic: str, ratio: str) -> float | None:
    for (e, q, s), (alpha, beta) in _PAPER.items():
        if math.isclose(e, eta, abs_tol=1e-9) and q == quantity and s == statistic:
            return alpha if ratio == "alpha" else beta
    return None


def findings(comparison: pd.DataFrame, source: str) -> list[Finding]:
    """Every α, β of :data:`METRICS` of ``source`` in ``comparison`` (η = 0 included)."""
    mine = comparison[comparison["source"] == source]
    out = []
    for row in mine.itertuples(index=False):
        if not any(row.quantity == q and row.statistic == s for q, s, _ in METRICS):
            continue
        for ratio, _ in RATIOS:
            value = float(getattr(row, f"{ratio}_pct"))
            low = float(getattr(row, f"{ratio}_ci95_low", math.nan))
            high = float(getattr(row, f"{ratio}_ci95_high", math.nan))
            significant = bool(getattr(row, f"{ratio}_significant", False))
            out.append(Finding(
                source=source, eta=float(row.eta), quantity=str(row.quantity),
                statistic=str(row.statistic), ratio=ratio, value_pct=value, low_pct=low,
                high_pct=high, direction=direction(value, low, high, significant),
                paper_pct=_paper(float(row.eta), str(row.quantity), str(row.statistic), ratio)))
    return sorted(out, key=lambda f: (f.eta, _metric_index(f), f.ratio))


def _metric_index(f: Finding) -> int:
    for i, (q, s, _) in enumerate(METRICS):
        if f.quantity == q and f.statistic == s:
            return i
    return len(METRICS)


def _where(source: str) -> str:
    return {"hardware": "On the hardware", "twin": "In the twin"}.get(source, f"In {source}")


def _list(items: Sequence[str]) -> str:
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def _etas(values: Sequence[float]) -> str:
    return _list([f"{e:g}" for e in sorted(set(values))])


@dataclass(frozen=True, kw_only=True)
class Verdict:
    """The verdict of a report: sentences to quote, and the findings behind them."""

    lead: str
    """The answer in one sentence: per source, and the paper's."""
    sentences: tuple[str, ...]
    """The answer, per source and against the paper."""
    caveat: str
    """How many intervals the counts come from, and what chance alone gives."""
    by_source: Mapping[str, tuple[Finding, ...]]
    """Per source, its findings at η > 0 (the verdict's)."""
    noise: Mapping[str, tuple[Finding, ...]]
    """Per source, its findings at η = 0 (the same damping three times: the noise level)."""


def _source_sentence(source: str, found: Sequence[Finding]) -> str:
    """One sentence on one source: of its comparisons at η > 0, how many lowered each metric."""
    known = [f for f in found if f.direction != "unknown"]
    etas = _etas([f.eta for f in found])
    if not known:
        return (f"{_where(source)} (η = {etas}) there are no bootstrap intervals, so no "
                "difference can be called significant (--bootstrap 0, or too few collisions).")
    counts, sizes = [], []
    for quantity, statistic, words in METRICS:
        mine = [f for f in known if f.quantity == quantity and f.statistic == statistic]
        lowered = [f for f in mine if f.direction == "lowered"]
        detail = (f" ({'; '.join(f.short() for f in lowered)})" if 0 < len(lowered) <= 2
                  else "")
        counts.append((words, len(lowered), len(mine), detail))
        sizes.append(len(mine))
    if len(set(sizes)) == 1:
        lowered_text = _list([f"{words} in {k}{detail}" for words, k, _, detail in counts])
        text = (f"{_where(source)}, of {sizes[0]} comparisons each (η = {etas}; against cm and "
                f"against cp), the hyperbolic profile significantly lowered {lowered_text}")
    else:
        lowered_text = _list([f"{words} in {k} of {n}{detail}" for words, k, n, detail in counts])
        text = (f"{_where(source)} (η = {etas}; against cm and against cp), the hyperbolic "
                f"profile significantly lowered {lowered_text} comparisons")
    raised = [f for f in known if f.direction == "raised"]
    if raised:
        shown = [f"{_metric_words(f)} {f.words()}" for f in raised[:4]]
        if len(raised) > 4:
            shown.append(f"{len(raised) - 4} more")
        text += f", and significantly raised {_list(shown)}"
    unchanged = sum(f.direction == "unchanged" for f in known)
    if unchanged == len(known):
        text += "; every interval spans 0"
    elif unchanged:
        text += f"; the other {unchanged} intervals span 0"
    return text + "."


def _metric_words(f: Finding) -> str:
    for q, s, words in METRICS:
        if f.quantity == q and f.statistic == s:
            return "the peak force's variability" if words == "its variability" else words
    return f.quantity


def _paper_sentence(by_source: Mapping[str, Sequence[Finding]]) -> str:
    """How the sources compare with the paper's experiment (Tables III/IV)."""
    paper = [f for found in by_source.values() for f in found if f.paper_pct is not None]
    if not paper:
        return ""
    ranges = []
    for quantity, statistic, words in METRICS:
        values = sorted({round(float(f.paper_pct), 3) for f in paper  # type: ignore[arg-type]
                         if f.quantity == quantity and f.statistic == statistic})
        if values:
            ranges.append(f"{words} by {_pct_range(values)} %")
    etas = _etas([f.eta for f in paper])
    n_paper = len({(f.eta, f.quantity, f.statistic, f.ratio) for f in paper})
    n_reduced = len({(f.eta, f.quantity, f.statistic, f.ratio) for f in paper
                     if (f.paper_pct or 0.0) < 0})
    reproduced = []
    for source, found in by_source.items():
        mine = [f for f in found if f.paper_pct is not None and f.paper_pct < 0]
        hits = sum(f.direction == "lowered" for f in mine)
        if mine:
            reproduced.append((_the(source), hits, len(mine)))
    reductions = ("a reduction in all" if n_reduced == n_paper
                  else f"a reduction in {n_reduced} of")
    text = (f"The paper's experiment (Tables III and IV, η = {etas}) reports {reductions} "
            f"{n_paper} of these comparisons, {_list(ranges)}")
    if reproduced:
        first, hits, n = reproduced[0]
        shown = [f"{first} shows {hits} of its {n} as significant reductions",
                 *(f"{who} {k} of {m}" for who, k, m in reproduced[1:])]
        text += "; here " + _list(shown)
    return text + "."


def _the(source: str) -> str:
    return {"hardware": "the hardware", "twin": "the twin"}.get(source, source)


def _pct_range(values: Sequence[float]) -> str:
    low, high = min(values), max(values)
    if math.isclose(low, high):
        return _signed(low)
    return f"{_signed(high)} to {_signed(low)}"


def _caveat(by_source: Mapping[str, Sequence[Finding]],
            noise: Mapping[str, Sequence[Finding]]) -> str:
    counted = [f for found in by_source.values() for f in found if f.direction != "unknown"]
    if not counted:
        return ""
    n = len(counted)
    significant = sum(f.direction in ("lowered", "raised") for f in counted)
    text = (f"Read the counts with care: they come from {n} separate 95 % intervals, of which "
            f"{significant} exclude 0; chance alone would make about {0.05 * n:.1f} of them "
            "exclude 0 even if the profile made no difference, so a single significant result "
            "is weak evidence, and a pattern across η and both constants is what would count.")
    checks = [f for found in noise.values() for f in found if f.direction != "unknown"]
    if checks:
        marked = sum(f.direction in ("lowered", "raised") for f in checks)
        text += (f" At η = 0, where the three profiles are the same damping, {marked} of "
                 f"{len(checks)} intervals exclude 0: the noise level.")
    return text


def _tally(found: Sequence[Finding]) -> str:
    """``no consistent reduction (2 significant reductions and 2 increases in 18
    comparisons)`` and the like, for one source's findings."""
    known = [f for f in found if f.direction != "unknown"]
    n = len(known)
    low = sum(f.direction == "lowered" for f in known)
    up = sum(f.direction == "raised" for f in known)
    if n == 0:
        return "no bootstrap intervals to judge by"
    if low == n:
        return f"a significant reduction in all {n} comparisons"
    if low == 0 and up == 0:
        return f"no significant reduction in any of {n} comparisons"
    if up == 0 and 2 * low >= n:
        return f"significant reductions in {low} of {n} comparisons, no increase"
    increases = f" and {up} significant increase{'s' if up != 1 else ''}" if up else ""
    return (f"no consistent reduction ({low} significant reduction{'s' if low != 1 else ''}"
            f"{increases} in {n} comparisons)")


def _lead(by_source: Mapping[str, Sequence[Finding]]) -> str:
    parts = [f"{_where(source).lower() if i else _where(source)}: {_tally(found)}"
             for i, (source, found) in enumerate(by_source.items())]
    paper = {(f.eta, f.quantity, f.statistic, f.ratio): f.paper_pct
             for found in by_source.values() for f in found if f.paper_pct is not None}
    if paper:
        reduced = sum(v < 0 for v in paper.values() if v is not None)
        parts.append("the paper's experiment: " + (
            f"a reduction in all {len(paper)}" if reduced == len(paper)
            else f"a reduction in {reduced} of {len(paper)}"))
    names = _list([words for _, _, words in METRICS])
    return (f"Did the hyperbolic profile lower {names} against the constant profiles? "
            + "; ".join(parts) + ".")


def verdict(comparison: pd.DataFrame, sources: Sequence[str]) -> Verdict:
    """The verdict of ``comparison`` (with the report's CI columns) for ``sources``, in order."""
    by_source: dict[str, tuple[Finding, ...]] = {}
    noise: dict[str, tuple[Finding, ...]] = {}
    for source in sources:
        found = findings(comparison, source)
        zero = np.isclose([f.eta for f in found], 0.0) if found else np.array([], dtype=bool)
        noise[source] = tuple(f for f, z in zip(found, zero, strict=True) if z)
        active = tuple(f for f, z in zip(found, zero, strict=True) if not z)
        if active:
            by_source[source] = active
    sentences = [_source_sentence(s, f) for s, f in by_source.items()]
    if not sentences:
        lead = ("No verdict on the damping: the runs hold no hyperbolic and constant conditions "
                "at the same η > 0, where the profiles differ.")
    else:
        lead = _lead(by_source)
        paper = _paper_sentence(by_source)
        if paper:
            sentences.append(paper)
    return Verdict(lead=lead, sentences=tuple(sentences), caveat=_caveat(by_source, noise),
                   by_source=by_source, noise=noise)
