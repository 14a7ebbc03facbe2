"""The report's figures (paper Figs. 3–8, hardware-against-twin overlays, distributions).

Every function draws one figure from the metrics tables (columns of ``docs/metrics.md``)
or from a few signal traces, saves it as PNG through matplotlib's Agg canvas (no pyplot, no
display, no global state) atomically (temporary file + rename) and returns the saved path.

Conventions used in every figure: the damping profile is the colour (as in the paper: ``ch``
blue, ``cm`` orange, ``cp`` green); the source is the line style and marker (hardware solid ``o``,
twin dashed ``s``, physical ODE dotted ``^``, paper's model dash-dot ``D``). In the overlays,
where one condition is drawn, the source is the colour.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from rigtwin.pipeline.storage.atomic import atomic_output
from rigtwin.twin.damping import PROFILE_KINDS

__all__ = [
    "PROFILE_LABELS",
    "QUANTITIES",
    "Quantity",
    "Trace",
    "atomic_output",
    "cvr_figure",
    "damping_profiles_figure",
    "distribution_figure",
    "force_trace_figure",
    "means_figure",
    "overlay_figure",
    "sorted_sources",
    "source_groups",
    "source_style",
    "std_figure",
]

FloatArray = npt.NDArray[np.float64]
DPI = 100
PNG_COMPRESSION = 2
"""zlib level of the PNGs: level 2 saves a fifth of the time of the default 6 for ~15 % more
bytes (the figures are line art; the page embeds them)."""


@dataclass(frozen=True, kw_only=True)
class Quantity:
    """One per-collision metric: its name in summary/comparison, trials column, label, unit."""

    name: str
    column: str
    label: str
    unit: str

    @property
    def axis_label(self) -> str:
        return f"{self.label} [{self.unit}]"


QUANTITIES: tuple[Quantity, ...] = (
    Quantity(name="peak_force", column="peak_force_n", label="peak collision force", unit="N"),
    Quantity(name="peak_displacement", column="peak_displacement_rad",
             label="peak displacement", unit="rad"),
    Quantity(name="peak_velocity", column="peak_velocity_rad_s",
             label="post-collision peak velocity", unit="rad/s"),
    Quantity(name="rms_power", column="rms_power_w", label="RMS power", unit="W"),
)
"""The four metrics of docs/metrics.md, in the paper's panel order (Figs. 4 and 6: a–d)."""

QUANTITY_BY_NAME: Mapping[str, Quantity] = {q.name: q for q in QUANTITIES}

PROFILE_LABELS: Mapping[str, str] = {
    "hyperbolic": "ch (hyperbolic)",
    "medium_constant": "cm (medium constant)",
    "peak_constant": "cp (peak constant)",
}
PROFILE_COLOURS: Mapping[str, str] = {
    "hyperbolic": "#1f77b4",
    "medium_constant": "#ff7f0e",
    "peak_constant": "#2ca02c",
}
SOURCE_ORDER: tuple[str, ...] = ("hardware", "twin", "physical", "paper_model")
_SOURCE_STYLES: Mapping[str, tuple[Any, str, str]] = {
    # source: (line style, marker, overlay colour)
    "hardware": ("-", "o", "#222222"),
    "twin": ("--", "s", "#d62728"),
    "physical": (":", "^", "#9467bd"),
    "paper_model": ("-.", "D", "#1f6fb4"),
}
_EXTRA_STYLES: tuple[tuple[Any, str, str], ...] = (
    ((0, (5, 1, 1, 1)), "v", "#17becf"),
    ((0, (1, 2)), "P", "#bcbd22"),
    ((0, (8, 2)), "X", "#e377c2"),
)


def source_style(source: str) -> tuple[Any, str, str]:
    """``(line style, marker, colour)`` of a source; unknown sources get stable extra styles."""
    if source in _SOURCE_STYLES:
        return _SOURCE_STYLES[source]
    index = sum(source.encode()) % len(_EXTRA_STYLES)
    return _EXTRA_STYLES[index]


