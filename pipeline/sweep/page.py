"""The sweep's page: ``index.html`` and ``figures/*.png`` in the sweep's ``--out`` folder.

The first screen answers what a lab asks before it builds a damper: how many designs the rig can
test at all (peak force within the load cell's range), the feasible design of smallest ``Cvr``
(paper eq. 9) with its bootstrap 95 % interval, and how many designs the sweep cannot tell apart
from it (``rigtwin.pipeline.sweep.analysis``). Below: the optimum beside its derived constants,
the indistinguishable designs, the Pareto front over the objectives that differ beyond their
noise (and which were dropped), every design with the infeasible ones greyed, and figures: ``Cvr``
against the largest peak force and against RMS power, and for every pair of swept parameters
heat maps through the optimum (the other parameters held at its values; with one swept parameter,
curves of the three profiles). Where no design is feasible the slices go through the design of
smallest ``Cvr`` regardless of force, and the page says so.

The page is built on rigtwin's one HTML base (``rigtwin.pipeline.report.page``: escaping, the
stylesheet, the skeleton); the sweep adds only the rules of :data:`CSS` (scrolling tables, greyed
infeasible rows). Figures are drawn on matplotlib's Agg canvas (``Figure``, no pyplot: no global
state) and saved atomically, as the page is.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.ticker import MaxNLocator

from rigtwin.pipeline.report.page import esc, render_page, table
from rigtwin.pipeline.storage.atomic import atomic_output
from rigtwin.pipeline.sweep.analysis import (
    INDISTINGUISHABLE_METHOD,
    SweepAnalysis,
    on_edge,
)
from rigtwin.pipeline.sweep.grid import AXES, GridSpec
from rigtwin.twin.params import RigParams

__all__ = ["COLUMN_LABELS", "CSS", "Drawn", "draw_figures", "on_edge", "write_page"]

Drawn = tuple[str, Figure, str]
"""A figure of the page: its file name under ``figures/``, the figure, its caption."""

COLUMN_LABELS: dict[str, str] = {
    "candidate": "design",
    "eta": "η [1/rad]",
    "c0_nms_per_rad": "c0 [N·m·s/rad]",
    "cmax_nms_per_rad": "cmax [N·m·s/rad]",
    "amplitude_rad": "amplitude A [rad]",
    "frequency_hz": "frequency f [Hz]",
    "profile": "profile",
    "damping_nms_per_rad": "constant c [N·m·s/rad]",
    "n": "n [strikes]",
    "status": "feasible?",
    "peak_force_mean": "peak force, mean [N]",
    "peak_force_std": "peak force, std [N]",
    "peak_force_max": "peak force, max [N]",
    "design_peak_force_max": "peak force, max of all profiles [N]",
    "peak_displacement_mean": "peak displacement, mean [rad]",
    "peak_velocity_mean": "peak velocity, mean [rad/s]",
    "rms_power_mean": "RMS power, mean [W]",
    "cvr": "Cvr [1]",
    "cvr_ci95": "Cvr, 95 % CI [1]",
    "cvr_diff_ci95": "Cvr − best's, 95 % CI [1]",
    "cvr_pi95": "Cvr, 95 % prediction interval [1]",
    "peak_force_pi95": "peak force, mean, 95 % prediction interval [N]",
    "design_peak_force_pi95_high": "upper end of the peak-force prediction intervals, max of "
                                   "all profiles [N]",
    "spread": "spread over feasible designs",
    "noise_se": "noise (median bootstrap SE)",
}
"""Table header of each column, with its unit (``[1]``: dimensionless)."""

_UNITS = {"peak_force_mean": " N", "cvr": "", "rms_power_mean": " W"}
_PARAMS = tuple(a.column for a in AXES)
_OPTIMUM_COLUMNS = ("profile", "damping_nms_per_rad", "n", "peak_force_mean", "peak_force_std",
                    "peak_force_max", "peak_displacement_mean", "peak_velocity_mean",
                    "rms_power_mean", "cvr", "cvr_ci95")
_VERDICT_COLUMNS = ("design_peak_force_max", "n", "peak_force_mean", "rms_power_mean", "cvr",
                    "cvr_ci95", "cvr_diff_ci95")
_PROFILE_STYLE = {"hyperbolic": "C0", "medium_constant": "C1", "peak_constant": "C2"}
_PROFILE_LABEL = {"hyperbolic": "hyperbolic ch", "medium_constant": "medium constant cm",
                  "peak_constant": "peak constant cp"}
_MAX_ROWS = 500  # rows of one table on the page; designs.csv holds every design
_DPI = 90
_INFEASIBLE = "#bbbbbb"
_LIMIT = "#c0392b"
"""The force limit: red dashed, in every figure."""
_MARKED = "#555555"
"""The marked design (the optimum, or the smallest Cvr): grey dotted, never like the limit."""

CSS = """
.scroll{max-width:100%}.tall{max-height:32em;overflow-y:auto}.scroll table{margin:0}
.scroll th{white-space:normal;vertical-align:bottom;max-width:11em}.scroll td{white-space:nowrap}
tr.infeasible td{color:#999;background:#f7f7f7}
.optimum.warning{background:#fbeeee}
"""
"""The sweep's rules beside the base's stylesheet (``rigtwin.pipeline.report.page.CSS``): tables
scroll in their box, headers wrap, infeasible rows are grey."""


# ---------------------------------------------------------------- tables


def _fmt(value: Any) -> str:
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, float | np.floating):
        return "" if math.isnan(value) else f"{value:.4g}"
    return esc(value)


def _interval(row: Mapping[str, Any], prefix: str) -> str:
    low, high = float(row[f"{prefix}_low"]), float(row[f"{prefix}_high"])
    if not (math.isfinite(low) and math.isfinite(high)):
        return ""
    return f"{low:.4g} – {high:.4g}"


def _cell(row: Mapping[str, Any], column: str) -> str:
    if column == "cvr_diff_ci95" and row.get("is_best"):
        return "(the best)"
    if column in ("cvr_ci95", "cvr_diff_ci95", "cvr_pi95", "peak_force_pi95"):
        return _interval(row, column)
    if column == "status" and row.get("pi_checked") and not row.get("pi_feasible"):
        return "no: force prediction interval"
    if column == "status":
        return {"feasible": "yes", "infeasible": "no: force", "unmeasured": "unmeasured"}.get(
            str(row[column]), _fmt(row[column]))
    return _fmt(row[column])


def _table(frame: pd.DataFrame, columns: Sequence[str], *, tall: bool = False,
           best: pd.Series | None = None) -> str:
    """An HTML table in a box that scrolls (infeasible rows greyed), at most :data:`_MAX_ROWS`;
    the row of design ``best`` says so instead of its (zero) difference to itself."""
    if best is not None:
        frame = frame.assign(is_best=frame["candidate"] == best["candidate"])
    cols = [c for c in columns
            if c in frame.columns or f"{c}_low" in frame.columns]
    head = "".join(f"<th>{esc(COLUMN_LABELS.get(c, c))}</th>" for c in cols)
    body = []
    for row in frame.head(_MAX_ROWS).to_dict("records"):
        grey = "" if bool(row.get("feasible", True)) else ' class="infeasible"'
        body.append(f"<tr{grey}>" + "".join(f"<td>{_cell(row, c)}</td>" for c in cols)
                    + "</tr>")
    more = (f"<p>{len(frame) - _MAX_ROWS} more rows in <code>designs.csv</code>.</p>"
            if len(frame) > _MAX_ROWS else "")
    box = "scroll tall" if tall else "scroll"
    return (f'<div class="{box}"><table class="num"><thead><tr>{head}</tr></thead>'
            f"<tbody>{''.join(body)}</tbody></table></div>{more}")


def _objective_table(analysis: SweepAnalysis) -> str:
    rows = []
    for o in analysis.objectives:
        unit = _UNITS[o.objective]
        verdict = "kept" if o.kept else "dropped: spread below its noise"
        rows.append([esc(COLUMN_LABELS[o.objective]), f"{_fmt(o.spread)}{unit}",
                     f"{_fmt(o.noise_se)}{unit}", verdict])
    head = [esc(h) for h in ("objective (minimised)", COLUMN_LABELS["spread"],
                             COLUMN_LABELS["noise_se"], "in the front")]
    return f'<div class="scroll">{table(head, rows, cls="num")}</div>'



# ---------------------------------------------------------------- figures


def _figure(width_in: float, height_in: float, ncols: int) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(width_in, height_in), dpi=_DPI, layout="constrained")
    axes = fig.subplots(1, ncols, squeeze=False)[0]
    for ax in axes:
        # few ticks: long labels (265.8, 0.1517) must not run into each other
        ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
        ax.yaxis.set_major_locator(MaxNLocator(nbins=6))
    return fig, list(axes)


def _grid_ticks(ax: Axes, xs: Sequence[float], ys: Sequence[float] | None = None) -> None:
    """Ticks at the grid's own values where there are few of them (else the locator's)."""
    if len(xs) <= 7:
        ax.set_xticks(list(xs), [f"{v:.3g}" for v in xs])
    if ys is not None and len(ys) <= 7:
        ax.set_yticks(list(ys), [f"{v:.3g}" for v in ys])


def draw_figures(analysis: SweepAnalysis, spec: GridSpec) -> list[Drawn]:
    """Every figure of the page, drawn but not saved: ``(file name, figure, caption)``."""
    return [_pareto_plot(analysis), *_heatmaps(analysis, spec), *_curves(analysis, spec)]


def _save(fig: Figure, path: Path) -> None:
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=_DPI)


def _anchor(analysis: SweepAnalysis) -> tuple[pd.Series | None, str]:
    """The design the slices go through, and how the figures name it."""
    if analysis.optimum is not None:
        return analysis.optimum, "★ = argmin Cvr of the feasible designs"
    return analysis.unconstrained, "✕ = smallest Cvr, infeasible (no design is feasible)"


def _mark(ax: Axes, analysis: SweepAnalysis, x: str, y: str, row: pd.Series | None) -> None:
    if row is None:
        return
    feasible = analysis.optimum is not None
    ax.plot(float(row[x]), float(row[y]), marker="*" if feasible else "X",
            color="red" if feasible else "black", ms=15 if feasible else 10, mec="white",
            ls="none", zorder=5)


def _pareto_plot(analysis: SweepAnalysis) -> Drawn:
    designs = analysis.designs[np.isfinite(analysis.designs["cvr"].to_numpy(float))]
    feasible = designs[designs["feasible"]]
    grey = designs[~designs["feasible"]]
    fig, (left, right) = _figure(13.5, 4.8, 2)
    yerr = np.vstack([designs["cvr"] - designs["cvr_ci95_low"],
                      designs["cvr_ci95_high"] - designs["cvr"]]).clip(min=0)
    xs = (("design_peak_force_max", left), ("rms_power_mean", right))
    for x, ax in xs:
        ax.errorbar(designs[x], designs["cvr"], yerr=np.where(np.isfinite(yerr), yerr, 0),
                    fmt="none", ecolor="#dddddd", elinewidth=0.8, zorder=1)
        ax.scatter(grey[x], grey["cvr"], s=12, color=_INFEASIBLE, zorder=2,
                   label=f"infeasible ({len(grey)})")
        ax.scatter(feasible[x], feasible["cvr"], s=14, color="C0", zorder=3,
                   label=f"feasible ({len(feasible)})")
        close = feasible[feasible["indistinguishable"]]
        ax.scatter(close[x], close["cvr"], s=14, color="C1", zorder=3,
                   label=f"indistinguishable from the best ({len(close)})")
        front = feasible[feasible["on_front"]]
        ax.scatter(front[x], front["cvr"], s=60, facecolors="none", edgecolors="black",
                   zorder=4, label=f"Pareto front ({len(front)})")
        _mark(ax, analysis, x, "cvr", _anchor(analysis)[0])
        ax.set_ylabel("Cvr [1] (bars: 95 % CI)")
    left.axvline(analysis.limit.limit_n, color=_LIMIT, ls="--", lw=1.2,
                 label=f"force limit {analysis.limit.limit_n:g} N")
    left.set_xlabel("peak force, max over strikes and profiles [N]")
    left.set_title("Cvr against the largest peak force (right of the line: infeasible)")
    right.set_xlabel("RMS power, mean [W]")
    right.set_title("Cvr against RMS power")
    handles, labels = left.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=5, fontsize=8, frameon=False)
    caption = ("Every design's Cvr with its bootstrap 95 % interval; grey: infeasible (peak "
               f"force above {analysis.limit.describe()}). {_anchor(analysis)[1]}.")
    return "pareto.png", fig, caption


def _slice(frame: pd.DataFrame, anchor: pd.Series, keep: Sequence[str]) -> pd.DataFrame:
    """Rows whose parameters other than ``keep`` equal the anchor's."""
    mask = np.ones(len(frame), dtype=bool)
    for column in _PARAMS:
        if column not in keep:
            mask &= np.isclose(frame[column].to_numpy(float), float(anchor[column]),
                               rtol=0, atol=1e-12)
    return frame[mask]


def _edges(values: Sequence[float]) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate(([v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]))


_HEAT = (("cvr", "Cvr [1]"), ("design_peak_force_max", "peak force, max of all profiles [N]"),
         ("rms_power_mean", "RMS power, mean [W]"))


def _heatmaps(analysis: SweepAnalysis, spec: GridSpec) -> list[Drawn]:
    anchor, mark = _anchor(analysis)
    if anchor is None:
        return []
    out = []
    for a, b in itertools.combinations(spec.swept, 2):
        rows = _slice(analysis.designs, anchor, (a.column, b.column))
        fig, axes = _figure(13.5, 4.2, 3)
        feasible = _grid(rows, a.values, b.values, a.column, b.column, "feasible") > 0.5
        for ax, (q, label) in zip(axes, _HEAT, strict=True):
            values = _grid(rows, a.values, b.values, a.column, b.column, q)
            # grey, on a colour scale of the feasible designs alone; the force map and a
            # slice without a feasible design keep every value, the infeasible ones hatched
            masked = q != "design_peak_force_max" and bool(feasible.any())
            if masked:
                values = np.where(feasible, values, np.nan)
            ax.set_facecolor(_INFEASIBLE)
            im = ax.pcolormesh(_edges(a.values), _edges(b.values), values, shading="flat",
                               cmap="viridis")
            bar = fig.colorbar(im, ax=ax, label=label)
            bar.ax.yaxis.set_major_locator(MaxNLocator(nbins=6))
            if not masked:
                _hatch(ax, a.values, b.values, ~feasible)
            _mark(ax, analysis, a.column, b.column, anchor)
            _grid_ticks(ax, a.values, b.values)
            ax.set_xlabel(COLUMN_LABELS[a.column])
            ax.set_ylabel(COLUMN_LABELS[b.column])
            ax.set_title(label.split(" [")[0])
        name = f"heatmap_{a.name}_{b.name}.png"
        fig.suptitle(f"hyperbolic designs over {a.name} × {b.name}, other parameters at the "
                     f"marked design; grey or hatched: infeasible. {mark}",
                     fontsize=10)
        out.append((name, fig, f"Heat maps over {a.name} × {b.name}"))
    return out


def _hatch(ax: Axes, xs: Sequence[float], ys: Sequence[float], cells: np.ndarray) -> None:
    """Hatch the cells (``ys × xs`` booleans) of a heat map: the infeasible designs."""
    x_edges, y_edges = _edges(xs), _edges(ys)
    for j, i in zip(*np.nonzero(cells), strict=True):
        ax.add_patch(Rectangle((x_edges[i], y_edges[j]), x_edges[i + 1] - x_edges[i],
                               y_edges[j + 1] - y_edges[j], fill=False, hatch="//",
                               edgecolor="white", lw=0))


def _grid(rows: pd.DataFrame, xs: Sequence[float], ys: Sequence[float], x: str, y: str,
          q: str) -> np.ndarray:
    """``q`` of ``rows`` on the ``ys × xs`` grid (NaN where no row)."""
    values = rows.assign(_q=rows[q].astype(float))
    grid = values.pivot_table(index=y, columns=x, values="_q", aggfunc="mean", dropna=False)
    out: np.ndarray = grid.reindex(index=list(ys), columns=list(xs)).to_numpy(float)
    return out


def _curves(analysis: SweepAnalysis, spec: GridSpec) -> list[Drawn]:
    anchor, mark = _anchor(analysis)
    if anchor is None:
        return []
    out = []
    for axis in spec.swept:
        rows = _slice(analysis.rows, anchor, (axis.column,)).sort_values(axis.column)
        fig, axes = _figure(13.5, 4.0, 3)
        bad = rows[(rows["profile"] == "hyperbolic") & ~rows["feasible"]][axis.column]
        width = (np.diff(axis.values).min() / 2) if len(axis.values) > 1 else 0.5
        for ax, q in zip(axes, ("cvr", "peak_force_max", "rms_power_mean"), strict=True):
            for value in bad:
                ax.axvspan(value - width, value + width, color=_INFEASIBLE, alpha=0.5, lw=0)
            for profile, colour in _PROFILE_STYLE.items():
                mine = rows[rows["profile"] == profile]
                ax.plot(mine[axis.column], mine[q], marker="o", ms=3, color=colour,
                        label=_PROFILE_LABEL[profile])
                if q == "cvr":
                    ax.fill_between(mine[axis.column], mine["cvr_ci95_low"],
                                    mine["cvr_ci95_high"], color=colour, alpha=0.15, lw=0)
            ax.axvline(float(anchor[axis.column]), color=_MARKED, lw=1.0, ls=":",
                       label="the marked design")
            _grid_ticks(ax, axis.values)
            ax.set_xlabel(COLUMN_LABELS[axis.column])
            ax.set_ylabel(COLUMN_LABELS[q] + (" (band: 95 % CI)" if q == "cvr" else ""))
        axes[1].axhline(analysis.limit.limit_n, color=_LIMIT, ls="--", lw=1.2,
                        label=f"force limit {analysis.limit.limit_n:g} N")
        handles, labels = axes[1].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=4, fontsize=8,
                   frameon=False)
        fig.suptitle(f"the three profiles along {axis.name}, others at the marked design "
                     f"(dotted line); red dashed: the force limit; grey bands: infeasible "
                     f"designs. {mark}", fontsize=10)
        name = f"profiles_{axis.name}.png"
        out.append((name, fig, f"Hyperbolic vs its derived constants along {axis.name}"))
    return out


