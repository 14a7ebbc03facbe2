"""95 % intervals and identifiability of the fitted parameters, from the Jacobian at the optimum.

The covariance is ``(JᵀJ)⁻¹`` scaled by the residual variance and, since the residuals of one
strike are correlated (unseen strike-to-strike variation), the cluster-robust ("sandwich", CR1,
one cluster per collision: :func:`cluster_covariance`) estimate; the wider of the two is
reported, widened by the alignment's own uncertainty (each strike's ε is estimated, not fitted:
:func:`alignment_covariance`). The interval is ``value ± q·SE`` with ``q`` Student's t quantile
with ``G − 1`` degrees of freedom, ``G`` the clusters (:func:`cluster_quantile`; the normal
1.96 when there are too few clusters for the sandwich and the classical estimate stands alone).

Why t(G − 1) and not 1.96: the sandwich estimates the covariance from ``G`` cluster scores, and
with a campaign of a few logs of a few strikes ``G`` is ten or twenty (three logs of four
strikes, a fifth held out: nine training strikes and each log's plate motion outside them,
twelve clusters), so the standard error is itself uncertain and the normal quantile undercovers;
the t(G − 1) reference is the standard small-sample correction of cluster-robust inference
(Cameron & Miller, "A practitioner's guide to cluster-robust inference", J. Human Resources
50(2), 2015, §VI; Stata's default). It widens the interval by 12 % at G = 12, by 5 % at G = 30
and by about 1 % on the shipped campaign (some 120 clusters). Measured against the
alternatives on plants outside every candidate (docs/actuator.md, "Intervals that hold when the
structure is wrong"): CR3 (the delete-one-cluster jackknife) widened the standard errors of
``kr`` and ``cir`` by a further 30–35 % (of ``cie`` by 2 %), but a loop structure has ten fitted
parameters against twelve clusters, where deleting one cluster leaves the jackknife's refits
ill-conditioned: it turned parameters unidentifiable, changing which are held and so the fits
themselves. One cluster per log (the strikes of one log share its clock offset and load-cell
delay) leaves three clusters for six or more parameters, too few for any sandwich; that shared
timing is :func:`alignment_covariance`'s fully correlated part instead.

A parameter whose column is negligible, which lies in a near-null direction of ``J``, or whose
interval spans more than ±50 % of its value is flagged ``"identifiable": false`` with no
interval.

These intervals are conditional on the fitted structure and cover sampling error only, not the
bias of a structure that lacks the plant's law; ``rigtwin identify --structure`` reports the
selected structure's widened over the candidates within noise of the best
(:func:`rigtwin.pipeline.fit.structures.across_structures`) and keeps these as
``ci95_within_structure``; when the adequacy verdict finds the twin does not explain the logs,
further (:func:`rigtwin.pipeline.fit.adequacy.widen`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.stats import t as student_t

from rigtwin.pipeline.fit.decisions import KnifeEdges, at_most
from rigtwin.pipeline.fit.evaluator import EPS_SHIFT, Evaluator
from rigtwin.pipeline.fit.parameters import RIG_KEYS, ParamSpec, Side

__all__ = [
    "REL_LIMIT",
    "Z95",
    "alignment_covariance",
    "cluster_covariance",
    "cluster_quantile",
    "intervals",
    "too_wide",
]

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


Z95 = 1.959964
"""The normal distribution's 97.5 % quantile."""


def cluster_covariance(J: FloatArray, r: FloatArray, groups: FloatArray
                       ) -> tuple[FloatArray, int]:
    """The cluster-robust covariance of a least-squares estimate (Jacobian ``J``, residuals
    ``r`` at the optimum, ``groups`` each residual's cluster) and the number of clusters ``G``:
    CR1, the sandwich ``A⁻¹·(Σ_g s_g s_gᵀ)·A⁻¹·G/(G − 1)`` with ``A = JᵀJ`` and
    ``s_g = J_gᵀ·r_g`` the cluster's score."""
    bread = np.linalg.pinv(J.T @ J)
    order = np.argsort(groups, kind="stable")
    bounds = np.flatnonzero(np.diff(groups[order])) + 1
    chunks = np.split(order, bounds)
    meat = np.zeros((J.shape[1], J.shape[1]))
    for chunk in chunks:
        score = J[chunk].T @ r[chunk]
        meat += np.outer(score, score)
    g = len(chunks)
    return np.asarray(bread @ meat @ bread * g / (g - 1), dtype=float), g


def cluster_quantile(n_clusters: int) -> float:
    """The 97.5 % quantile a cluster-robust standard error of ``n_clusters`` clusters is
    multiplied by for a 95 % interval: Student's t with ``G − 1`` degrees of freedom (module
    docstring)."""
    return float(student_t.ppf(0.975, n_clusters - 1))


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
    quantile = Z95
    if keep:
        Jk = J[:, keep]
        bread = np.linalg.pinv(Jk.T @ Jk)
        se_classic[keep] = np.sqrt(np.maximum(np.diag(bread) * s2, 0.0))
        if len(np.unique(groups)) > len(keep) + 1:
            cov, g = cluster_covariance(Jk, r, groups)
            se_cluster[keep] = np.sqrt(np.maximum(np.diag(cov), 0.0))
            quantile = cluster_quantile(g)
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
            wide = too_wide(spec, value, quantile * se, rel_limit=rel_limit, edges=edges[i])
            if wide:
                reasons[i] = f"95 % interval {wide}"
        if i in reasons:
            entry.update({"ci95": None, "identifiable": False, "reason": reasons[i]})
        else:
            entry.update({"ci95": [float(value - quantile * se), float(value + quantile * se)],
                          "identifiable": True})
        if edges[i]:
            entry["knife_edges"] = edges[i]
        entry["std_error"] = None if math.isnan(se) else se
        entry["std_error_classic"] = (None if math.isnan(se_classic[i])
                                      else float(se_classic[i] * scale))
        entry["std_error_cluster"] = (None if math.isnan(se_cluster[i])
                                      else float(se_cluster[i] * scale))
        entry["ci95_quantile"] = quantile
        entry["std_error_alignment"] = (None if math.isnan(se_align[i])
                                        else float(se_align[i] * scale))
        out[spec.key] = entry
    return out