def sorted_sources(sources: Iterable[str]) -> list[str]:
    unique = set(sources)
    known = [s for s in SOURCE_ORDER if s in unique]
    return known + sorted(unique - set(known))


def _sorted_profiles(profiles: Iterable[str]) -> list[str]:
    unique = set(profiles)
    known = [str(p) for p in PROFILE_KINDS if p in unique]
    return known + sorted(unique - set(known))


def _profile_colour(profile: str) -> str:
    return PROFILE_COLOURS.get(profile, "#7f7f7f")


def _profile_label(profile: str) -> str:
    return PROFILE_LABELS.get(profile, profile)


def _new_figure(nrows: int, ncols: int, *, width_in: float, height_in: float,
                fixed: bool = False) -> tuple[Figure, list[Axes]]:
    """A figure and its axes. ``fixed``: fixed margins and a shared time axis instead of
    constrained layout, which costs a second layout pass per save (used by the per-condition
    figures, whose number grows with the campaign)."""
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout=None if fixed else "constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=fixed)
    if fixed:
        fig.subplots_adjust(left=0.12, right=0.97, top=0.93, bottom=0.08, hspace=0.12)
    return fig, [ax for row in axes for ax in row]


def _save(fig: Figure, path: Path) -> Path:
    """Save ``fig`` as PNG at ``path`` atomically and return ``path``."""
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, pil_kwargs={"compress_level": PNG_COMPRESSION})
    return Path(path)


def figure_text(text: object) -> str:
    """``text`` for a figure label, shown as written: ``$`` escaped so that names holding a
    ``$…$`` pair (a log folder, a source) are not read as matplotlib math text."""
    return str(text).replace("$", r"\$")


def _profile_source_handles(profiles: Sequence[str], sources: Sequence[str]) -> list[Line2D]:
    handles = [Line2D([], [], color=_profile_colour(p), lw=2, label=_profile_label(p))
               for p in profiles]
    if len(sources) > 1 or sources[:1] != ["hardware"]:
        for source in sources:
            style, marker, _ = source_style(source)
            handles.append(Line2D([], [], color="#555555", ls=style, marker=marker,
                                  label=figure_text(source)))
    return handles


def _figure_legend(fig: Figure, profiles: Sequence[str], sources: Sequence[str]) -> None:
    """The profiles-and-sources legend below the panels, where it covers no data: one row of
    profiles (the colours), one of sources (the line styles), so that it is as narrow as the
    longer of the two and stays whole on the narrowest figure."""
    handles = _profile_source_handles(profiles, sources)
    colours, styles = handles[:len(profiles)], handles[len(profiles):]
    if not styles:
        fig.legend(handles=colours, fontsize=8, loc="outside lower center",
                   ncols=len(colours), frameon=False)
        return
    ncols = max(len(colours), len(styles))
    blank = Line2D([], [], ls="none", label=" ")
    # the legend fills column by column: interleave so that each row is one kind
    ordered = [h for c in range(ncols) for h in (
        colours[c] if c < len(colours) else blank, styles[c] if c < len(styles) else blank)]
    fig.legend(handles=ordered, fontsize=8, loc="outside lower center", ncols=ncols,
               frameon=False)


LOGGED_POINTS = 16
"""Dots of logged damping per η in Fig. 3: enough to show where the controller's damping lies,
few enough that the curve under them stays visible."""

SCALE_RATIO = 10.0
"""Sources whose typical values of one quantity differ by more than this factor (e.g. the paper's
model at hundreds of newtons beside the rig at ≈ 25 N) get axes of their own: on one axis the
smaller one's curves would be flat."""


def source_groups(summary: pd.DataFrame, columns: Sequence[str],
                  sources: Sequence[str]) -> list[list[str]]:
    """``sources`` split into groups that can share axes: one group when, for every column, the
    sources' median magnitudes are within :data:`SCALE_RATIO` of each other; one group per
    source otherwise."""
    if len(sources) < 2:
        return [list(sources)]
    for column in columns:
        scales = []
        for source in sources:
            values = np.abs(summary.loc[summary["source"] == source, column].to_numpy(float))
            values = values[np.isfinite(values) & (values > 0)]
            if values.size:
                scales.append(float(np.median(values)))
        if len(scales) > 1 and max(scales) > SCALE_RATIO * min(scales):
            return [[s] for s in sources]
    return [list(sources)]


