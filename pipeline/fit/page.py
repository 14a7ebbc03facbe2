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
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure

from rigtwin.pipeline import __version__
from rigtwin.pipeline.fit.problem import LogData
from rigtwin.pipeline.fit.result import FitResult
from rigtwin.pipeline.report.page import embedded_figure, esc, render_page, table
from rigtwin.pipeline.storage.atomic import atomic_output

__all__ = ["write_fit_page"]

FloatArray = npt.NDArray[np.float64]
DPI = 100
_LOG_C, _BEFORE_C, _AFTER_C = "#222222", "#999999", "#d62728"


def _save(fig: Figure, path: Path) -> Path:
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return path


def _trace_figure(result: FitResult, path: Path) -> Path:
    specs = result.problem.fitted
    fig = Figure(figsize=(8.0, 5.5), dpi=DPI, layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ev = [t.evaluation for t in result.trace]
    cost = np.array([t.cost for t in result.trace])
    ax1.semilogy(ev, cost, "o-", color="#1f77b4", ms=3, lw=1, label="cost at each evaluation")
    ax1.semilogy(ev, np.minimum.accumulate(cost), color="#ff7f0e", lw=1.5, label="best so far")
    ax1.set_ylabel("cost ½Σ(r/σ)²")
    ax1.legend(fontsize=8)
    ax1.grid(True, alpha=0.3)
    for spec in specs:
        init = result.initial[spec.key]
        vals = np.array([t.values[spec.key] for t in result.trace])
        rel = vals / init if abs(init) > 1e-12 else vals / spec.scale
        ax2.plot(ev, rel, "o-", ms=3, lw=1,
                 label=f"{spec.key} ({'÷ initial' if abs(init) > 1e-12 else '÷ scale'})")
    ax2.set_xlabel("evaluation")
    ax2.set_ylabel("parameter ÷ initial")
    ax2.legend(fontsize=8)
    ax2.grid(True, alpha=0.3)
    fig.suptitle("Optimisation trace (trust-region reflective)", fontsize=11)
    return _save(fig, path)


def _examples(result: FitResult, n: int = 4) -> list[tuple[LogData, int]]:
    """Up to ``n`` (log, window position) pairs: the first training window of distinct logs,
    preferring distinct conditions."""
    seen: set[tuple[str, float, float | None]] = set()
    picks: list[tuple[LogData, int]] = []
    logs = list(result.problem.logs)
    for pass_ in (0, 1):
        for log in logs:
            if len(picks) >= n:
                break
            if any(p[0] is log for p in picks) or (pass_ == 0 and log.condition in seen):
                continue
            if any(log.train):
                seen.add(log.condition)
                picks.append((log, 0))
    return picks


def _signals_figure(result: FitResult, log: LogData, position: int, path: Path) -> Path:
    ev = result.evaluator
    windows = ev.selected(log, held_out=False)
    w = windows[position]
    before = ev.robot_outputs(log, result.initial)[position]
    after = ev.robot_outputs(log, result.values)[position]
    sl = slice(w.index, w.index + len(w.t_s))
    te_before = ev.environment(log, result.initial)[sl]
    te_after = ev.environment(log, result.values)[sl]
    t_ms = (w.t_s - w.onset_s) * 1e3
    fig = Figure(figsize=(8.0, 7.0), dpi=DPI, layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    rows = (
        ("θr [rad]", w.theta_r_rad, before[0], after[0]),
        ("F [N]", w.force_n, ev.predicted_force(w, before[2], log, result.initial),
         ev.predicted_force(w, after[2], log, result.values)),
        ("θe − θe,log [mrad]", np.zeros_like(w.t_s), 1e3 * (te_before - w.theta_e_rad),
         1e3 * (te_after - w.theta_e_rad)),
    )
    for ax, (label, meas, b, a) in zip(axes, rows, strict=True):
        ax.plot(t_ms, meas, color=_LOG_C, lw=1.2, label="hardware log")
        ax.plot(t_ms, b, color=_BEFORE_C, lw=1.2, ls="--", label="twin, initial parameters")
        ax.plot(t_ms, a, color=_AFTER_C, lw=1.2, label="twin, identified parameters")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time from collision onset [ms]")
    fig.suptitle(f"{log.name}, collision {w.collision} ({log.condition[0]}, η = "
                 f"{log.condition[1]:g}): before and after", fontsize=11)
    return _save(fig, path)


def _residual_figure(result: FitResult, path: Path) -> Path:
    ev = result.evaluator
    fig = Figure(figsize=(9.0, 6.5), dpi=DPI, layout="constrained")
    axes = fig.subplots(2, 3)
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
    for ax, (name, parts) in zip(axes[0], chunks.items(), strict=True):
        values = np.concatenate(parts) if parts else np.zeros(1)
        lim = float(np.percentile(np.abs(values), 99.5)) or 1.0
        ax.hist(np.clip(values, -lim, lim), bins=80, color="#1f77b4")
        ax.set_title(f"{name} residual ÷ noise (after)", fontsize=9)
        ax.set_yscale("log")
    for ax, name in zip(axes[1][:2], ("θr", "F"), strict=True):
        pairs = np.array(rms[name]) if rms[name] else np.zeros((0, 2))
        idx = np.arange(len(pairs))
        ax.bar(idx - 0.2, pairs[:, 0] if len(pairs) else [], 0.4, color=_BEFORE_C,
               label="initial")
        ax.bar(idx + 0.2, pairs[:, 1] if len(pairs) else [], 0.4, color=_AFTER_C,
               label="identified")
        ax.set_yscale("log")
        ax.set_title(f"RMS {name} residual ÷ noise, per collision", fontsize=9)
        ax.set_xlabel("training collision")
        ax.legend(fontsize=7)
    axes[1][2].axis("off")
    fig.suptitle("Residuals (normalised by each log's noise level)", fontsize=11)
    return _save(fig, path)


# ---------------------------------------------------------------- HTML


def _num(value: Any, digits: int = 5) -> str:
    if value is None:
        return "—"
    if isinstance(value, float) and not math.isfinite(value):
        return "—"
    if isinstance(value, float | int) and not isinstance(value, bool):
        return f"{value:.{digits}g}"
    return esc(value)


def _img(path: Path, out: Path, caption: str) -> str:
    return embedded_figure(path, out, alt=caption, caption_html=esc(caption))


_PARAMETER_HEADER = ["parameter", "unit", "initial", "identified", "change", "95 % CI",
                     "s.e. (JᵀJ)", "s.e. (cluster)"]


def _parameter_rows(result: FitResult, entries: dict[str, Any] | None = None) -> list[list[str]]:
    rows = []
    for key, e in (result.parameters if entries is None else entries).items():
        ci = e["ci95"]
        change = (100.0 * (e["value"] - e["initial"]) / e["initial"]
                  if abs(e["initial"]) > 1e-12 else math.nan)
        rows.append([
            f"<code>{esc(key)}</code>", esc(e["unit"]), _num(e["initial"]), _num(e["value"]),
            _num(change, 3) + (" %" if math.isfinite(change) else ""),
            (f"[{_num(ci[0])}, {_num(ci[1])}]" if ci else
             f'<span class="bad">not identifiable: {esc(e.get("reason", ""))}</span>'),
            _num(e.get("std_error_classic"), 3), _num(e.get("std_error_cluster"), 3),
        ])
    return rows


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


def write_fit_page(result: FitResult, out: Path) -> Path:
    """Write the fit page of ``result`` into ``out``; return the page's path."""
    out = Path(out)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    parts: list[str] = []
    trace = _trace_figure(result, figs / "fit_trace.png")
    examples = []
    for j, (log, pos) in enumerate(_examples(result)):
        examples.append(_signals_figure(result, log, pos, figs / f"fit_signals_{j + 1}.png"))
    residuals = _residual_figure(result, figs / "fit_residuals.png")
    p = result.problem
    status = ('<span class="ok">converged</span>' if result.converged else
              '<span class="bad">NOT converged</span>')
    parts.append(
        f"<p>{status} ({esc(result.message)}) after {result.nfev} evaluations and "
        f"{result.iterations} Jacobians, {result.seconds:.1f} s on {result.workers} worker(s); "
        f"cost {_num(result.initial_cost)} → {_num(result.cost)} over {result.n_residuals} "
        f"residuals from {p.n_train} collisions of {len(p.logs)} logs "
        f"({p.n_holdout} held out). Model: {esc(p.model)}. rigtwin {esc(__version__)}.</p>")
    for warning in result.warnings:
        parts.append(f'<p class="bad"><b>Note:</b> {esc(warning)}</p>')
    parts.append("<h2>Parameters</h2>")
    parts.append(table(_PARAMETER_HEADER, _parameter_rows(result), cls="num"))
    if result.nuisance:
        parts.append("<h3>Nuisance parameters</h3><p>Fitted with the parameters above (one "
                     "Jacobian: the intervals above account for them) and reported apart "
                     "(<code>--nuisance</code>; <code>--nuisance none</code> holds them at their "
                     "nominal values).</p>")
        parts.append(table(_PARAMETER_HEADER, _parameter_rows(result, result.nuisance),
                           cls="num"))
    parts.append("<p>Intervals: the wider of the classical <code>s²(JᵀJ)⁻¹</code> and the "
                 "cluster-robust (one cluster per collision) estimate at the optimum. A parameter "
                 "is flagged not identifiable, with no interval, when its Jacobian column "
                 "vanishes, it lies in a near-null direction of J, or its interval exceeds ±50 % "
                 "of its value.</p>")
    parts.append("<h2>Held-out validation</h2>" + _validation_html(result.validation))
    parts.append("<h2>Optimisation trace</h2>" + _img(trace, out, "cost and parameters per "
                                                      "evaluation"))
    parts.append("<h2>Signals before and after</h2>")
    for path in examples:
        parts.append(_img(path, out, path.stem))
    parts.append("<h2>Residuals</h2>" + _img(residuals, out, "normalised residuals"))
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
