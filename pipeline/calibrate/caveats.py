"""What a calibration did not achieve, said before its result is offered for reuse.

Read from ``calibration.json``'s own document (:func:`caveats`), so the page, the document's
``"caveats"`` and ``calibrated.toml``'s header say the same:

- **wide bands**: per group, the targets met within a band wider than the effect the paper
  reports (:func:`holds_zero`: a twin in which the damping changed nothing would meet them too,
  so such a "met" says nothing about the effect);
- **the force reduction**: the α, β of the mean peak force (Table III), and whether the twin
  reaches them (met within their bands) — "not reproduced" when fewer than half are met;
- **identifiability**: which free parameters the targets do not pin (no standard error, or one
  beyond the identifiability rule);
- **restarts**: the free parameters on which the restarts ended far apart (more than a tenth of
  the bounds apart, in log space for a log-scaled parameter).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["NO_EFFECT_FRACTION", "RESTART_SPREAD", "band_text", "caveats", "holds_zero"]

RESTART_SPREAD = 0.1
"""Restarts disagree on a parameter when their ends lie more than this fraction of its bounds
apart."""

FORCE_REDUCTION = {("alpha", "peak_force", "mean"), ("beta", "peak_force", "mean")}
"""The targets that say whether the hyperbolic profile lowered the collision force."""


NO_EFFECT_FRACTION = 0.25
"""A paper value within this fraction of its band of 0 is read as "no change" (which a band
around it rightly holds); a larger one is an effect, and a band that reaches 0 from it cannot
tell the effect from none."""


def holds_zero(target: Mapping[str, Any]) -> bool:
    """Whether ``target``'s band is wider than the effect the paper reports: it reaches 0 from
    a paper value that is itself an effect (:data:`NO_EFFECT_FRACTION`), so a twin in which
    nothing changed would meet it."""
    value, band = target.get("value"), target.get("band")
    if value is None or band is None:
        return False
    size, band = abs(float(value)), float(band)
    return NO_EFFECT_FRACTION * band < size <= band


def _unit(target: Mapping[str, Any]) -> str:
    return "pp" if target.get("unit") == "%" else str(target.get("unit") or "")


def _g(value: float) -> str:
    return f"{value:.3g}".replace("-", "−")


def band_text(targets: Sequence[Mapping[str, Any]]) -> str:
    """``±40 pp`` or ``±10–50 pp``: the bands of ``targets`` (one unit assumed per group; mixed
    units are listed apart)."""
    by_unit: dict[str, list[float]] = {}
    for t in targets:
        if t.get("band") is not None:
            by_unit.setdefault(_unit(t), []).append(float(t["band"]))
    parts = []
    for unit, bands in by_unit.items():
        low, high = min(bands), max(bands)
        shown = _g(low) if math.isclose(low, high) else f"{_g(low)}–{_g(high)}"
        parts.append(f"±{shown} {unit}".rstrip())
    return ", ".join(parts)


def _wide_bands(doc: Mapping[str, Any]) -> list[str]:
    out = []
    for group in doc.get("groups", []):
        mine = [t for t in doc["targets"] if t["group"] == group["name"]]
        wide = [t for t in mine if t.get("met") and holds_zero(t)]
        if not wide:
            continue
        met = sum(bool(t.get("met")) for t in mine)
        all_wide = "all" if len(wide) == met else f"{len(wide)} of them"
        values = f"{_span([float(t['value']) for t in wide])} {wide[0].get('unit') or ''}"
        out.append(f"{group['name']}: {met} of {len(mine)} targets met, {all_wide} within "
                   f"bands of {band_text(wide)}, wider than the paper's values themselves "
                   f"({values.strip()}), so a twin in which the damping changed nothing would "
                   "meet them too")
    return out


def _force_reduction(doc: Mapping[str, Any]) -> list[str]:
    force = [t for t in doc["targets"]
             if (t.get("statistic"), t.get("quantity"), t.get("of")) in FORCE_REDUCTION]
    if not force:
        return []
    met = [t for t in force if t.get("met")]
    if len(met) == len(force):
        return []
    paper = [float(t["value"]) for t in force]
    twin = [float(t["calibrated"]) for t in force if t.get("calibrated") is not None]
    ratios = [float(t["calibrated"]) / float(t["value"]) for t in force
              if t.get("calibrated") is not None and t.get("value")]
    verdict = "is not reproduced" if 2 * len(met) < len(force) else "is only partly reproduced"
    text = (f"The force reduction {verdict}: the twin's α, β of the mean peak force are "
            f"{_span(twin)} % against the paper's {_span(paper)} % ({len(met)} of {len(force)} "
            f"met within ±{band_text(force).lstrip('±')})")
    if ratios:
        text += (f"; the calibrated twin gives {_span([100 * r for r in ratios], digits=0)} % "
                 "of the paper's reduction")
    return [text]


def _span(values: Sequence[float], digits: int = 1) -> str:
    if not values:
        return "—"
    low, high = min(values), max(values)

    def fmt(v: float) -> str:
        return f"{v:.{digits}f}".replace("-", "−")

    return fmt(low) if math.isclose(low, high) else f"{fmt(high)} to {fmt(low)}" if high < 0 \
        else f"{fmt(low)} to {fmt(high)}"


def _identifiability(doc: Mapping[str, Any]) -> list[str]:
    params = doc.get("parameters", [])
    loose = [p["name"] for p in params if not p.get("identifiable")]
    if not loose:
        return []
    if len(loose) == len(params):
        return [f"No parameter is identifiable: the targets pin none of the {len(params)} "
                "free parameters (each moves along a direction the targets barely see), so "
                "calibrated.toml is one of many parameter sets that fit about as well"]
    return [f"{len(loose)} of {len(params)} free parameters are not identifiable "
            f"({', '.join(loose)}): the targets do not pin them, so their calibrated values "
            "are one choice among many that fit about as well"]


def _restarts(doc: Mapping[str, Any]) -> list[str]:
    if len(doc.get("restarts", [])) < 2:
        return []
    apart = []
    for p in doc.get("parameters", []):
        found = [float(v) for v in p.get("restarts", [])]
        if len(found) < 2:
            continue
        low, high = float(p["low"]), float(p["high"])
        if p.get("log") and low > 0 and min(found) > 0:
            width = math.log(high / low)
            spread = math.log(max(found) / min(found))
        else:
            width, spread = high - low, max(found) - min(found)
        if width > 0 and spread > RESTART_SPREAD * width:
            apart.append((spread / width, p["name"], found))
    if not apart:
        return []
    apart.sort(reverse=True)
    shown = "; ".join(f"{name} {' against '.join(f'{v:.3g}' for v in found)}"
                      for _, name, found in apart[:3])
    more = f" and {len(apart) - 3} more" if len(apart) > 3 else ""
    return [f"The {len(doc['restarts'])} restarts disagree on {len(apart)} of "
            f"{len(doc['parameters'])} parameters ({shown}{more}): the search found different "
            "optima, and which one a run returns depends on its seed and budget"]


def caveats(doc: Mapping[str, Any]) -> list[str]:
    """What the calibration in ``doc`` (``calibration.json``'s document, without its
    ``caveats``) did not achieve, one sentence each (module docstring); empty when nothing."""
    return [*_force_reduction(doc), *_wide_bands(doc), *_identifiability(doc), *_restarts(doc)]
