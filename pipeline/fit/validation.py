"""What a fit achieved: per-collision scores, held-out validation, the alignment per log.

Held-out collisions (``--holdout``, a seeded split per log) validate the fit: NRMSE of θr, θ̇r, θe
and F (RMSE over the recorded signal's range in the collision window) and the peak-force error,
before (initial values) and after (fitted values).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from rigtwin.pipeline.analysis.align import contact_offset, nrmse, xcorr_delay
from rigtwin.pipeline.fit.evaluator import Evaluator
from rigtwin.pipeline.fit.parameters import RIG_KEYS

__all__ = ["alignment_summary", "collision_scores", "summary", "validation"]


def collision_scores(ev: Evaluator, vals: Mapping[str, float], *, held_out: bool
                      ) -> list[dict[str, Any]]:
    rows = []
    for log in ev.problem.logs:
        outs = ev.robot_outputs(log, vals, held_out=held_out)
        theta_e = ev.environment(log, vals)
        for w, out in zip(ev.selected(log, held_out=held_out), outs, strict=True):
            f_pred = ev.predicted_force(w, out[2], log, vals)
            sl = slice(w.index, w.index + len(w.t_s))
            peak_log = float(np.nanmax(w.force_n))
            peak_twin = float(np.nanmax(f_pred))
            rows.append({
                "log": log.name, "collision": w.collision,
                "nrmse_theta_r": nrmse(out[0], w.theta_r_rad),
                "nrmse_omega_r": nrmse(out[1], w.omega_r_rad_s),
                "nrmse_theta_e": nrmse(theta_e[sl], log.signals.theta_e_rad[sl]),
                "nrmse_force": nrmse(f_pred, w.force_n),
                "peak_force_log_n": peak_log, "peak_force_twin_n": peak_twin,
                "peak_force_error_pct": 100.0 * (peak_twin - peak_log) / peak_log,
            })
    return rows


def summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    if not rows:
        return {}
    out: dict[str, Any] = {}
    for name in ("theta_r", "omega_r", "theta_e", "force"):
        v = np.array([row[f"nrmse_{name}"] for row in rows], dtype=float)
        out[name] = {"mean": float(np.nanmean(v)), "max": float(np.nanmax(v))}
    e = np.array([row["peak_force_error_pct"] for row in rows], dtype=float)
    out["peak_force_error_pct"] = {"mean": float(np.mean(e)), "mean_abs": float(np.mean(np.abs(e))),
                                   "max_abs": float(np.max(np.abs(e)))}
    return out


def validation(ev: Evaluator, vals: Mapping[str, float]) -> dict[str, Any]:
    p = ev.problem
    if p.n_holdout == 0:
        return {"n_collisions": 0, "note": "no held-out collisions (--holdout 0, or one "
                "collision per log): nothing to validate on"}
    ev.prefetch([p.initial, vals])
    before = collision_scores(ev, p.initial, held_out=True)
    after = collision_scores(ev, vals, held_out=True)
    return {
        "n_collisions": len(after),
        "seed": p.seed,
        "fraction": p.holdout,
        "nrmse": {k: {"before": summary(before)[k], "after": summary(after)[k]}
                  for k in ("theta_r", "omega_r", "theta_e", "force")},
        "peak_force_error_pct": {"before": summary(before)["peak_force_error_pct"],
                                 "after": summary(after)["peak_force_error_pct"]},
        "nrmse_definition": "RMSE / range of the recorded signal over the collision window",
        "collisions": after,
    }


def alignment_summary(ev: Evaluator, vals: Mapping[str, float]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for log in ev.problem.logs:
        delay, _, offset = ev.sensor(log, vals)
        eps = [contact_offset(w, delay, offset_n=offset, params=log.params.with_overrides(
            **{k: v for k, v in vals.items() if k in RIG_KEYS})) for w in log.windows]
        residual = []
        outs = ev.robot_outputs(log, vals)
        for w, o in zip(ev.selected(log, held_out=False), outs, strict=True):
            f_pred = ev.predicted_force(w, o[2], log, vals)
            lo = int(np.searchsorted(w.t_s, w.onset_s - 0.02))
            hi = int(np.searchsorted(w.t_s, w.onset_s + 0.1))
            residual.append(1e3 * xcorr_delay(f_pred[lo:hi], w.force_n[lo:hi],
                                              1.0 / log.sample_rate_hz))
        out[log.name] = {
            "condition": list(log.condition),
            "n_collisions": len(log.windows),
            "load_cell_delay_s": log.delay_s,
            "load_cell_delay_applied_s": delay,
            "force_offset_n": log.force_offset_n,
            "force_offset_applied_n": offset,
            "contact_offset_rad": {"mean": float(np.mean(eps)), "std": float(np.std(eps)),
                                   "min": float(np.min(eps)), "max": float(np.max(eps))},
            "residual_delay_ms": {"median": float(np.median(residual)),
                                  "max_abs": float(np.max(np.abs(residual)))},
        }
    return out
