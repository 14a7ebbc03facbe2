"""95 % intervals and identifiability of the fitted parameters, from the Jacobian at the optimum.

The covariance is ``(JᵀJ)⁻¹`` scaled by the residual variance and, since the residuals of one
strike are correlated (unseen strike-to-strike variation), the cluster-robust ("sandwich", one
cluster per collision) estimate; the wider of the two is reported, widened by the alignment's own
uncertainty (each strike's ε is estimated, not fitted: :func:`alignment_covariance`). A parameter
whose column is negligible, which lies in a near-null direction of ``J``, or whose interval spans
more than ±50 % of its value is flagged ``"identifiable": false`` with no interval.

These intervals are conditional on the fitted structure; ``rigtwin identify --structure``
reports the selected structure's widened over the candidates within noise of the best
(:func:`rigtwin.pipeline.fit.structures.across_structures`) and keeps these as
``ci95_within_structure``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.fit.decisions import KnifeEdges, at_most
from rigtwin.pipeline.fit.evaluator import EPS_SHIFT, Evaluator
from rigtwin.pipeline.fit.parameters import RIG_KEYS, ParamSpec, Side

__all__ = ["REL_LIMIT", "alignment_covariance", "intervals", "too_wide"]

FloatArray = npt.NDArray[np.float64]


def alignment_covariance(
    ev: Evaluator, vals: Mapping[str, float], J: FloatArray, keep: Sequence[int],
) -> FloatArray:
    """Covariance (scaled variables, ``keep`` columns) the alignment's errors add to the fit.

    Each training window's contact offset ε is an estimate, not a fitted parameter. Its error
    has a timing part, ``v·σt`` (``v`` the closing speed at contact, ``σt`` from the force noise
    at the impact sample, ``σF/(r·v·kc)``, and the log's load-cell-delay uncertainty, at least
    a tenth of a sample), which may be the same for every strike of a log (the same sub-sample
    phase, the same delay) and is taken as fully correlated within a log; and an encoder part,
    ``√(σθe² + σθr²)``, independent per strike. One extra twin evaluation with every ε moved
    by ``h`` gives ``∂r/∂ε`` per window; the estimate moves by
    ``g = −(JᵀJ)⁻¹Jᵀ·∂r/∂ε`` per unit ε (linearised refit).
    """
    n = len(keep)
    if n == 0:
        return np.zeros((0, 0))
    h = 1e-3
    r0, moved = ev.residuals_of([vals, {**vals, EPS_SHIFT: h}])
    d = (moved - r0) / h
    Jk = J[:, keep]
    bread = np.linalg.pinv(Jk.T @ Jk)
    cov = np.zeros((n, n))
    row = 0
    delay_fitted = any(spec.short == "delay" for spec in ev.problem.fitted)
    for log in ev.problem.logs:
        nz = log.noise
        dt = 1.0 / log.sample_rate_hz
        spread = float(np.std(log.delays_s) / math.sqrt(len(log.delays_s))) if (
            len(log.delays_s) > 1) else dt
        sigma_delay = 0.0 if delay_fitted else max(spread, 0.1 * dt)
        params = log.params.with_overrides(**{k: v for k, v in vals.items() if k in RIG_KEYS})
        r_m, kc = params.pinion_radius_m, max(params.contact_stiffness_n_per_m, 1e-9)
        timing = np.zeros(n)
        for w in ev.selected(log, held_out=False):
            m = 2 * len(w.t_s)
            g = -bread @ (Jk[row:row + m].T @ d[row:row + m])
            row += m
            i = min(int(np.searchsorted(w.t_s, w.onset_s)), len(w.t_s) - 1)
            v = abs(float(w.omega_r_rad_s[i] - w.omega_e_rad_s[i]))
            sigma_t = math.hypot(nz.force_n / (r_m * max(v, 1e-6) * kc), sigma_delay)
            timing += g * v * sigma_t
            cov += np.outer(g, g) * (nz.theta_e_rad ** 2 + nz.theta_r_rad ** 2)
        cov += np.outer(timing, timing)
        row += int(np.count_nonzero(log.cycle_mask(held_out=False)))
    return np.asarray(cov, dtype=float)


REL_LIMIT = 0.5
"""A parameter whose 95 % interval reaches further than this fraction of its value (of its
scale, for a parameter that is not a rig value) from the value is not identifiable."""


def too_wide(spec: ParamSpec, value: float, half: float, *, rel_limit: float = REL_LIMIT,
             edges: KnifeEdges | None = None) -> str | None:
    """Why an interval reaching ``half`` from ``value`` is too wide to identify ``spec``
    (``None``: it is not). A half-width within a relative 1e-9 of the limit counts as on it
    (identifiable), one within 1e-6 is reported in ``edges``
    (:mod:`rigtwin.pipeline.fit.decisions`)."""
    ref = abs(value) if spec.rig or spec.short == "gain" else spec.scale
    if at_most(half, rel_limit * max(ref, 1e-300),
               what=f"{spec.key}: 95 % interval within ±{rel_limit:.0%} of "
                    f"{'its value' if spec.rig else 'its scale'}", edges=edges):
        return None
    return (f"±{half:.3g} {spec.unit} is wider than ±{rel_limit:.0%} of "
            f"{'its value' if spec.rig else 'its scale'}")


def intervals(
    ev: Evaluator, x: FloatArray, J: FloatArray, r: FloatArray, groups: FloatArray,
    *, rel_limit: float = REL_LIMIT,
) -> dict[str, dict[str, Any]]:
    """95 % intervals from ``J`` (scaled variables) and identifiability flags (module doc),
    for every fitted parameter (requested and nuisance: one Jacobian, so each interval
    accounts for the others)."""
    specs = ev.problem.fitted
    m, n = J.shape
    norms = np.linalg.norm(J, axis=0)
    reasons: dict[int, str] = {}
    edges: dict[int, KnifeEdges] = {i: [] for i in range(n)}
    top = float(np.max(norms)) if n else 0.0
    for i in range(n):
        if at_most(float(norms[i]), 1e-9 * max(top, 1e-300),
                   what=f"{specs[i].key}: Jacobian column negligible (<= 1e-9 of the largest)",
                   edges=edges[i]):
            reasons[i] = "the residuals do not depend on it (zero Jacobian column)"
    keep = [i for i in range(n) if i not in reasons]
    if keep:
        Jk = J[:, keep] / norms[keep]
        _, sv, vt = np.linalg.svd(Jk, full_matrices=False)
        for j, s in enumerate(sv):
            weak = at_most(float(s), float(1e-6 * sv[0]), what="a singular value of J "
                           "<= 1e-6 of the largest (rank-deficient)", scale=float(1e-6 * sv[0]))
            if weak:
                for i_local in np.flatnonzero(np.abs(vt[j]) > 0.3):
                    reasons.setdefault(keep[int(i_local)],
                                       f"rank-deficient: singular value {s / sv[0]:.2e} of the "
                                       "largest, in a direction the data cannot see")
    keep = [i for i in range(n) if i not in reasons]
    dof = max(m - len(keep), 1)
    s2 = float(r @ r) / dof
    se_classic = np.full(n, math.nan)
    se_cluster = np.full(n, math.nan)
    if keep:
        Jk = J[:, keep]
        bread = np.linalg.pinv(Jk.T @ Jk)
        se_classic[keep] = np.sqrt(np.maximum(np.diag(bread) * s2, 0.0))
        ids = np.unique(groups)
        if len(ids) > len(keep) + 1:
            meat = np.zeros((len(keep), len(keep)))
            order = np.argsort(groups, kind="stable")
            sorted_g = groups[order]
            bounds = np.flatnonzero(np.diff(sorted_g)) + 1
            for chunk in np.split(order, bounds):
                score = Jk[chunk].T @ r[chunk]
                meat += np.outer(score, score)
            g = len(ids)
            cov = bread @ meat @ bread * g / (g - 1)
            se_cluster[keep] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    vals = ev.values(x)
    se_align = np.full(n, math.nan)
    if keep and any(s.side == Side.ROBOT for s in specs):
        se_align[keep] = np.sqrt(np.maximum(np.diag(
            alignment_covariance(ev, vals, J, keep)), 0.0))
    out: dict[str, dict[str, Any]] = {}
    for i, spec in enumerate(specs):
        scale = ev.scales[i]
        value = vals[spec.key]
        entry: dict[str, Any] = {"value": value, "initial": ev.problem.initial[spec.key],
                                 "unit": spec.unit}
        se = math.nan
        if i in keep:
            stat = float(np.nanmax([se_classic[i], se_cluster[i]]))
            align = 0.0 if math.isnan(se_align[i]) else float(se_align[i])
            se = math.hypot(stat, align) * scale
        if i in keep:
            wide = too_wide(spec, value, 1.959964 * se, rel_limit=rel_limit, edges=edges[i])
            if wide:
                reasons[i] = f"95 % interval {wide}"
        if i in reasons:
            entry.update({"ci95": None, "identifiable": False, "reason": reasons[i]})
        else:
            entry.update({"ci95": [float(value - 1.959964 * se), float(value + 1.959964 * se)],
                          "identifiable": True})
        if edges[i]:
            entry["knife_edges"] = edges[i]
        entry["std_error"] = None if math.isnan(se) else se
        entry["std_error_classic"] = (None if math.isnan(se_classic[i])
                                      else float(se_classic[i] * scale))
        entry["std_error_cluster"] = (None if math.isnan(se_cluster[i])
                                      else float(se_cluster[i] * scale))
        entry["std_error_alignment"] = (None if math.isnan(se_align[i])
                                        else float(se_align[i] * scale))
        out[spec.key] = entry
    return out