# ---------------------------------------------------------------- the page


def _headline(analysis: SweepAnalysis) -> str:
    a = analysis
    best = a.optimum
    rule = ("" if a.predicted is None else "; on the identified rig, for a checked design, the "
            "upper end of each profile's peak-force prediction interval too")
    counts = (f"{a.n_feasible} of {a.n_designs} designs are feasible (the peak force of every "
              f"strike of every profile within {esc(a.limit.describe())}{rule}). "
              f"{_are(a.n_infeasible)} not (greyed below: left out of the optimum, the "
              "indistinguishable set and the Pareto front)")
    if a.n_unmeasured:
        counts += (f"; {a.n_unmeasured} {'has' if a.n_unmeasured == 1 else 'have'} a profile "
                   "without a complete strike and so no measured peak force: left out too")
    if best is None:
        return (f'<p class="optimum warning" id="verdict"><b>No recommendation.</b> '
                f"{esc(a.note or '')}</p><p>{counts}.</p>")
    params = ", ".join(f"{x.name} = {float(best[x.column]):.4g}" for x in AXES)
    close, overlap = len(a.indistinguishable), len(a.overlapping)
    strikes = int(best["strikes"])
    if close > 1:
        ranked = (f"<b>{close}</b> of the {a.n_feasible} feasible designs (the best included) "
                  f"are statistically indistinguishable from it: at {strikes} strikes the sweep "
                  "cannot rank them")
    else:
        ranked = ("no other feasible design is statistically indistinguishable from it "
                  f"at {strikes} strikes")
    return (
        f'<p class="optimum" id="verdict">argmin Cvr (paper eq. 9) over the {a.n_feasible} '
        f"feasible designs: "
        f"<b>{esc(params)}</b>, Cvr = <b>{float(best['cvr']):.4g}</b> "
        f"(95 % CI {_interval(best, 'cvr_ci95')}; mean peak force "
        f"{float(best['peak_force_mean']):.4g} N, at most "
        f"{float(best['design_peak_force_max']):.4g} N; mean RMS power "
        f"{float(best['rms_power_mean']):.4g} W; n = {strikes} strikes).{_predicted(best)}"
        f"<br>{ranked}.</p>"
        f"<p>{counts}. {esc(_pairing(a))} The Cvr intervals of {overlap} feasible "
        f"designs overlap the best's: separate tests of {strikes} strikes each on the rig could "
        "not rank those.</p>"
    )


