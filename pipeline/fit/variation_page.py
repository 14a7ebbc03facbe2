"""The fit page's section on what predicts the rig: the per-strike estimates with the fitted
distribution of each variation term (``figures/variation.png``), the variation's table, the
twin's structural misfit on its training conditions and the held-out conditions' check."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from rigtwin.pipeline.fit.result import FitResult
from rigtwin.pipeline.report.page import embedded_figure, esc, table
from rigtwin.pipeline.storage.atomic import atomic_output

__all__ = ["predictive_html"]

_PANELS = (
    ("contact_stiffness_rel_std", "contact_stiffness_factor", "contact stiffness factor − "
     "its log's mean", 1.0),
    ("friction_rel_std", "friction_factor", "plate drag factor − its log's mean", 1.0),
    ("contact_offset_std_rad", "contact_offset_rad", "contact offset ε − its log's mean [mrad]",
     1e3),
)


def _deviations(strikes: list[dict[str, Any]], column: str, relative: bool) -> np.ndarray:
    by_log: dict[str, list[float]] = {}
    for s in strikes:
        by_log.setdefault(s["log"], []).append(float(s[column]))
    out = []
    for values in by_log.values():
        v = np.asarray(values, dtype=float)
        if np.isfinite(v).sum() < 2:
            continue
        mean = float(np.nanmean(v))
        out.extend(((v / mean - 1.0) if relative else (v - mean)).tolist())
    return np.asarray(out, dtype=float)


def _figure(predictive: dict[str, Any], path: Path) -> None:
    from matplotlib.figure import Figure  # only where a figure is drawn (the page's rule)

    strikes = predictive.get("variation_strikes", [])
    terms = predictive.get("variation", {})
    fig = Figure(figsize=(11.0, 3.2), dpi=110, layout="constrained")
    axes = fig.subplots(1, 3)
    for ax, (term, column, label, scale) in zip(axes, _PANELS, strict=True):
        d = _deviations(strikes, column, relative=term != "contact_offset_std_rad") * scale
        d = d[np.isfinite(d)]
        entry = terms.get(term, {})
        if len(d):
            ax.hist(d, bins=max(8, min(30, len(d) // 4)), density=True, color="#9db8d9",
                    label="per-strike estimates")
            sigma = float(entry.get("value") or math.nan) * scale
            err = float(entry.get("estimation_se", 0.0) or 0.0) * scale
            span = max(float(np.max(np.abs(d))), 1e-12)
            x = np.linspace(-span, span, 200)
            for s, style, name in ((math.hypot(sigma, err), "--", "variation + estimation error"),
                                   (sigma, "-", "the variation identified")):
                if math.isfinite(s) and s > 0:
                    ax.plot(x, np.exp(-0.5 * (x / s) ** 2) / (s * math.sqrt(2 * math.pi)),
                            style, color="#c0392b", label=name)
        ci = entry.get("ci95")
        ax.set_title(f"{term} = {float(entry.get('value') or math.nan):.3g}"
                     + (f" [{ci[0]:.3g}, {ci[1]:.3g}]" if ci else ""), fontsize=8)
        ax.set_xlabel(label, fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=6)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)


def _num(v: Any) -> str:
    return "" if v is None or not math.isfinite(float(v)) else f"{float(v):.4g}"


def _check_html(check: dict[str, Any]) -> str:
    rows = []
    for c in check["conditions"]:
        cond = f"{c['profile']} η={c['eta']:g}" + (
            "" if c["damping_nms_per_rad"] is None else f" c={c['damping_nms_per_rad']:g}")
        for stat, s in c["statistics"].items():
            own = s.get("twin_pi95")
            rows.append([esc(cond), str(c["n_strikes"]), esc(stat), _num(s["predicted"]),
                         f"[{_num(s['pi95'][0])}, {_num(s['pi95'][1])}]",
                         "" if not own else f"[{_num(own[0])}, {_num(own[1])}]",
                         _num(s["measured"]), "yes" if s["inside"] else "<b>no</b>"])
    return (f"<h3>Held-out conditions ({esc(', '.join(check['held_out']))})</h3>"
            f"<p>{esc(check['note'])}.</p>"
            + table(["condition", "strikes", "statistic", "predicted", "95 % PI",
                     "the twin's own 95 % interval", "measured", "inside"], rows, cls="num"))


def _discrepancy_html(discrepancy: dict[str, Any]) -> str:
    terms = discrepancy.get("statistics", {})
    rows = [[esc(stat), esc(t.get("scale", "")), _num(t.get("bias")), _num(t.get("bias_se")),
             _num(t.get("rel_std")), _num(t.get("rms_twin_std")), str(t.get("n_conditions", ""))]
            for stat, t in terms.items()]
    return ("<h3>The twin's structural misfit on the conditions it was fitted to</h3>"
            f"<p>{esc(discrepancy.get('method', ''))}.</p>"
            + table(["statistic", "scale", "common misfit b", "its standard error",
                     "scatter between conditions τ", "the twin's own (RMS)", "conditions"],
                    rows, cls="num"))


def predictive_html(result: FitResult, out: Path) -> str:
    """The section (module docstring); empty when the result has no variation."""
    predictive = result.predictive
    terms = predictive.get("variation")
    if not terms:
        return ""
    folder = out / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "variation.png"
    _figure(predictive, path)
    rows = [[esc(name), _num(t["value"]),
             "" if not t.get("ci95") else f"[{_num(t['ci95'][0])}, {_num(t['ci95'][1])}]",
             esc(t["unit"]), str(t.get("n_strikes", "")), _num(t.get("raw_std")),
             _num(t.get("estimation_se"))] for name, t in terms.items()]
    parts = ["<h2>Strike-to-strike variation</h2>",
             f"<p>{esc(predictive.get('variation_method', ''))}. The twin's model of it is "
             "<code>StrikeVariation</code>; <code>identified.toml</code> holds it as "
             "<code>[rig.variation]</code>.</p>",
             table(["term", "value", "95 % CI", "unit", "strikes", "spread of the estimates",
                    "their estimation error (RMS)"], rows, cls="num"),
             embedded_figure(path, out, alt="per-strike estimates", caption_html=(
                 "Per term: every strike's estimate less its log's mean (histogram), the "
                 "distribution fitted to them (dashed: the variation and the estimates' own "
                 "error) and the variation identified once that error is taken out (solid)."))]
    discrepancy = predictive.get("discrepancy")
    if discrepancy:
        parts.append(_discrepancy_html(discrepancy))
    check = predictive.get("prediction_check")
    if check:
        parts.append(_check_html(check))
    return "\n".join(parts)
