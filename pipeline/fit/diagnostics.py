"""Mismatch diagnostics of a fit: its residuals split by phase, and what they suggest is missing.

Per training collision window, each sample is in one phase: *approach* (before the recorded
force first exceeds the contact level, ``rigtwin.pipeline.analysis.align.CONTACT_LEVEL_N``),
*contact* (the recorded force above it), *rebound* (after the last contact sample, the robot
still moving: ``|θ̇r| ≥`` :data:`REST_RAD_S`) and *free swing at rest* (after contact, the robot
settled: ``|θ̇r| <`` :data:`REST_RAD_S`). Reported per phase: the mean and RMS of the θr and F
residuals divided by the log's noise levels (dimensionless), and how consistently the
collisions' own means lie on one side (``n_collisions``, and ``t``: their mean over its
standard error). Strike-to-strike variation scatters a right model's per-collision offsets both
ways; a term the model lacks puts them on one side strike after strike.

Notes name the likely missing term when the residuals are structured:

- a mean θr residual at rest beyond :data:`OFFSET_SIGMA` noise levels: "residual θr offset at
  rest: static friction" (a robot held off its set point by breakaway friction);
- a residual lag between the recorded and the twin's force (median over logs of the
  cross-correlation lag, ``alignment.residual_delay_ms``) of at least 1 ms, a sample at 1 kHz:
  "force leads the twin: delay" (a loop delay the structure lacks).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rigtwin.pipeline.analysis.align import CONTACT_LEVEL_N
from rigtwin.pipeline.fit.result import FitResult

__all__ = ["OFFSET_SIGMA", "PHASES", "REST_RAD_S", "phase_diagnostics"]

PHASES = ("approach", "contact", "rebound", "rest")
REST_RAD_S = 0.05
"""Below this recorded robot speed [rad/s] the robot counts as at rest."""
OFFSET_SIGMA = 3.0
"""A mean θr residual at rest beyond this many noise levels is a structured offset."""


def phase_diagnostics(result: FitResult) -> dict[str, Any]:
    """The phase split of ``result``'s training residuals and the notes (module docstring)."""
    ev, vals = result.evaluator, result.values
    acc: dict[str, dict[str, list[float]]] = {p: {"theta_r": [], "force": []} for p in PHASES}
    per: dict[str, dict[str, list[float]]] = {p: {"theta_r": [], "force": []} for p in PHASES}
    for log in ev.problem.logs:
        outs = ev.robot_outputs(log, vals)
        for w, out in zip(ev.selected(log, held_out=False), outs, strict=True):
            f_pred = ev.predicted_force(w, out[2], log, vals)
            r_th = (out[0] - w.theta_r_rad) / log.noise.theta_r_rad
            r_f = (f_pred - w.force_n) / log.noise.force_n
            touching = np.nan_to_num(w.force_n - log.force_offset_n) > CONTACT_LEVEL_N
            idx = np.flatnonzero(touching)
            phase = np.full(len(w.t_s), "approach", dtype=object)
            if idx.size:
                phase[idx[0]:] = "rebound"
                phase[touching] = "contact"
                after = np.arange(len(w.t_s)) > idx[-1]
                still = np.abs(np.nan_to_num(w.omega_r_rad_s)) < REST_RAD_S
                phase[after & still] = "rest"
            for p in PHASES:
                sel = (phase == p) & np.isfinite(r_th) & np.isfinite(r_f)
                acc[p]["theta_r"] += r_th[sel].tolist()
                acc[p]["force"] += r_f[sel].tolist()
                if sel.any():
                    per[p]["theta_r"].append(float(r_th[sel].mean()))
                    per[p]["force"].append(float(r_f[sel].mean()))
    phases: dict[str, Any] = {}
    for p in PHASES:
        phases[p] = {"n_samples": len(acc[p]["theta_r"])}
        for sig in ("theta_r", "force"):
            v = np.array(acc[p][sig], dtype=float)
            phases[p][sig] = ({"mean": float(v.mean()), "rms": float(np.sqrt(np.mean(v * v))),
                               **_across(per[p][sig])}
                              if v.size else {"mean": None, "rms": None})
    return {"phases": phases, "notes": _notes(phases, result.alignment),
            "unit": "residual ÷ the log's noise level"}


def _across(means: list[float]) -> dict[str, Any]:
    """How consistently the collisions' own mean residuals of a phase lie on one side: their
    number and the t statistic of their mean (``mean / (sd / √n)``; ``None`` with fewer than two
    collisions or no scatter)."""
    m = np.asarray(means, dtype=float)
    sd = float(m.std(ddof=1)) if m.size > 1 else 0.0
    t = float(m.mean() / (sd / np.sqrt(m.size))) if sd > 0 else None
    return {"n_collisions": int(m.size), "t": t}


def _notes(phases: Mapping[str, Any], alignment: Mapping[str, Any]) -> list[str]:
    notes = []
    rest = phases["rest"]["theta_r"]
    if rest["mean"] is not None and abs(rest["mean"]) > OFFSET_SIGMA:
        notes.append(f"residual θr offset at rest ({rest['mean']:+.1f} noise levels): static "
                     "friction")
    delays = [a["residual_delay_ms"]["median"] for a in alignment.values()]
    if delays:
        lag = float(np.median(delays))
        if abs(lag) >= 1.0:  # a sample at 1 kHz: below it the lag is the alignment's noise
            notes.append(f"force leads the twin (residual lag {lag:+.1f} ms): delay")
    return notes
