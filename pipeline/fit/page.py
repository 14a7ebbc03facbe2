"""The fit page of ``rigtwin identify``: ``DIR/index.html`` and ``DIR/figures/fit_*.png``.

One self-contained HTML page (inline CSS, no script, figures embedded as ``data:`` URIs and linked
to their PNGs): the parameter table with initial values, fitted values and 95 % intervals (or why
a parameter is not identifiable); the optimisation trace (cost and parameters per evaluation);
recorded signals beside the twin before and after the fit for a few collisions; the residuals
(distribution per signal, per-collision RMS before and after); the held-out validation; the
alignment estimates per log (load-cell delay and offset, contact offsets, residual delay).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline import __version__
from rigtwin.pipeline.fit.problem import LogData
from rigtwin.pipeline.fit.result import FitResult
from rigtwin.pipeline.fit.variation_page import predictive_html
from rigtwin.pipeline.report.page import embedded_figure, esc, render_page, table
from rigtwin.pipeline.storage.atomic import atomic_output

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["DRAWING_MODULES", "Figures", "draw_figures", "write_fit_page"]

DRAWING_MODULES = ("matplotlib.figure", "rigtwin.pipeline.report.figures")
"""What drawing a figure imports; only where the figures are drawn (a pool's workers, with more
than one worker: the command's process then needs none of it)."""

FloatArray = npt.NDArray[np.float64]
DPI = 100
_LOG_C, _BEFORE_C, _AFTER_C = "#222222", "#999999", "#d62728"


@dataclass(frozen=True)
class _Drawing:
    """One figure of the page: its numbers, gathered from the result here, and the module-level
    function that draws them (so the drawing can run in a worker process)."""

    draw: Callable[..., Figure]
    data: dict[str, Any]
    path: Path


def _new_figure(figsize: tuple[float, float]) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, dpi=DPI, layout="constrained")


