"""``rigtwin predict``'s page: ``OUT/index.html`` and ``OUT/figures/predictions.png``.

Per statistic one panel: each condition's prediction with its 95 % prediction interval, and what
the dataset measured where it holds the condition; below, the same as a table.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from rigtwin.pipeline.fit.prediction import STATISTICS, Prediction
from rigtwin.pipeline.report.page import embedded_figure, esc, render_page, table
from rigtwin.pipeline.storage.atomic import atomic_output

__all__ = ["write_page"]

_DPI = 110
_LABELS = {
    "peak_force_mean_n": "mean peak force [N]",
    "peak_force_std_n": "std of peak force [N]",
    "cv_force": "cv of peak force",
    "cv_velocity": "cv of peak velocity",
    "cv_displacement": "cv of peak displacement",
    "cvr": "Cvr (eq. 9)",
    "rms_power_mean_w": "mean RMS power [W]",
}


def _condition_label(row: pd.Series) -> str:
    short = {"hyperbolic": "h", "peak_constant": "cp", "medium_constant": "cm"}
    d = float(row["damping_nms_per_rad"])
    return (f"{short.get(str(row['profile']), row['profile'])} η={float(row['eta']):g}"
            + ("" if not math.isfinite(d) else f" c={d:g}"))


def _figure(rows: pd.DataFrame, path: Path) -> None:
    stats = list(STATISTICS)
    n_cond = len(rows) // len(stats)
    fig = Figure(figsize=(11.0, 2.2 * len(stats) / 2 + 1.5), dpi=_DPI, layout="constrained")
    axes = fig.subplots(math.ceil(len(stats) / 2), 2, squeeze=False).ravel()
    for ax, stat in zip(axes, stats, strict=False):
        sel = rows[rows["statistic"] == stat].reset_index(drop=True)
        x = range(len(sel))
        pred = sel["predicted"].to_numpy(dtype=float)
        lo = sel["pi95_low"].to_numpy(dtype=float)
        hi = sel["pi95_high"].to_numpy(dtype=float)
        ax.errorbar(list(x), pred, yerr=[pred - lo, hi - pred], fmt="o", color="#1f5fa8",
                    capsize=3, label="predicted, 95 % PI")
        meas = sel["measured"].to_numpy(dtype=float)
        ax.plot(list(x), meas, "x", color="#c0392b", markersize=8, label="measured")
        ax.set_title(_LABELS[stat], fontsize=9)
        ax.set_xticks(list(x))
        ax.set_xticklabels([_condition_label(r) for _, r in sel.iterrows()],
                           rotation=60 if n_cond > 4 else 0, fontsize=7, ha="right")
        ax.tick_params(axis="y", labelsize=7)
    for ax in axes[len(stats):]:
        ax.set_axis_off()
    axes[0].legend(fontsize=7)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=_DPI)


def _fmt(v: float) -> str:
    return "" if not math.isfinite(v) else f"{v:.4g}"


def write_page(out: Path, rows: pd.DataFrame, prediction: Prediction, *, identified: Path,
               campaign: Path, dataset: Path | None, grid: str | None) -> Path:
    """Write ``out/index.html`` (module docstring); return its path."""
    folder = out / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    fig_path = folder / "predictions.png"
    _figure(rows, fig_path)
    cells = []
    for _, r in rows.iterrows():
        meas = float(r["measured"])
        inside = ("" if not math.isfinite(meas) else
                  ("yes" if float(r["pi95_low"]) <= meas <= float(r["pi95_high"]) else
                   "<b>no</b>"))
        cells.append([esc(_condition_label(r)), esc(r["statistic"]), _fmt(float(r["predicted"])),
                      f"[{_fmt(float(r['pi95_low']))}, {_fmt(float(r['pi95_high']))}]",
                      _fmt(meas), str(int(r["n_measured"])) if math.isfinite(meas) else "",
                      inside])
    n_meas = int((rows["measured"].notna()).sum())
    source = (f"conditions of <code>{esc(campaign)}</code>" if grid is None
              else f"designs of the grid <code>{esc(grid)}</code> (each with its derived "
                   "constants, Table I procedure, from each drawn twin's own strikes)")
    body = f"""<p>What {prediction.n_strikes} new strikes per condition will measure on the rig,
predicted on the twin identified in <code>{esc(identified)}</code> for the {source}:
{prediction.n_draws} twins drawn (parameters from the fit's covariance, the strike-to-strike
variation's standard deviations from their intervals), {prediction.n_strikes} strikes each drawn
from the identified variation. The interval is a 95 % <b>prediction</b> interval for the
statistic of {prediction.n_strikes} new strikes: it holds the parameters' uncertainty, the
variation, the sampling of {prediction.n_strikes} strikes and the twin's structural misfit on the
conditions it was fitted to (identification.json's "discrepancy": the prediction corrected by its
common part, the interval widened by its scatter; docs/rig.md). Measured: what the dataset
<code>{esc(dataset) if dataset is not None else 'none'}</code> holds for the condition
({n_meas} of {len(rows)} rows), by the same definitions (docs/metrics.md); its number of
strikes may differ from {prediction.n_strikes}.</p>
{embedded_figure(fig_path, out, alt="predictions", caption_html="Per statistic: each "
                 "condition's prediction and 95 % prediction interval (blue), the measured "
                 "value where the dataset has the condition (red ×).")}
<h2>Every prediction</h2>
{table(["condition", "statistic", "predicted", "95 % PI", "measured", "n", "inside"], cells,
       cls="num")}
<p>The same rows: <code>predictions.csv</code>; the settings and every row with its measured
value: <code>predict.json</code>.</p>"""
    doc = render_page(title="Predicted statistics of conditions", subtitle="rigtwin predict",
                      body=body)
    page = out / "index.html"
    with atomic_output(page) as tmp:
        tmp.write_text(doc, encoding="utf-8")
    return page