def _predicted(best: pd.Series) -> str:
    """The recommendation's prediction intervals, on the identified rig (else nothing)."""
    if "cvr_pi95_low" not in best.index or not bool(best.get("pi_checked")):
        return ""
    strikes = int(best["strikes"])
    return (f"<br>On the identified rig, {strikes} new strikes of it will measure "
            f"<b>Cvr {float(best['cvr_predicted']):.4g}</b> (95 % prediction interval "
            f"{_interval(best, 'cvr_pi95')}) and a <b>mean peak force "
            f"{float(best['peak_force_predicted']):.4g} N</b> ({_interval(best, 'peak_force_pi95')}"
            f" N); the intervals' upper end over its three profiles, "
            f"{float(best['design_peak_force_pi95_high']):.4g} N, is within the force limit.")


def _prediction_section(analysis: SweepAnalysis, spec: GridSpec, base: RigParams | None) -> str:
    """The prediction intervals on the identified rig and where a design rests on a test
    condition rather than on damping (``rigtwin.pipeline.sweep.identified``)."""
    from rigtwin.pipeline.sweep.identified import PI_DESIGNS, test_condition_notes

    budget = (analysis.predicted.attrs.get("budget", PI_DESIGNS)
              if analysis.predicted is not None else PI_DESIGNS)
    designs = analysis.designs
    checked = designs[designs["pi_checked"]]
    failed = checked[~checked["pi_feasible"].astype(bool)]
    unchecked = designs["feasible"] & ~designs["pi_checked"]
    named = int((unchecked & (designs["indistinguishable"] | designs["on_front"])).sum())
    swept = tuple(a.column for a in spec.swept)
    text = (f"<h2>Prediction intervals on the identified rig</h2><p>The sweep ran on the "
            "identified parameters and strike-to-strike variation. A design is feasible only "
            "when, besides its simulated strikes, the upper end of the 95 % prediction interval "
            "of the mean peak force of each of its three profiles (what that many new strikes "
            "on the rig will measure: the parameters' uncertainty, the variation, the sampling "
            f"of the strikes) is below {esc(analysis.limit.describe())}. The intervals were "
            f"computed for {len(checked)} designs: the recommendation (the feasible designs "
            "checked in the order of their Cvr until one passed), then the designs "
            "indistinguishable from it and those on the Pareto front, by Cvr (at most "
            f"{budget} of those, --pi-designs). {_are(len(failed))} infeasible by their "
            "interval although their simulated strikes stay below the limit.")
    if named:
        text += (f" <b>{named} of the designs indistinguishable from the recommendation or on "
                 f"the front were not checked</b> (over the {budget} of --pi-designs): their "
                 "feasibility rests on their simulated strikes alone.")
    if int(unchecked.sum()) - named:
        text += (f" {int(unchecked.sum()) - named} other feasible designs, of larger Cvr and "
                 "on no verdict, were not checked either.")
    text += "</p>"
    reasons = (analysis.predicted.attrs.get("adequacy_reasons", [])
               if analysis.predicted is not None else [])
    if reasons:
        text += ('<p class="optimum warning"><b>rigtwin identify found that the twin does '
                 "not explain the logs it was fitted to</b>, so these intervals hold the "
                 "identified uncertainty of a model that is wrong in part, and may miss what "
                 "the rig measures: " + esc("; ".join(reasons)) + ".</p>")
    if len(checked):
        text += _table(checked.sort_values(["cvr", "candidate"], kind="stable"),
                       ("candidate", *swept, "status", "design_peak_force_max",
                        "peak_force_pi95", "design_peak_force_pi95_high", "cvr", "cvr_pi95"),
                       best=analysis.optimum)
    notes = test_condition_notes(analysis, spec, base or RigParams())
    if notes:
        text += ('<h2>Test condition or damping?</h2><p id="test-condition">'
                 + "</p><p>".join(esc(n) for n in notes) + "</p>")
    return text