def _dodge(sources: Sequence[str], profiles: Sequence[str], span: float) -> dict[
        tuple[str, str], float]:
    """Small horizontal offsets so error bars of different series do not hide each other."""
    keys = [(s, p) for s in sources for p in profiles]
    if len(keys) <= 1:
        return dict.fromkeys(keys, 0.0)
    offsets = np.linspace(-span / 2, span / 2, len(keys))
    return {key: float(off) for key, off in zip(keys, offsets, strict=True)}


def _eta_axis(ax: Axes, etas: Iterable[float]) -> None:
    ticks = sorted({float(e) for e in etas})
    ax.set_xticks(ticks)
    ax.set_xlabel("η (slope of the hyperbolic profile) [1/rad]")
    ax.grid(True, alpha=0.3)


def _series(summary: pd.DataFrame, sources: Sequence[str], profiles: Sequence[str]) -> Iterator[
        tuple[str, str, pd.DataFrame]]:
    """``(source, profile, rows sorted by η)`` of every line to draw against η."""
    for source in sources:
        for profile in profiles:
            rows = summary[(summary["source"] == source) & (summary["profile"] == profile)]
            if not rows.empty:
                yield source, profile, rows.sort_values("eta")


def _stat_against_eta(
    summary: pd.DataFrame,
    quantities: Sequence[Quantity],
    *,
    statistic: str,
    title: str,
    path: Path,
    error_bars: bool,
) -> Path:
    """One panel per quantity against η; sources of very different scale (:func:`source_groups`)
    get a row of panels each. The legend sits below the panels."""
    sources = sorted_sources(summary["source"])
    profiles = _sorted_profiles(summary["profile"])
    etas = sorted(summary["eta"].astype(float).unique())
    step = min(np.diff(etas)) if len(etas) > 1 else 1.0
    groups = source_groups(summary, [f"{q.name}_{statistic}" for q in quantities], sources)
    if len(groups) == 1:
        ncols = 2 if len(quantities) > 3 else len(quantities)
        nrows = int(np.ceil(len(quantities) / ncols))
        fig, axes = _new_figure(nrows, ncols, width_in=5.2 * ncols, height_in=3.6 * nrows + 0.4)
        panels = [(ax, q, letter, sources)
                  for ax, q, letter in zip(axes, quantities, "abcdefgh", strict=False)]
    else:
        ncols, nrows = len(quantities), len(groups)
        fig, axes = _new_figure(nrows, ncols, width_in=4.0 * ncols, height_in=3.2 * nrows + 0.4)
        panels = [(axes[r * ncols + c], q, "abcdefgh"[c], group)
                  for r, group in enumerate(groups) for c, q in enumerate(quantities)]
    for ax, quantity, letter, shown in panels:
        dodge = _dodge(shown, profiles, span=0.25 * step)
        for source, profile, rows in _series(summary, shown, profiles):
            style, marker, _ = source_style(source)
            x = rows["eta"].to_numpy(float) + dodge[(source, profile)]
            y = rows[f"{quantity.name}_{statistic}"].to_numpy(float)
            yerr = rows[f"{quantity.name}_std"].to_numpy(float) if error_bars else None
            ax.errorbar(x, y, yerr=yerr, color=_profile_colour(profile), ls=style,
                        marker=marker, ms=5, capsize=3, lw=1.4)
        what = "mean" if statistic == "mean" else "standard deviation of the"
        where = figure_text(f" — {', '.join(shown)}") if len(groups) > 1 else ""
        ax.set_title(f"({letter}) {what} {quantity.label}{where}", fontsize=9 if where else 10)
        ax.set_ylabel(f"{quantity.label} [{quantity.unit}]")
        _eta_axis(ax, etas)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    _figure_legend(fig, profiles, sources)
    fig.suptitle(figure_text(title), fontsize=11)
    return _save(fig, path)