def _draw(drawing: _Drawing) -> Path:
    fig = drawing.draw(**drawing.data)
    with atomic_output(drawing.path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return drawing.path


def _draw_all(drawings: Sequence[_Drawing], executor: Executor | None) -> list[Future[Path]]:
    """Draw every figure: in ``executor``'s worker processes when one is given (they are
    independent, and drawing is most of the page's time; the futures are returned), else here,
    in turn."""
    if executor is None:
        for drawing in drawings:
            _draw(drawing)
        return []
    return [executor.submit(_draw, drawing) for drawing in drawings]


@dataclass(frozen=True, kw_only=True)
class Figures:
    """The fit page's figures, drawn or being drawn (:func:`draw_figures`)."""

    residuals: Path
    trace: Path
    examples: list[tuple[Path, str]]
    """Each example collision's figure and its caption."""
    structures: Path | None
    """The candidate structures' figure, when there are several."""
    pending: list[Future[Path]]

    def wait(self) -> None:
        """Once every figure is written (a drawing's error is raised here)."""
        for future in self.pending:
            future.result()


def draw_figures(result: FitResult, out: Path, executor: Executor | None = None) -> Figures:
    """Start drawing the fit page's figures of ``result`` into ``out/figures``: in
    ``executor``'s worker processes when one is given (a local pool: the workers write the
    files, and this returns at once), else here. The figures do not depend on the PyBullet
    confirmation, so they can be drawn while it runs."""
    figs = Path(out) / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    # the residuals' figure takes longest: first, so the others fill the other workers
    drawings = [_residual_drawing(result, figs / "fit_residuals.png"),
                _trace_drawing(result, figs / "fit_trace.png")]
    examples = []
    for j, (log, pos) in enumerate(_examples(result)):
        drawing, caption = _signals_drawing(result, log, pos, figs / f"fit_signals_{j + 1}.png")
        drawings.append(drawing)
        examples.append((drawing.path, caption))
    structures = None
    if result.structures:
        drawings.append(_phases_drawing(result, figs / "fit_phases.png"))
        if len(result.structures) > 1:
            drawings.append(_structures_drawing(result, figs / "fit_structures.png"))
            structures = drawings[-1].path
    return Figures(residuals=drawings[0].path, trace=drawings[1].path, examples=examples,
                   structures=structures, pending=_draw_all(drawings, executor))


def _trace_drawing(result: FitResult, path: Path) -> _Drawing:
    series = []
    evaluations = [t.evaluation for t in result.trace]
    for spec in result.problem.fitted:
        init = result.initial[spec.key]
        vals = np.array([t.values[spec.key] for t in result.trace])
        rel = vals / init if abs(init) > 1e-12 else vals / spec.scale
        series.append((f"{spec.key} ({'÷ initial' if abs(init) > 1e-12 else '÷ scale'})", rel))
    return _Drawing(_trace_figure, {"evaluations": evaluations,
                                    "cost": np.array([t.cost for t in result.trace]),
                                    "series": series}, path)


def _trace_figure(evaluations: list[int], cost: FloatArray,
                  series: list[tuple[str, FloatArray]]) -> Figure:
    fig = _new_figure((8.0, 5.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.semilogy(evaluations, cost, "o-", color="#1f77b4", ms=3, lw=1,
                 label="cost at each evaluation")
    ax1.semilogy(evaluations, np.minimum.accumulate(cost), color="#ff7f0e", lw=1.5,
                 label="best so far")
    ax1.set_ylabel("cost ½Σ(r/σ)²")
    ax1.legend(fontsize=8)
    ax1.grid(True, alpha=0.3)
    for label, rel in series:
        ax2.plot(evaluations, rel, "o-", ms=3, lw=1, label=label)
    ax2.set_xlabel("evaluation")
    ax2.set_ylabel("parameter ÷ initial")
    ax2.legend(fontsize=8)
    ax2.grid(True, alpha=0.3)
    fig.suptitle("Optimisation trace (trust-region reflective)", fontsize=11)
    return fig


_ERRORS = (("nrmse_theta_r", "NRMSE(θr)"), ("nrmse_force", "NRMSE(F)"),
           ("peak_force_error_pct", "|peak-force error| / 100"))


def _structures_drawing(result: FitResult, path: Path) -> _Drawing:
    names = list(result.structures)
    errors = [(label, [result.structures[n]["held_out"].get(key, math.nan)
                       * (0.01 if key == "peak_force_error_pct" else 1.0) for n in names])
              for key, label in _ERRORS]
    bic = np.array([result.structures[n]["criterion"]["bic"] for n in names])
    return _Drawing(_structures_figure, {"names": names, "selected": result.selected,
                                         "errors": errors, "bic": bic}, path)


def _structures_figure(names: list[str], selected: str, errors: list[tuple[str, list[float]]],
                       bic: FloatArray) -> Figure:
    """Held-out errors of every candidate structure (bars) and its BIC relative to the lowest."""
    fig = _new_figure((8.0, 3.6))
    ax1, ax2 = fig.subplots(1, 2)
    x = np.arange(len(names))
    for j, (label, vals) in enumerate(errors):
        ax1.bar(x + (j - 1) * 0.27, vals, width=0.27, label=label)
    ax1.set_xticks(x, [n + (" ✓" if n == selected else "") for n in names], fontsize=8)
    ax1.set_ylabel("held-out error (mean)")
    ax1.legend(fontsize=7)
    ax1.grid(True, axis="y", alpha=0.3)
    ax2.bar(x, bic - bic.min(), color="#7f7f7f")
    ax2.set_xticks(x, names, fontsize=8)
    ax2.set_ylabel("BIC − lowest BIC")
    ax2.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"Candidate structures (selected: {selected})", fontsize=11)
    return fig


_PHASES = ("approach", "contact", "rebound", "rest")


def _phases_drawing(result: FitResult, path: Path) -> _Drawing:
    rows = []
    for name in result.structures:
        ph = result.structures[name].get("diagnostics", {}).get("phases", {})
        rows.append((name, [[(ph.get(p, {}).get(sig, {}).get("rms") or math.nan)
                             for p in _PHASES] for sig in ("theta_r", "force")]))
    return _Drawing(_phases_figure, {"rows": rows}, path)


def _phases_figure(rows: list[tuple[str, list[list[float]]]]) -> Figure:
    """Per structure, the RMS of the normalised θr and F residuals in each phase."""
    fig = _new_figure((8.0, 1.0 + 1.8 * len(rows)))
    axes = np.atleast_1d(fig.subplots(len(rows), 1, sharex=True))
    x = np.arange(len(_PHASES))
    for ax, (name, per_signal) in zip(axes, rows, strict=True):
        for j, (vals, label) in enumerate(zip(per_signal, ("θr", "F"), strict=True)):
            ax.bar(x + (j - 0.5) * 0.4, vals, width=0.4, label=label)
        ax.set_ylabel(name, fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xticks(x, _PHASES)
    fig.suptitle("RMS residual ÷ noise level, by phase (training collisions)", fontsize=11)
    return fig


def _structures_html(result: FitResult, figure: Path | None, out: Path) -> str:
    if not result.structures:
        return ""
    rows = []
    for name, e in result.structures.items():
        h, vb = e["held_out"], e.get("versus_best") or {}
        loop = e.get("loop") or {}
        extra = (f"delay {loop['controller_delay_periods']}, average "
                 f"{loop['velocity_average_samples']}" if loop else "")
        rows.append([
            f"<b>{esc(name)}</b>" if name == result.selected else esc(name),
            esc(e["description"] + (f" ({extra})" if extra else "")), str(e["n_parameters"]),
            _num(h.get("nrmse_theta_r", math.nan), 3), _num(h.get("nrmse_force", math.nan), 3),
            _num(h.get("peak_force_error_pct", math.nan), 3), _num(e["criterion"]["aic"], 7),
            _num(e["criterion"]["bic"], 7),
            "selected" if name == result.selected else
            ("yes" if vb.get("within_noise") else "no")])
    text = ("<h2>Model structure</h2><p>" + esc(result.selection.get("rule", "")) + ".</p>"
            + table(["structure", "terms", "parameters", "held-out NRMSE(θr)", "NRMSE(F)",
                     "|peak-force error| [%]", "AIC", "BIC", "within noise of the best"],
                    rows, cls="num"))
    text += _criteria_note(result)
    if figure is not None:
        text += _img(figure, out, "held-out errors per structure (left: what selects) and BIC "
                                  "(right: on the training residuals, which favour the richer "
                                  "structures)")
    notes = [f"<li><b>{esc(name)}</b>: {esc(note)}</li>"
             for name, e in result.structures.items()
             for note in e.get("diagnostics", {}).get("notes", [])]
    text += ("<h3>Mismatch diagnostics</h3><p>Residuals by phase (approach, contact, rebound, "
             "at rest after the collision), and the term their structure suggests is missing:"
             "</p>" + (f"<ul>{''.join(notes)}</ul>" if notes else "<p>no structured residual "
                                                                   "found.</p>"))
    text += _img(out / "figures" / "fit_phases.png", out, "residuals by phase per structure")
    return text


# ---------------------------------------------------------------- why held-out scores choose


def _held_out_words(result: FitResult) -> str:
    """`` Selected structure: coulomb; held-out peak-force error 10.9 % → 3.2 %.``, from what
    the fit holds (empty where it holds neither)."""
    words = []
    if result.selected:
        words.append(f"Selected structure: <b>{esc(result.selected)}</b>")
    error = (result.validation or {}).get("peak_force_error_pct") or {}
    before = (error.get("before") or {}).get("mean_abs")
    after = (error.get("after") or {}).get("mean_abs")
    if isinstance(before, float | int) and isinstance(after, float | int) and math.isfinite(
            float(before)) and math.isfinite(float(after)):
        words.append(f"mean held-out |peak-force error| {_num(before, 3)} % with the initial "
                     f"parameters → {_num(after, 3)} % fitted")
    return (" " + "; ".join(words) + ".") if words else ""


def _gap(value: float) -> str:
    """A difference of AIC or BIC: whole units with thin grouping from 100 on."""
    return f"{value:,.0f}".replace(",", " ") if abs(value) >= 100 else f"{value:.3g}"


def _criteria_note(result: FitResult) -> str:
    """Where AIC or BIC prefers another structure than the selected one, why the held-out
    scores decide: one paragraph (``id='criteria'``), empty where they agree."""
    structures = result.structures
    if not structures or result.selected not in structures:
        return ""
    lowest = {name: min(structures, key=lambda s: structures[s]["criterion"][name])
              for name in ("aic", "bic")}
    others = {name: best for name, best in lowest.items() if best != result.selected}
    if not others:
        return ""
    selected = structures[result.selected]["criterion"]
    gaps = {name: selected[name] - structures[best]["criterion"][name]
            for name, best in others.items()}
    if len(set(others.values())) == 1:
        best = next(iter(others.values()))
        names = " and ".join(name.upper() for name in others)
        verb = "favour" if len(others) > 1 else "favours"
        by = " and ".join(_gap(gap) for gap in gaps.values())
        which = [f"{names} {verb} <b>{esc(best)}</b> (by {by})"]
    else:
        which = [f"{name.upper()} favours <b>{esc(best)}</b> (by {_gap(gaps[name])})"
                 for name, best in others.items()]
    n = int(selected.get("n_residuals", 0))
    samples = f"{n:,}".replace(",", " ") + " samples" if n else "samples"
    n_held_out = result.selection.get("n_held_out")
    if n_held_out == 0:
        return (
            "<p class='note' id='criteria'><b>Why AIC/BIC do not choose the structure.</b> "
            f"{' and '.join(which)} over the selected <b>{esc(result.selected)}</b>, but they "
            f"are computed on the training residuals ({samples}, correlated within each "
            "collision, while both criteria count every sample as independent evidence), so "
            "they favour the richest structure almost whatever the data. With no held-out "
            "collision (<code>--holdout 0</code>) nothing can show that a richer structure "
            "predicts better, and the simplest candidate is kept.</p>")
    held = (f"the {n_held_out} held-out collisions" if n_held_out else "the held-out collisions")
    return (
        "<p class='note' id='criteria'><b>Why the held-out scores, not AIC/BIC, choose the "
        f"structure.</b> {' and '.join(which)} over the selected <b>{esc(result.selected)}</b>. "
        f"AIC and BIC are computed on the training residuals, {samples} that are "
        "correlated within each collision (the same strike sampled at 1 kHz), whereas both "
        "criteria count every sample as independent evidence: their penalty per parameter (2, or "
        "ln n) is then tiny beside the drop in the residual sum that any extra term buys by "
        "fitting the noise and the unmodelled details of these very strikes, so they favour the "
        "richest structure almost whatever the data. The held-out score measures what a "
        "structure is for, predicting strikes it was not fitted to, on "
        f"{held}, with a paired bootstrap that says whether a richer structure is better by "
        "more than the noise; where it is not, the simpler one is kept (and the reported "
        "intervals span the candidates that cannot be told apart).</p>")


def _adequacy_html(result: FitResult) -> str:
    """The verdict first, in plain words: whether the twin explains the logs, which evidence
    says it does not and which parameters that touches; and, when the structures the data
    cannot tell apart disagree, that the data cannot choose between them."""
    a, parts = result.adequacy, []
    if a and not a.get("adequate", True):
        reasons = "".join(f"<li>{esc(r)}</li>" for r in a.get("reasons", []))
        parts.append(
            '<div class="bad"><h2>The twin does not explain these logs</h2><p>None of the '
            "fitted structures reproduces what the rig did, so the parameters have taken up a "
            "law the twin lacks: <b>" + esc(", ".join(a.get("affected", [])) or "all of them")
            + "</b> may be biased. Their 95 % intervals below are widened by the spread the "
            "evidence shows (" + esc(a.get("interval_rule", "")) + "). The evidence:</p><ul>"
            + reasons + "</ul></div>")
    elif a:
        parts.append('<p class="ok">The twin explains these logs: no evidence of a missing '
                     "term (held-out errors, refits on disjoint parts of the campaign, residuals "
                     "by phase, the PyBullet confirmation).</p>")
    note = result.selection.get("undecided_note")
    if note:
        parts.append(f'<p class="bad"><b>The data cannot choose between structures:</b> '
                     f"{esc(note)}.</p>")
    return "".join(parts)


def _examples(result: FitResult, n: int = 4) -> list[tuple[LogData, int]]:
    """(log, window position) pairs, the first training window of distinct logs: one of every
    profile first (so the page shows each damping profile), then distinct conditions, then any;
    at least ``n`` where there are as many logs, and never fewer than the profiles."""
    logs = [log for log in result.problem.logs if any(log.train)]
    n = max(n, len({log.condition[0] for log in logs}))
    picks: list[LogData] = []
    for key in (lambda log: log.condition[0], lambda log: log.condition, id):
        seen = {key(log) for log in picks}
        for log in logs:
            if len(picks) < n and all(log is not p for p in picks) and key(log) not in seen:
                seen.add(key(log))
                picks.append(log)
    return [(log, 0) for log in picks]


def _signals_caption(log: LogData, collision: int) -> str:
    profile, eta, damping = log.condition
    constant = "" if damping is None else f", c = {damping:g} N·m·s/rad"
    return (f"{log.name}, collision {collision} ({profile}, η = {eta:g}{constant}): the robot "
            "angle θr, the contact force F and the plate's angle error θe − θe,log of the "
            "hardware log (black, solid) beside the twin with the initial (grey, dotted) and the "
            "identified parameters (red, dashed), from 30 ms before the onset")


def _signals_drawing(result: FitResult, log: LogData, position: int,
                     path: Path) -> tuple[_Drawing, str]:
    """The figure of one collision before and after the fit, and its caption."""
    ev = result.evaluator
    windows = ev.selected(log, held_out=False)
    w = windows[position]
    before = ev.robot_outputs(log, result.initial)[position]
    after = ev.robot_outputs(log, result.values)[position]
    sl = slice(w.index, w.index + len(w.t_s))
    te_before = ev.environment(log, result.initial)[sl]
    te_after = ev.environment(log, result.values)[sl]
    rows = [
        ("θr [rad]", w.theta_r_rad, before[0], after[0]),
        ("F [N]", w.force_n, ev.predicted_force(w, before[2], log, result.initial),
         ev.predicted_force(w, after[2], log, result.values)),
        ("θe − θe,log [mrad]", np.zeros_like(w.t_s), 1e3 * (te_before - w.theta_e_rad),
         1e3 * (te_after - w.theta_e_rad)),
    ]
    title = (f"{log.name}, collision {w.collision} ({log.condition[0]}, η = "
             f"{log.condition[1]:g}): before and after")
    return (_Drawing(_signals_figure, {"t_ms": (w.t_s - w.onset_s) * 1e3, "rows": rows,
                                       "title": title}, path),
            _signals_caption(log, w.collision))


def _signals_figure(t_ms: FloatArray, rows: list[tuple[str, FloatArray, FloatArray, FloatArray]],
                    title: str) -> Figure:
    fig = _new_figure((8.0, 7.0))
    axes = fig.subplots(3, 1, sharex=True)
    for ax, (label, meas, b, a) in zip(axes, rows, strict=True):
        ax.plot(t_ms, meas, color=_LOG_C, lw=1.2, label="hardware log")
        # the twin dashed, as in every figure of rigtwin's pages; its initial run dotted grey
        ax.plot(t_ms, b, color=_BEFORE_C, lw=1.2, ls=":", label="twin, initial parameters")
        ax.plot(t_ms, a, color=_AFTER_C, lw=1.2, ls="--", label="twin, identified parameters")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time from collision onset [ms]")
    from rigtwin.pipeline.report.figures import figure_text

    fig.suptitle(figure_text(title), fontsize=11)
    return fig


def _residual_drawing(result: FitResult, path: Path) -> _Drawing:
    ev = result.evaluator
    chunks: dict[str, list[FloatArray]] = {"θr": [], "F": [], "θe": []}
    rms: dict[str, list[tuple[float, float]]] = {"θr": [], "F": []}
    for log in result.problem.logs:
        nz = log.noise
        outs_b = ev.robot_outputs(log, result.initial)
        outs_a = ev.robot_outputs(log, result.values)
        for w, ob, oa in zip(ev.selected(log, held_out=False), outs_b, outs_a, strict=True):
            ra = (oa[0] - w.theta_r_rad) / nz.theta_r_rad
            fa = (ev.predicted_force(w, oa[2], log, result.values) - w.force_n) / nz.force_n
            rb = (ob[0] - w.theta_r_rad) / nz.theta_r_rad
            fb = (ev.predicted_force(w, ob[2], log, result.initial) - w.force_n) / nz.force_n
            chunks["θr"].append(ra)
            chunks["F"].append(fa[np.isfinite(fa)])
            rms["θr"].append((float(np.sqrt(np.mean(rb**2))), float(np.sqrt(np.mean(ra**2)))))
            rms["F"].append((float(np.sqrt(np.nanmean(fb**2))),
                             float(np.sqrt(np.nanmean(fa**2)))))
        mask = log.cycle_mask(held_out=False)
        re = (ev.environment(log, result.values) - log.signals.theta_e_rad) / nz.theta_e_rad
        chunks["θe"].append(re[mask & np.isfinite(re)])
    # the distributions go to the drawing as their histograms, not as every sample
    histograms = []
    for name, parts in chunks.items():
        values = np.concatenate(parts) if parts else np.zeros(1)
        lim = float(np.percentile(np.abs(values), 99.5)) or 1.0
        histograms.append((name, *np.histogram(np.clip(values, -lim, lim), bins=80)))
    pairs = {name: np.array(v) if v else np.zeros((0, 2)) for name, v in rms.items()}
    return _Drawing(_residual_figure, {"histograms": histograms, "pairs": pairs}, path)


def _residual_figure(histograms: list[tuple[str, npt.NDArray[np.int64], FloatArray]],
                     pairs: dict[str, FloatArray]) -> Figure:
    fig = _new_figure((9.0, 6.5))
    axes = fig.subplots(2, 3)
    for ax, (name, counts, edges) in zip(axes[0], histograms, strict=True):
        ax.hist(edges[:-1], edges, weights=counts, color="#1f77b4")
        ax.set_title(f"{name} residual ÷ noise (after)", fontsize=9)
        ax.set_xlabel(f"{name} residual ÷ noise level [1]")
        ax.set_ylabel("samples (log scale)")
        ax.set_yscale("log")
    for ax, name in zip(axes[1][:2], ("θr", "F"), strict=True):
        pair = pairs[name]
        idx = np.arange(len(pair))
        # one marker line per series: a bar per collision takes seconds to draw for a long log
        ax.plot(idx, pair[:, 0], ls="none", marker="o", ms=3, color=_BEFORE_C, label="initial")
        ax.plot(idx, pair[:, 1], ls="none", marker="o", ms=3, color=_AFTER_C,
                label="identified")
        ax.set_yscale("log")
        ax.set_title(f"RMS {name} residual ÷ noise, per collision", fontsize=9)
        ax.set_xlabel("training collision")
        ax.set_ylabel("RMS residual ÷ noise level [1]")
        ax.legend(fontsize=7)
    axes[1][2].axis("off")
    fig.suptitle("Residuals (normalised by each log's noise level)", fontsize=11)
    return fig


# ---------------------------------------------------------------- HTML


def _num(value: Any, digits: int = 5) -> str:
    if value is None:
        return "—"
    if isinstance(value, float) and not math.isfinite(value):
        return "—"
    if isinstance(value, float | int) and not isinstance(value, bool):
        return f"{value:.{digits}g}"
    return esc(value)


def _plain(message: str) -> str:
    """scipy's status message without its reStructuredText backticks (``ftol`` → ftol)."""
    return message.replace("`", "")


def _img(path: Path, out: Path, caption: str) -> str:
    return embedded_figure(path, out, alt=caption, caption_html=esc(caption))


_PARAMETER_HEADER = ["parameter", "unit", "initial", "identified", "change", "95 % CI",
                     "s.e. (JᵀJ)", "s.e. (cluster)"]
_ACROSS_HEADER = [*_PARAMETER_HEADER[:5], "95 % CI (across structures)",
                  "95 % CI (selected structure)", "structures", *_PARAMETER_HEADER[6:]]
"""The header when the intervals account for the structure choice (``--structure``)."""


def _ci(ci: list[float] | None, e: dict[str, Any]) -> str:
    return (f"[{_num(ci[0])}, {_num(ci[1])}]" if ci else
            f'<span class="bad">not identifiable: {esc(e.get("reason", ""))}</span>')


def _parameter_header(entries: dict[str, Any]) -> list[str]:
    across = any("ci95_within_structure" in e for e in entries.values())
    return _ACROSS_HEADER if across else _PARAMETER_HEADER


def _parameter_rows(result: FitResult, entries: dict[str, Any] | None = None) -> list[list[str]]:
    rows = []
    entries = result.parameters if entries is None else entries
    across = _parameter_header(entries) is _ACROSS_HEADER
    for key, e in entries.items():
        change = (100.0 * (e["value"] - e["initial"]) / e["initial"]
                  if abs(e["initial"]) > 1e-12 else math.nan)
        rows.append([
            f"<code>{esc(key)}</code>", esc(e["unit"]), _num(e["initial"]), _num(e["value"]),
            _num(change, 3) + (" %" if math.isfinite(change) else ""), _ci(e["ci95"], e),
            *([_ci(e.get("ci95_within_structure"), e), _spanned(e)] if across else []),
            _num(e.get("std_error_classic"), 3), _num(e.get("std_error_cluster"), 3),
        ])
    return rows


def _spanned(e: dict[str, Any]) -> str:
    """What an interval spans: the structures within noise, or, widened because the twin does
    not explain the logs, every fit of the evidence."""
    text = esc(", ".join(e.get("ci95_structures", [])))
    if e.get("ci95_evidence"):
        text += ('; <span class="bad">widened (the twin does not explain these logs) over '
                 + esc(", ".join(e["ci95_evidence"])) + "</span>")
    return text


def _validation_html(v: dict[str, Any]) -> str:
    if not v.get("n_collisions"):
        return f"<p>{esc(v.get('note', 'no validation'))}</p>"
    rows = []
    for name, label in (("theta_r", "θr"), ("omega_r", "θ̇r"), ("theta_e", "θe"),
                        ("force", "F")):
        b, a = v["nrmse"][name]["before"], v["nrmse"][name]["after"]
        rows.append([label, _num(b["mean"], 3), _num(a["mean"], 3), _num(b["max"], 3),
                     _num(a["max"], 3)])
    pk = v["peak_force_error_pct"]
    rows.append(["|peak-force error| [%]", _num(pk["before"]["mean_abs"], 3),
                 _num(pk["after"]["mean_abs"], 3), _num(pk["before"]["max_abs"], 3),
                 _num(pk["after"]["max_abs"], 3)])
    return (f"<p>{v['n_collisions']} held-out collisions (seeded split, seed {v['seed']}, "
            f"fraction {v['fraction']:g} per log). NRMSE = {esc(v['nrmse_definition'])}.</p>"
            + table(["signal", "NRMSE before (mean)", "after (mean)", "before (max)",
                     "after (max)"], rows, cls="num"))


def _confirmation_html(c: dict[str, Any], v: dict[str, Any]) -> str:
    """The PyBullet twin's check of a batched fit: its errors at the optimum beside the
    batch's."""
    if not c:
        return ""
    held = c.get("held_out") or {}
    text = ("<h3>Confirmed by the PyBullet twin</h3><p>The fit's inner loop is the numpy batch "
            "of every collision window (the twin's step scheme, each window from its recorded "
            f"start state); the PyBullet twin replayed every log once at the optimum "
            f"({c['twin_runs']} replays).</p>")
    if not held or not v.get("n_collisions"):
        return text
    rows = [[label, _num(v["nrmse"][name]["after"]["mean"], 3), _num(held[name]["mean"], 3)]
            for name, label in (("theta_r", "θr"), ("omega_r", "θ̇r"), ("force", "F"))]
    rows.append(["|peak-force error| [%]",
                 _num(v["peak_force_error_pct"]["after"]["mean_abs"], 3),
                 _num(held["peak_force_error_pct"]["mean_abs"], 3)])
    return text + table(["held out, after the fit", "batch (mean NRMSE)", "PyBullet twin"],
                        rows, cls="num")


def _alignment_html(result: FitResult) -> str:
    rows = []
    for name, a in result.alignment.items():
        eps = a["contact_offset_rad"]
        rows.append([
            esc(name), esc(f"{a['condition'][0]} η={a['condition'][1]:g}"),
            str(a["n_collisions"]), _num(a["load_cell_delay_s"] * 1e3, 3),
            _num(a["load_cell_delay_applied_s"] * 1e3, 3), _num(a["force_offset_applied_n"], 3),
            f"{_num(eps['mean'] * 1e3, 3)} ± {_num(eps['std'] * 1e3, 3)}",
            _num(a["residual_delay_ms"]["median"], 3), _num(a["residual_delay_ms"]["max_abs"], 3),
        ])
    return table(["log", "condition", "collisions", "load-cell delay (estimated) [ms]",
                  "applied [ms]", "force offset [N]", "contact offset ε [mrad]",
                  "residual delay median [ms]", "max |·| [ms]"], rows, cls="num")


def write_fit_page(result: FitResult, out: Path, *, executor: Executor | None = None,
                   figures: Figures | None = None) -> Path:
    """Write the fit page of ``result`` into ``out``; return the page's path. Its ``figures``
    when they were started already (:func:`draw_figures`), else they are drawn now (in
    ``executor``'s worker processes when one is given)."""
    out = Path(out)
    if figures is None:
        figures = draw_figures(result, out, executor)
    figures.wait()
    parts: list[str] = []
    residuals, trace, examples, structures = (figures.residuals, figures.trace,
                                              figures.examples, figures.structures)
    p = result.problem
    status = ('<span class="ok">converged</span>' if result.converged else
              '<span class="bad">NOT converged</span>')
    parts.append(
        f"<p id='verdict'>{status} ({esc(_plain(result.message))}) after {result.nfev} "
        "evaluations and "
        f"{result.iterations} Jacobians, {result.seconds:.1f} s on {result.workers} worker(s); "
        f"cost {_num(result.initial_cost)} → {_num(result.cost)} over {result.n_residuals} "
        f"residuals from {p.n_train} collisions of {len(p.logs)} logs "
        f"({p.n_holdout} held out). Model: {esc(p.model)}. rigtwin {esc(__version__)}."
        f"{_held_out_words(result)}</p>")
    parts.append(_adequacy_html(result))
    for warning in result.warnings:
        parts.append(f'<p class="bad"><b>Note:</b> {esc(warning)}</p>')
    parts.append(_structures_html(result, structures, out))
    parts.append("<h2>Parameters</h2>" + (f"<p>Of the selected structure, "
                                          f"<b>{esc(result.selected)}</b>.</p>"
                                          if result.selected else ""))
    parts.append(table(_parameter_header(result.parameters), _parameter_rows(result),
                       cls="num"))
    if result.nuisance:
        parts.append("<h3>Nuisance parameters</h3><p>Fitted with the parameters above (one "
                     "Jacobian: the intervals above account for them) and reported apart "
                     "(<code>--nuisance</code>; <code>--nuisance none</code> holds them at their "
                     "nominal values).</p>")
        parts.append(table(_parameter_header(result.nuisance),
                           _parameter_rows(result, result.nuisance), cls="num"))
    parts.append("<p>Intervals: the wider of the classical <code>s²(JᵀJ)⁻¹</code> and the "
                 "cluster-robust (one cluster per collision) estimate at the optimum, times "
                 "Student's t quantile with one degree of freedom fewer than the clusters (a "
                 "small-sample correction: few strikes estimate the error only roughly). A "
                 "parameter "
                 "is flagged not identifiable, with no interval, when its Jacobian column "
                 "vanishes, it lies in a near-null direction of J, or its interval exceeds ±50 % "
                 "of its value."
                 + (" Across structures: " + esc(result.selection["interval_rule"]) + "; the "
                    "±50 % rule applies to that interval too."
                    if "interval_rule" in result.selection else "") + "</p>")
    parts.append("<h2>Held-out validation</h2>" + _validation_html(result.validation))
    parts.append(_confirmation_html(result.confirmation, result.validation))
    parts.append(predictive_html(result, out))
    parts.append("<h2>Optimisation trace</h2>" + _img(trace, out, "cost and parameters per "
                                                      "evaluation"))
    parts.append("<h2>Signals before and after</h2>")
    for path, caption in examples:
        parts.append(_img(path, out, caption))
    parts.append("<h2>Residuals</h2>" + _img(
        residuals, out, "top: the distribution of every training sample's residual (twin − "
        "log) divided by its log's noise level, after the fit, for θr, F and θe; bottom: the "
        "RMS of those residuals per training collision, with the initial (grey) and the "
        "identified (red) parameters"))
    parts.append("<h2>Alignment</h2>" + _alignment_html(result))
    parts.append("<p>Files: <a href=\"identification.json\">identification.json</a>, "
                 "<a href=\"identified.toml\">identified.toml</a> (a <code>[rig]</code> table "
                 "to reuse as a manifest override).</p>")
    page = render_page(title=f"Identification: the twin fitted to {p.dataset or 'the dataset'}",
                       subtitle=f"rigtwin identify · rigtwin {__version__}",
                       body="\n".join(parts))
    path = out / "index.html"
    with atomic_output(path) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return path