def _pairing(analysis: SweepAnalysis) -> str:
    """How the difference test paired the designs: by their strikes, or not at all."""
    if analysis.designs["seed"].nunique() == 1:
        return ("Every design met the same strikes, so the difference to the best is judged on "
                "the same strikes (paired), which resolves smaller differences than separate "
                "tests would.")
    return ("Each design met its own strikes (--independent), so the difference to the "
            "best resamples the two independently.")


def _are(n: int) -> str:
    return f"{n} is" if n == 1 else f"{n} are"


def _unconstrained_note(analysis: SweepAnalysis) -> str:
    free = analysis.unconstrained
    if free is None or bool(free["feasible"]):
        return ""
    return (f"<p>Ignoring the force limit, the smallest Cvr would be design "
            f"{int(free['candidate'])} (Cvr {float(free['cvr']):.4g}), whose peak force reaches "
            f"{float(free['design_peak_force_max']):.4g} N: the rig cannot test it.</p>")


def _pareto_section(analysis: SweepAnalysis, swept: Sequence[str]) -> str:
    if analysis.n_feasible == 0:
        return "<p>No feasible design, so no front.</p>"
    kept = [COLUMN_LABELS[o] for o in analysis.kept_objectives]
    dropped = [COLUMN_LABELS[o.objective] for o in analysis.dropped_objectives]
    text = (f"<p>{len(analysis.front)} non-dominated feasible designs over "
            f"{esc(', '.join(kept) or 'no objective')}.")
    if dropped:
        text += (f" Dropped: {esc(', '.join(dropped))}: across the feasible designs "
                 "it varies less than one design's own sampling noise (its bootstrap standard "
                 "error), so its differences would make every design optimal in some digit.")
    if not kept:
        text += " No objective separates the designs beyond noise: none dominates another."
    text += "</p>"
    front = analysis.designs[analysis.designs["on_front"]]
    return text + _objective_table(analysis) + (
        _table(front.sort_values(list(analysis.kept_objectives), kind="stable"),
               ("candidate", *swept, *_VERDICT_COLUMNS), tall=True, best=analysis.optimum)
        if kept else "")


