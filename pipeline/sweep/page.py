"""The sweep's page: ``index.html`` and ``figures/*.png`` in the sweep's ``--out`` folder.

It shows the optimum (``argmin Cvr``, paper eq. 9) with its derived constants beside it, the
Pareto front of peak force, ``Cvr`` and RMS power, and heat maps over the grid: for every pair of
swept parameters a 2-D slice through the optimum (the other parameters held at the optimum's
values). With one swept parameter the heat maps become curves of the three profiles.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from rigtwin.pipeline.report.page import esc, render_page, table
from rigtwin.pipeline.storage.atomic import atomic_output, write_json
from rigtwin.pipeline.sweep.analysis import PARETO_OBJECTIVES
from rigtwin.pipeline.sweep.grid import AXES, GridSpec

__all__ = ["on_edge", "write_page"]

_LABELS = {
    "eta": "η [1/rad]",
    "c0_nms_per_rad": "c0 [N·m·s/rad]",
    "cmax_nms_per_rad": "cmax [N·m·s/rad]",
    "amplitude_rad": "amplitude A [rad]",
    "frequency_hz": "frequency f [Hz]",
    "cvr": "Cvr",
    "peak_force_mean": "mean peak force [N]",
    "rms_power_mean": "mean RMS power [W]",
}
_SHOWN = ("candidate", *(a.column for a in AXES), "profile", "damping_nms_per_rad", "n",
          "peak_force_mean", "peak_force_std", "peak_displacement_mean", "peak_velocity_mean",
          "rms_power_mean", "cvr")
_PROFILE_STYLE = {"hyperbolic": "C0", "medium_constant": "C1", "peak_constant": "C2"}


def _fmt(value: Any) -> str:
    if isinstance(value, float | np.floating):
        return "" if math.isnan(value) else f"{value:.4g}"
    return esc(value)


def _table(frame: pd.DataFrame, columns: Sequence[str] = _SHOWN) -> str:
    cols = [c for c in columns if c in frame.columns]
    return table([esc(c) for c in cols],
                 ([_fmt(row[c]) for c in cols] for _, row in frame.iterrows()), cls="num")


def _save(fig: Figure, path: Path) -> None:
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)


def _slice(frame: pd.DataFrame, optimum: pd.Series, keep: Sequence[str]) -> pd.DataFrame:
    """Rows whose parameters other than ``keep`` equal the optimum's."""
    mask = np.ones(len(frame), dtype=bool)
    for axis in AXES:
        if axis.column not in keep:
            mask &= np.isclose(frame[axis.column].to_numpy(float), float(optimum[axis.column]),
                               rtol=0, atol=1e-12)
    return frame[mask]


def _heatmaps(frame: pd.DataFrame, optimum: pd.Series, spec: GridSpec,
              folder: Path) -> list[tuple[str, str]]:
    out = []
    hyper = frame[frame["profile"] == "hyperbolic"]
    for a, b in itertools.combinations(spec.swept, 2):
        rows = _slice(hyper, optimum, (a.column, b.column))
        fig = Figure(figsize=(13.5, 4.0), layout="constrained")
        axes = fig.subplots(1, 3)
        for ax, q in zip(axes, PARETO_OBJECTIVES, strict=True):
            grid = rows.pivot_table(index=b.column, columns=a.column, values=q, aggfunc="mean")
            grid = grid.reindex(index=list(b.values), columns=list(a.values))
            im = ax.pcolormesh(_edges(a.values), _edges(b.values), grid.to_numpy(float),
                               shading="flat", cmap="viridis")
            fig.colorbar(im, ax=ax, label=_LABELS[q])
            ax.plot(optimum[a.column], optimum[b.column], marker="*", color="red", ms=14,
                    mec="white", ls="none")
            ax.set_xlabel(_LABELS[a.column])
            ax.set_ylabel(_LABELS[b.column])
            ax.set_title(_LABELS[q])
        name = f"heatmap_{a.name}_{b.name}.png"
        fig.suptitle(f"hyperbolic profile over {a.name} × {b.name} (other parameters at the "
                     "optimum; ★ = argmin Cvr)")
        _save(fig, folder / name)
        out.append((name, f"Heat maps over {a.name} × {b.name}"))
    return out


def _edges(values: Sequence[float]) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate(([v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]))


def _curves(frame: pd.DataFrame, optimum: pd.Series, spec: GridSpec,
            folder: Path) -> list[tuple[str, str]]:
    out = []
    for axis in spec.swept:
        rows = _slice(frame, optimum, (axis.column,))
        fig = Figure(figsize=(13.5, 3.8), layout="constrained")
        axes = fig.subplots(1, 3)
        for ax, q in zip(axes, PARETO_OBJECTIVES, strict=True):
            for profile, colour in _PROFILE_STYLE.items():
                mine = rows[rows["profile"] == profile].sort_values(axis.column)
                ax.plot(mine[axis.column], mine[q], marker="o", ms=3, color=colour,
                        label=profile)
            ax.axvline(float(optimum[axis.column]), color="red", lw=0.8, ls="--")
            ax.set_xlabel(_LABELS[axis.column])
            ax.set_ylabel(_LABELS[q])
        axes[0].legend(fontsize=8)
        fig.suptitle(f"the three profiles along {axis.name} (others at the optimum; dashed = "
                     "argmin Cvr)")
        name = f"profiles_{axis.name}.png"
        _save(fig, folder / name)
        out.append((name, f"Hyperbolic vs its derived constants along {axis.name}"))
    return out