def means_figure(summary: pd.DataFrame, path: Path) -> Path:
    """Figs. 4 and 6: mean peak force, displacement, velocity and RMS power against η, one
    panel each, the three profiles, error bars ± one sample standard deviation."""
    return _stat_against_eta(
        summary, QUANTITIES, statistic="mean", error_bars=True, path=path,
        title="Means against η, error bars ±1 standard deviation (paper Figs. 4 and 6)",
    )


def std_figure(summary: pd.DataFrame, path: Path) -> Path:
    """Fig. 7: sample standard deviation (ddof = 1) of peak force, peak velocity and peak
    displacement against η."""
    order = [QUANTITY_BY_NAME[n] for n in ("peak_force", "peak_velocity", "peak_displacement")]
    return _stat_against_eta(
        summary, order, statistic="std", error_bars=False, path=path,
        title="Variability: standard deviations against η (paper Fig. 7)",
    )


def cvr_figure(summary: pd.DataFrame, path: Path) -> Path:
    """Fig. 8: the robotic joint's coefficient of variation ``Cvr = CvF + Cvv + Cvd``
    (paper eqs. 7–8) against η; sources of very different scale get a panel each."""
    sources = sorted_sources(summary["source"])
    profiles = _sorted_profiles(summary["profile"])
    etas = sorted(summary["eta"].astype(float).unique())
    groups = source_groups(summary, ["cvr"], sources)
    fig, axes = _new_figure(1, len(groups), width_in=6.0 * len(groups), height_in=4.4)
    for ax, shown in zip(axes, groups, strict=True):
        for source, profile, rows in _series(summary, shown, profiles):
            style, marker, _ = source_style(source)
            ax.plot(rows["eta"].to_numpy(float), rows["cvr"].to_numpy(float),
                    color=_profile_colour(profile), ls=style, marker=marker, ms=5, lw=1.4)
        ax.set_ylabel("Cvr = CvF + Cvv + Cvd [–]")
        _eta_axis(ax, etas)
        where = figure_text(f" — {', '.join(shown)}") if len(groups) > 1 else ""
        ax.set_title(f"Coefficient of variation of the robotic joint{where}", fontsize=10)
    _figure_legend(fig, profiles, sources)
    fig.suptitle("Cvr against η (paper Fig. 8)", fontsize=11)
    return _save(fig, path)