def write_page(
    out: Path,
    analysis: SweepAnalysis,
    *,
    spec: GridSpec,
    settings: Mapping[str, Any],
    base: RigParams | None = None,
) -> Path:
    """Write ``out/index.html`` and ``out/figures/*.png`` (module docstring); return the page.

    ``base``: the rig whose test condition (trajectory) a sweep on the identified rig compares
    the designs' with."""
    out = Path(out)
    folder = out / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    figures = []
    for name, fig, caption in draw_figures(analysis, spec):
        _save(fig, folder / name)
        figures.append((name, caption))

    best = analysis.optimum
    settings_rows = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>"
                            for k, v in settings.items())
    figs = "".join(
        f'<figure><img src="figures/{esc(name)}" alt="{esc(caption)}">'
        f"<figcaption>{esc(caption)}</figcaption></figure>"
        for name, caption in figures
    )
    swept = tuple(a.column for a in spec.swept)
    edge_note = optimum_section = close_section = best_all = ""
    if best is not None:
        edges = on_edge(spec, best)
        if edges:
            edge_note = (f"<p><b>The optimum lies on the edge of the grid</b> "
                         f"({esc(', '.join(edges))}): the smallest Cvr may lie outside "
                         "it; widen that range.</p>")
        if analysis.margin_note:
            edge_note += f"<p><b>Close to the limit:</b> {esc(analysis.margin_note)}.</p>"
        mine = analysis.rows[analysis.rows["candidate"] == best["candidate"]]
        optimum_section = ("<h2>The optimum and its derived constants (Table I procedure)</h2>"
                           + _table(mine, ("candidate", *swept, *_OPTIMUM_COLUMNS)))
        close = analysis.indistinguishable
        close_section = (f"<h2>Designs indistinguishable from the optimum ({len(close)})</h2>"
                         f"<p>Method: {esc(INDISTINGUISHABLE_METHOD)}; each design is "
                         "tested on its own, without a correction for testing many.</p>"
                         + _table(close, ("candidate", *swept, *_VERDICT_COLUMNS), tall=True,
                                  best=best))
        other = analysis.best_including_constants
        if other is not None:
            best_all = (f"<p>Smallest Cvr over every row of the feasible designs, the derived "
                        f"constants included: design {int(other['candidate'])}, "
                        f"{esc(other['profile'])}, Cvr = {float(other['cvr']):.4g} "
                        f"(95 % CI {_interval(other, 'cvr_ci95')}).</p>")
    designs = analysis.designs.sort_values(["feasible", "cvr", "candidate"],
                                           ascending=[False, True, True], kind="stable")
    predicted = ("" if analysis.predicted is None
                 else _prediction_section(analysis, spec, base))
    body = f"""{_headline(analysis)}
{predicted}{_unconstrained_note(analysis)}
{edge_note}
{optimum_section}
{best_all}
{close_section}
<h2>Pareto front: mean peak force, Cvr, mean RMS power (all minimised)</h2>
{_pareto_section(analysis, swept)}
<h2>Figures</h2>
{figs}
<h2>Every design ({analysis.n_designs}; infeasible greyed)</h2>
<p>The hyperbolic profile of each design, feasible ones first by Cvr; the peak-force column is
the largest over all three profiles and every strike. Cvr intervals: bootstrap over the strikes,
{analysis.n_boot} resamples, seed {analysis.seed}.</p>
{_table(designs, ("candidate", *swept, "status", *_VERDICT_COLUMNS), tall=True, best=best)}
<h2>Settings</h2>
<div class="scroll"><table class="kv">{settings_rows}</table></div>
<p>Rows: <code>results/chunk-*.parquet</code> (one row per candidate and profile;
<code>pandas.read_parquet("results")</code>). One row per design with the verdicts:
<code>designs.csv</code>. For scripts: <code>optimum.json</code>. Settings:
<code>sweep.json</code>.</p>"""
    doc = _with_css(render_page(title="Damping-profile design sweep", subtitle="rigtwin sweep",
                                body=body))
    page = out / "index.html"
    with atomic_output(page) as tmp:
        tmp.write_text(doc, encoding="utf-8")
    return page


def _with_css(doc: str) -> str:
    """``doc`` with :data:`CSS` after the base's rules, in the page's one stylesheet."""
    return doc.replace("</style>", f"{CSS}</style>", 1)
