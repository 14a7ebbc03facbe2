"""Decisions taken at a threshold, made so that the last bits of a float cannot flip them.

Identification decides by thresholds: which structures are within noise of the best, which is
best, which loop grid point wins, which parameters are identifiable, whether the twin is adequate.
The numbers compared come from numpy reductions and transcendental kernels whose last bits differ
between SIMD levels and BLAS builds, so a value that sits *on* a threshold (two structures with
identical scores, a parameter held at the same value by two fits) would go either way from one
host to the next. Each decision therefore:

- snaps: a value within :data:`SNAP` (relative to the quantity's own scale) of the threshold
  counts as on it, and "on it" is decided one documented way (:func:`at_most`, :func:`lowest`).
  A perturbation of the inputs by 1e-12 relative moves the value by about 1e-12 of its scale,
  far inside the snap, so the answer stays the same;
- reports: a value within :data:`EDGE` of the threshold (a thousand times the snap) is on a
  knife edge, and the decision says so (``identification.json``'s ``"knife_edges"``: what was
  decided, the value, the threshold and the answer taken), rather than flipping silently.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

__all__ = ["EDGE", "SNAP", "KnifeEdges", "at_most", "lowest", "merged"]

SNAP = 1e-9
"""Relative to a quantity's scale: closer than this to a threshold counts as on it."""
EDGE = 1e-6
"""Relative to a quantity's scale: closer than this to a threshold is reported as a knife edge."""

T = TypeVar("T")
KnifeEdges = list[dict[str, Any]]


def _scale(value: float, threshold: float, scale: float | None) -> float:
    s = abs(scale) if scale is not None else max(abs(value), abs(threshold))
    return s if s > 0 and math.isfinite(s) else 1e-300


def at_most(value: float, threshold: float, *, what: str, scale: float | None = None,
            edges: KnifeEdges | None = None) -> bool:
    """``value ≤ threshold``, a value within :data:`SNAP` ·scale above it counting as on it
    (so true); ``scale`` defaults to the larger magnitude of the two. A value within
    :data:`EDGE` ·scale of the threshold is appended to ``edges`` with ``what``."""
    s = _scale(value, threshold, scale)
    answer = bool(value <= threshold + SNAP * s)
    if edges is not None and abs(value - threshold) <= EDGE * s:
        edges.append({"decision": what, "value": float(value), "threshold": float(threshold),
                      "margin": float(EDGE * s), "answer": answer})
    return answer


def lowest(items: Sequence[T], key: Callable[[T], float], *, what: str,
           name: Callable[[T], str] = str, scale: float | None = None,
           edges: KnifeEdges | None = None) -> T:
    """The item of lowest ``key``; items whose key is within :data:`SNAP` ·scale of the lowest
    tie, and the tie goes to the first of them in ``items`` (the order is the tie-break rule:
    simplest first). Items within :data:`EDGE` ·scale of the winner are reported in ``edges``."""
    if not items:
        raise ValueError("lowest() of no items")
    keys = [float(key(it)) for it in items]
    finite = [k for k in keys if math.isfinite(k)]
    best = min(finite) if finite else keys[0]
    s = _scale(best, best, scale if scale is not None else
               max((abs(k) for k in finite), default=1.0))
    chosen = next(i for i, k in enumerate(keys) if k <= best + SNAP * s or not finite)
    close = [i for i, k in enumerate(keys) if i != chosen and abs(k - keys[chosen]) <= EDGE * s]
    if edges is not None and close:
        edges.append({"decision": what, "value": keys[chosen],
                      "threshold": min(keys[i] for i in close), "margin": float(EDGE * s),
                      "answer": name(items[chosen]),
                      "tied_with": [name(items[i]) for i in close]})
    return items[chosen]


def merged(*groups: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None) -> KnifeEdges:
    """Every knife edge of ``groups`` (lists of them, or mappings holding ``"knife_edges"``)."""
    out: KnifeEdges = []
    for g in groups:
        if g is None:
            continue
        items = g.get("knife_edges", []) if isinstance(g, Mapping) else g
        out.extend(dict(e) for e in items)
    return out