def damping_profiles_figure(
    constants: pd.DataFrame,
    *,
    c0_nms_per_rad: float,
    cmax_nms_per_rad: float,
    theta_max_rad: Mapping[float, float],
    path: Path,
    samples: Mapping[float, tuple[FloatArray, FloatArray]] | None = None,
) -> Path:
    """Fig. 3: the hyperbolic profile ``ch(θ) = c0 + (cmax − c0)(1 − e^(−η|θ−θ0|))`` (eq. 1)
    per η over ``0 … θmax(η)``, with the derived ``cp`` (×, at θmax) and ``cm`` (+, on the curve)
    marked.

    ``constants`` has columns ``eta, cp_nms_per_rad, cm_nms_per_rad`` (one source);
    ``theta_max_rad`` maps η to the mean peak displacement of its hyperbolic collisions;
    ``samples`` optionally maps η to logged ``(|θr − θ0|, damping)`` of one collision, drawn as
    open dots over the curve (the damping the controller actually applied; on the curve where
    it applied eq. 1), at most :data:`LOGGED_POINTS` per η.
    """
    fig, (ax,) = _new_figure(1, 1, width_in=9.0, height_in=4.2)
    cmap = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
    logged = False
    etas = sorted({float(e) for e in theta_max_rad} | {float(e) for e in constants["eta"]})
    top = max([*theta_max_rad.values(), 0.05])
    for i, eta in enumerate(etas):
        colour = cmap[i % len(cmap)]
        theta = np.linspace(0.0, 1.15 * top, 200)
        ch = c0_nms_per_rad + (cmax_nms_per_rad - c0_nms_per_rad) * (1 - np.exp(-eta * theta))
        row = constants[np.isclose(constants["eta"].astype(float), eta)]
        values = ("" if row.empty else f"  (cp = {float(row['cp_nms_per_rad'].iloc[0]):.2f}, "
                  f"cm = {float(row['cm_nms_per_rad'].iloc[0]):.2f})")
        ax.plot(theta, ch, color=colour, lw=1.6, label=f"ch, η = {eta:g}{values}")
        if samples and eta in samples:
            x, c = samples[eta]
            every = max(1, len(x) // LOGGED_POINTS)
            ax.plot(x[::every], c[::every], ls="none", marker="o", ms=3.5, mfc="white",
                    mec=colour, mew=1.0, zorder=3)
            logged = True
        if row.empty:
            continue
        cp = float(row["cp_nms_per_rad"].iloc[0])
        cm = float(row["cm_nms_per_rad"].iloc[0])
        theta_p = theta_max_rad.get(eta, np.nan)
        ax.plot([theta_p], [cp], marker="x", ms=9, mew=2, color=colour, ls="none")
        if eta > 0 and cmax_nms_per_rad > c0_nms_per_rad:
            ratio = (cm - c0_nms_per_rad) / (cmax_nms_per_rad - c0_nms_per_rad)
            theta_m = -np.log(1 - ratio) / eta if 0 <= ratio < 1 else np.nan
        else:
            theta_m = 0.0
        ax.plot([theta_m], [cm], marker="P", ms=8, color=colour, ls="none", mec="white")
    ax.plot([], [], marker="x", ls="none", color="#444444", label="cp (damping at peak angle)")
    ax.plot([], [], marker="P", ls="none", color="#444444", label="cm = (cp + c0)/2")
    if logged:
        ax.plot([], [], ls="none", marker="o", ms=3.5, mfc="white", mec="#444444",
                label="damping the controller logged\n(one collision per η)")
    ax.set_xlabel("|θr − θ0| (robot angle from collision onset) [rad]")
    ax.set_ylabel("damping ch [N·m·s/rad]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.set_title("Hyperbolic damping profiles with the derived constants (paper Fig. 3, "
                 "Table I)", fontsize=10)
    return _save(fig, path)


@dataclass(frozen=True, kw_only=True, eq=False)
class Trace:
    """One collision's signals, time from its onset [s], angle from its onset value [rad]."""

    source: str
    label: str
    t_s: FloatArray
    force_n: FloatArray
    theta_r_rad: FloatArray
    omega_r_rad_s: FloatArray
    omega_e_rad_s: FloatArray
    damping_nms_per_rad: FloatArray | None = None


def force_trace_figure(trace: Trace, path: Path, *, title: str = "") -> Path:
    """Fig. 5: a raw force reading and the relative angular velocity ``θ̇r − θ̇e`` of one
    collision."""
    fig, (ax,) = _new_figure(1, 1, width_in=7.0, height_in=3.8)
    ax.plot(trace.t_s * 1e3, trace.force_n, color="#1f77b4", lw=1.2)
    ax.set_xlabel("time from collision onset [ms]")
    ax.set_ylabel("contact force F [N]", color="#1f77b4")
    ax.tick_params(axis="y", labelcolor="#1f77b4")
    ax.grid(True, alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(trace.t_s * 1e3, trace.omega_r_rad_s - trace.omega_e_rad_s, color="#d62728",
             lw=1.0, ls="--")
    ax2.set_ylabel("relative velocity θ̇r − θ̇e [rad/s]", color="#d62728")
    ax2.tick_params(axis="y", labelcolor="#d62728")
    ax.set_title(figure_text(
        title or f"Raw force and relative velocity, {trace.label} (paper Fig. 5)"),
                 fontsize=10)
    return _save(fig, path)


def overlay_figure(traces: Sequence[Trace], path: Path, *, title: str) -> Path:
    """One condition's representative collision from each source, aligned at onset: force,
    robot displacement ``θr − θr(t_on)`` and robot velocity ``θ̇r`` against time."""
    fig, axes = _new_figure(3, 1, width_in=7.0, height_in=7.0, fixed=True)
    panels = (
        ("force_n", "force F [N]"),
        ("theta_r_rad", "θr − θr(t_on) [rad]"),
        ("omega_r_rad_s", "θ̇r [rad/s]"),
    )
    for ax, (field, label) in zip(axes, panels, strict=True):
        for trace in traces:
            style, _, colour = source_style(trace.source)
            ax.plot(trace.t_s * 1e3, getattr(trace, field), color=colour, ls=style, lw=1.3,
                    label=figure_text(trace.label))
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time from collision onset [ms]")
    if traces:
        axes[0].legend(fontsize=8, loc="upper right")
    fig.suptitle(figure_text(title), fontsize=11)
    return _save(fig, path)


def distribution_figure(trials: pd.DataFrame, path: Path) -> Path:
    """Each metric's per-collision values per condition (box: quartiles and 1.5·IQR whiskers;
    points: every complete collision), sources side by side within a condition."""
    data = trials[trials["complete"].astype(bool)]
    sources = sorted_sources(data["source"])
    profiles = _sorted_profiles(data["profile"])
    conditions = sorted({(float(e), p) for p, e in zip(data["profile"], data["eta"],
                                                        strict=True)},
                        key=lambda c: (c[0], profiles.index(c[1])))
    width_in = min(14.0, max(7.0, 0.55 * len(conditions) * max(1, len(sources)) + 2))
    fig, axes = _new_figure(len(QUANTITIES), 1, width_in=width_in,
                            height_in=2.4 * len(QUANTITIES))
    rng = np.random.default_rng(0)  # jitter only
    width = 0.8 / max(1, len(sources))
    for ax, quantity in zip(axes, QUANTITIES, strict=True):
        for si, source in enumerate(sources):
            _, marker, _ = source_style(source)
            by_source = data[data["source"] == source]
            groups, positions, colours = [], [], []
            for ci, (eta, profile) in enumerate(conditions):
                sel = by_source[(by_source["profile"] == profile)
                                & np.isclose(by_source["eta"].astype(float), eta)]
                values = sel[quantity.column].to_numpy(float)
                values = values[np.isfinite(values)]
                if values.size == 0:
                    continue
                x = ci + (si - (len(sources) - 1) / 2) * width
                groups.append(values)
                positions.append(x)
                colours.append(_profile_colour(profile))
                jitter = rng.uniform(-0.25, 0.25, values.size) * width
                ax.plot(x + jitter, values, ls="none", marker=marker, ms=3.5,
                        color=_profile_colour(profile), alpha=0.9)
            if not groups:
                continue
            box = ax.boxplot(groups, positions=positions, widths=0.8 * width,
                             patch_artist=True, showfliers=False, manage_ticks=False,
                             medianprops={"color": "#222222"})
            for patch, colour in zip(box["boxes"], colours, strict=True):
                patch.set(facecolor=colour, alpha=0.3)
        ax.set_xticks(range(len(conditions)))
        ax.set_xticklabels([f"{_short(p)}\nη={e:g}" for e, p in conditions], fontsize=8)
        ax.set_ylabel(f"{quantity.label}\n[{quantity.unit}]", fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
    if len(sources) > 1:
        handles = [Line2D([], [], ls="none", marker=source_style(s)[1], color="#555555",
                          label=figure_text(s)) for s in sources]
        axes[0].legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0),
                       title="source\n(left → right)", title_fontsize=8)
    fig.suptitle("Per-collision distributions per condition (complete collisions)", fontsize=11)
    return _save(fig, path)


def _short(profile: str) -> str:
    return {"hyperbolic": "ch", "medium_constant": "cm", "peak_constant": "cp"}.get(
        profile, profile)