def _pareto_plot(frame: pd.DataFrame, front: pd.DataFrame, optimum: pd.Series,
                 folder: Path) -> tuple[str, str]:
    hyper = frame[frame["profile"] == "hyperbolic"]
    fig = Figure(figsize=(7.0, 5.0), layout="constrained")
    ax = fig.subplots()
    sc = ax.scatter(hyper["peak_force_mean"], hyper["cvr"], c=hyper["rms_power_mean"], s=14,
                    cmap="viridis", label="candidates")
    fig.colorbar(sc, ax=ax, label=_LABELS["rms_power_mean"])
    ax.scatter(front["peak_force_mean"], front["cvr"], s=40, facecolors="none",
               edgecolors="black", label="Pareto front (force, Cvr, power)")
    ax.plot(optimum["peak_force_mean"], optimum["cvr"], marker="*", color="red", ms=16,
            mec="white", ls="none", label="argmin Cvr")
    ax.set_xlabel(_LABELS["peak_force_mean"])
    ax.set_ylabel(_LABELS["cvr"])
    ax.legend(fontsize=8)
    ax.set_title("hyperbolic designs: peak force against Cvr, coloured by RMS power")
    _save(fig, folder / "pareto.png")
    return "pareto.png", "Pareto front"


def write_page(
    out: Path,
    frame: pd.DataFrame,
    *,
    spec: GridSpec,
    optimum: pd.Series,
    best_overall: pd.Series,
    front: pd.DataFrame,
    settings: Mapping[str, Any],
) -> Path:
    """Write ``out/index.html`` and ``out/figures/*.png``; return the page's path."""
    out = Path(out)
    folder = out / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    figures = [_pareto_plot(frame, front, optimum, folder)]
    figures += _heatmaps(frame, optimum, spec, folder)
    figures += _curves(frame, optimum, spec, folder)

    mine = frame[frame["candidate"] == optimum["candidate"]]
    settings_rows = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>"
                            for k, v in settings.items())
    figs = "".join(
        f'<figure><img src="figures/{esc(name)}" alt="{esc(caption)}">'
        f"<figcaption>{esc(caption)}</figcaption></figure>"
        for name, caption in figures
    )
    shown_front = front.head(100)
    more = (f"<p>{len(front) - len(shown_front)} more rows in the results.</p>"
            if len(front) > len(shown_front) else "")
    opt_params = ", ".join(f"{a.name} = {float(optimum[a.column]):.4g}" for a in AXES)
    edges = on_edge(spec, optimum)
    edge_note = ""
    if edges:
        edge_note = (f"<p><b>The optimum lies on the edge of the grid</b> "
                     f"({esc(', '.join(edges))}): the smallest Cvr may lie outside it; "
                     "widen that range.</p>")
    n_designs = int(frame["candidate"].nunique())
    body = f"""<p class="optimum">argmin Cvr (paper eq. 9) over {n_designs} hyperbolic
designs: <b>{esc(opt_params)}</b>, Cvr = <b>{float(optimum["cvr"]):.4g}</b>
(mean peak force {float(optimum["peak_force_mean"]):.4g} N, mean RMS power
{float(optimum["rms_power_mean"]):.4g} W, n = {int(optimum["n"])} strikes).</p>
{edge_note}
<h2>The optimum and its derived constants (Table I procedure)</h2>
{_table(mine)}
<p>Smallest Cvr over every row, the derived constants included: candidate
{int(best_overall["candidate"])}, {esc(best_overall["profile"])},
Cvr = {float(best_overall["cvr"]):.4g}.</p>
<h2>Pareto front: mean peak force, Cvr, mean RMS power (all minimised)</h2>
<p>{len(front)} non-dominated hyperbolic designs.</p>
{_table(shown_front)}{more}
<h2>Figures</h2>
{figs}
<h2>Settings</h2>
<table class="kv">{settings_rows}</table>
<p>Rows: <code>results/chunk-*.parquet</code> (one row per candidate and profile;
<code>pandas.read_parquet("results")</code>). Settings: <code>sweep.json</code>.</p>"""
    doc = render_page(title="Damping-profile design sweep", subtitle="rigtwin sweep", body=body)
    page = out / "index.html"
    with atomic_output(page) as tmp:
        tmp.write_text(doc, encoding="utf-8")
    write_json(out / "optimum.json", {
        "argmin_cvr": {k: _plain(v) for k, v in optimum.items()},
        "best_including_constants": {k: _plain(v) for k, v in best_overall.items()},
        "pareto_front_candidates": [int(c) for c in front["candidate"]],
    }, sort_keys=True, default=str)
    return page


def on_edge(spec: GridSpec, optimum: pd.Series) -> list[str]:
    """The swept parameters at whose first or last value the optimum sits (``"eta = 2 (max)"``)."""
    out = []
    for axis in spec.swept:
        value = float(optimum[axis.column])
        if value == min(axis.values):
            out.append(f"{axis.name} = {value:g} (min)")
        elif value == max(axis.values):
            out.append(f"{axis.name} = {value:g} (max)")
    return out


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and math.isnan(value):
        return None
    return value
