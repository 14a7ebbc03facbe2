"""The calibration page's figures, drawn on matplotlib's Agg canvas (no pyplot) and saved as PNG
atomically, each from the outcome of a calibration.

- :func:`targets_figure`: every target's standardised residual ``(twin − value)/band`` before and
  after calibration, with the bootstrap interval; the band |·| ≤ 1 is where a target is met;
- :func:`convergence_figure`: the best objective against evaluations, per restart;
- :func:`parameters_figure`: where each restart ended in each parameter's range (unit cube), with
  the start and the standard error;
- :func:`refit_figure`: how far each parameter moves when each group of targets is left out.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from rigtwin.pipeline.calibrate.outcome import CalibrationOutcome
from rigtwin.pipeline.storage.atomic import atomic_output

__all__ = ["convergence_figure", "parameters_figure", "refit_figure", "targets_figure"]

DPI = 100
_GROUP_COLOURS = ("C0", "C1", "C2", "C3", "C4", "C5", "C6", "C8", "C9")


def _save(fig: Figure, path: Path) -> Path:
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, pil_kwargs={"compress_level": 2})
    return path


def targets_figure(outcome: CalibrationOutcome, path: Path) -> Path:
    targets = outcome.targets.targets
    n = len(targets)
    bands = np.array([t.band for t in targets])
    values = np.array([t.value for t in targets])
    after = (outcome.best.statistics - values) / bands
    before = (outcome.start.statistics - values) / bands
    low = (outcome.bootstrap.low - values) / bands
    high = (outcome.bootstrap.high - values) / bands
    fig = Figure(figsize=(9.0, 0.26 * n + 1.6), dpi=DPI, layout="constrained")
    ax = fig.subplots()
    y = np.arange(n)[::-1]
    ax.axvspan(-1, 1, color="#e3f1e3", zorder=0, label="met (|twin − paper| ≤ band)")
    ax.axvline(0, color="#555", lw=0.8)
    groups = list(outcome.targets.groups)
    colours = [_GROUP_COLOURS[groups.index(t.group) % len(_GROUP_COLOURS)] for t in targets]
    clip = 12.0
    ax.scatter(np.clip(before, -clip, clip), y, marker="x", color="#999", s=22,
               label="start (before)", zorder=2)
    err = np.vstack([np.clip(after - low, 0, None), np.clip(high - after, 0, None)])
    ax.errorbar(np.clip(after, -clip, clip), y, xerr=np.nan_to_num(err), fmt="none",
                ecolor="#444", elinewidth=1, capsize=2, zorder=3)
    ax.scatter(np.clip(after, -clip, clip), y, c=colours, s=30, zorder=4,
               label="calibrated (bootstrap 95 %)")
    ax.set_yticks(y, [f"{t.index}. {t.name}" for t in targets], fontsize=7)
    ax.set_xlim(-clip - 0.5, clip + 0.5)
    ax.set_xlabel("(twin − paper) / band   (clipped at ±12)")
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("Targets: the twin against the paper, in units of each target's band")
    return _save(fig, path)


def convergence_figure(outcome: CalibrationOutcome, path: Path) -> Path:
    fig = Figure(figsize=(6.5, 3.6), dpi=DPI, layout="constrained")
    ax = fig.subplots()
    for run in outcome.search.restarts:
        if run.trace:
            x, f = zip(*run.trace, strict=True)
            ax.plot(x, f, marker="o", ms=3, label=f"restart {run.number} ({run.stop})")
    ax.axhline(outcome.start.objective, color="#999", ls="--", lw=0.8, label="start")
    ax.set_yscale("log")
    ax.set_xlabel("evaluations of the restart (CMA-ES, then the Levenberg–Marquardt polish)")
    ax.set_ylabel("best objective so far")
    ax.legend(fontsize=7)
    ax.set_title("Search convergence")
    return _save(fig, path)


def parameters_figure(outcome: CalibrationOutcome, path: Path) -> Path:
    space = outcome.space
    names = list(space.names)
    fig = Figure(figsize=(7.5, 0.45 * len(names) + 1.4), dpi=DPI, layout="constrained")
    ax = fig.subplots()
    y = np.arange(len(names))[::-1]
    ax.scatter(space.start_unit(), y, marker="|", s=200, color="#999", label="start")
    for run in outcome.search.restarts:
        ax.scatter(run.best.unit, y, marker="o", s=18, alpha=0.7, label=f"restart {run.number}")
    best = outcome.best.unit
    ax.scatter(best, y, marker="*", s=120, color="red", zorder=5, label="calibrated")
    for k, p in enumerate(space.free):
        se = outcome.identifiability.rel_se[k]
        width = se / np.log(p.high / p.low) if p.log else outcome.identifiability.se[k] / (
            p.high - p.low)
        if np.isfinite(width):
            ax.plot([best[k] - width, best[k] + width], [y[k], y[k]], color="red", lw=1)
    ax.set_yticks(y, [f"{p.name}\n[{p.low:g}, {p.high:g}]" for p in space.free], fontsize=7)
    ax.set_xlim(-0.03, 1.03)
    ax.set_xlabel("position in the bounds (log-scaled where the parameter is)")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("Parameters: restarts, calibrated value ± 1 standard error")
    return _save(fig, path)


def refit_figure(outcome: CalibrationOutcome, path: Path) -> Path:
    names = list(outcome.space.names)
    groups = [r.group for r in outcome.refits]
    moves = np.array([r.evaluation.unit - outcome.best.unit for r in outcome.refits])
    fig = Figure(figsize=(1.1 * len(names) + 3.0, 0.5 * len(groups) + 1.6), dpi=DPI,
                 layout="constrained")
    ax = fig.subplots()
    limit = max(float(np.nanmax(np.abs(moves))) if moves.size else 0.0, 1e-3)
    im = ax.imshow(moves, cmap="coolwarm", vmin=-limit, vmax=limit, aspect="auto")
    for (i, k), v in np.ndenumerate(moves):
        ax.text(k, i, f"{v:+.2f}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(names)), names, fontsize=8, rotation=30)
    ax.set_yticks(range(len(groups)), [f"without {g}" for g in groups], fontsize=8)
    fig.colorbar(im, ax=ax, label="move in the bounds (fraction of the range)")
    ax.set_title("What moves when a group of targets is left out")
    return _save(fig, path)
