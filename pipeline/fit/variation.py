"""The rig's strike-to-strike variation, identified from the per-collision evidence.

No two strikes of the rig are alike (:mod:`rigtwin.twin.variation`): the contact's stiffness,
the plate's drag and the contact surface's offset change from strike to strike. At the fit's
optimum each strike (each collision window, training and held-out alike, and the θe samples of
its cycle) gives its own estimate of each of the three:

- **contact offset ε**: alignment's estimate
  (:func:`rigtwin.pipeline.analysis.align.contact_offset`, ``ε = θe(t_c) − θr(t_c)`` at the
  contact instant), with its error: the encoders'
  ``√(σθe² + σθr²)`` and the force noise's timing error ``σF/(r·kc)``;
- **contact stiffness** (``kc`` and ``dc`` together × ``f``, as the variation scales them) and
  **plate drag** (``cie`` × ``g``): one Gauss–Newton step for ``(f, g)`` from the fitted values on
  that strike's residuals alone (the fit's residuals, noise-weighted: θr and F of its window for
  ``f``, θe of its cycle for ``g``), with the step's covariance ``s²·(JᵀJ)⁻¹`` from the strike's
  own residual variance, inflated for the residuals' serial correlation by the AR(1) factor
  ``(1 + ρ)/(1 − ρ)``.

The spread of such estimates is the variation **plus** their own estimation error. Per term, the
estimates ``x_k`` (relative to their log's mean: a log's delay or sub-sample phase moves all its
ε alike, and a condition may bias ``f`` alike) are modelled as ``x_k − x̄_log ~ N(0, c·(σ² +
se_k²))``, ``c = (n_log − 1)/n_log``; ``σ`` is found by maximum likelihood, its 95 % interval by
the profile likelihood (``2·Δℓ ≤ 3.84``; a lower end of 0 when no variation cannot be told from
the estimation error). ``σ`` is what :class:`rigtwin.twin.variation.StrikeVariation` draws:
``contact_stiffness_rel_std``, ``friction_rel_std`` and ``contact_offset_std_rad``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import Executor
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import brentq, minimize_scalar

from rigtwin.pipeline.analysis.align import contact_offset
from rigtwin.pipeline.fit.evaluator import Evaluator
from rigtwin.pipeline.fit.parameters import PARAMETERS, RIG_KEYS
from rigtwin.pipeline.fit.problem import with_specs
from rigtwin.pipeline.fit.result import FitResult
from rigtwin.twin.variation import StrikeVariation

__all__ = ["TERMS", "deconvolved_std", "estimate_variation", "strike_variation"]

FloatArray = npt.NDArray[np.float64]

TERMS: dict[str, tuple[str, str]] = {
    "contact_stiffness_rel_std": ("1", "contact stiffness kc (and dc) × (1 + ε), std of ε"),
    "friction_rel_std": ("1", "the plate's drag cie × (1 + ε), std of ε"),
    "contact_offset_std_rad": ("rad", "contact offset ε at the pinion, std"),
}
"""The identified terms (:class:`StrikeVariation`'s fields): unit and meaning."""

_CHI2_95 = 3.841458820694124
_STEP = 1e-3


def deconvolved_std(values: Sequence[float], errors: Sequence[float], groups: Sequence[Any]
                    ) -> dict[str, Any]:
    """``σ`` of ``values`` less their estimation ``errors`` (standard errors), each group's mean
    removed (module docstring): ``{"value", "ci95", "raw_std", "estimation_se", "n"}``."""
    x = np.asarray(values, dtype=float)
    se = np.asarray(errors, dtype=float)
    g = np.asarray([str(k) for k in groups])
    ok = np.isfinite(x) & np.isfinite(se)
    x, se, g = x[ok], se[ok], g[ok]
    dev: list[float] = []
    err: list[float] = []
    shrink: list[float] = []
    for key in sorted(set(g.tolist())):
        m = g == key
        if m.sum() < 2:
            continue
        dev.extend((x[m] - x[m].mean()).tolist())
        err.extend(se[m].tolist())
        shrink.extend([(m.sum() - 1) / m.sum()] * int(m.sum()))
    n = len(dev)
    if n < 3:
        return {"value": math.nan, "ci95": None, "raw_std": math.nan, "estimation_se": math.nan,
                "n": n}
    d, e2, c = np.array(dev), np.square(np.array(err)), np.array(shrink)

    def loglik(sigma: float) -> float:
        v = c * (sigma * sigma + e2)
        v = np.maximum(v, 1e-300)
        return float(-0.5 * np.sum(np.log(v) + d * d / v))

    raw = float(np.sqrt(np.sum(d * d) / np.sum(c)))
    top = max(raw, 1e-12) * 3.0
    grid = np.linspace(0.0, top, 301)
    ll = np.array([loglik(s) for s in grid])
    i = int(np.argmax(ll))
    lo_b, hi_b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    best = minimize_scalar(lambda s: -loglik(s), bounds=(lo_b, hi_b), method="bounded",
                           options={"xatol": 1e-6 * top})
    sigma = float(best.x) if -best.fun >= ll[i] else float(grid[i])
    peak = loglik(sigma)

    def gap(s: float) -> float:
        return 2.0 * (peak - loglik(s)) - _CHI2_95

    lower = 0.0 if gap(0.0) <= 0 else float(brentq(gap, 0.0, sigma, xtol=1e-9 * top))
    upper_end = top
    while gap(upper_end) < 0:
        upper_end *= 2.0
    upper = float(brentq(gap, sigma, upper_end, xtol=1e-9 * top))
    return {"value": sigma, "ci95": [lower, upper], "raw_std": raw,
            "estimation_se": float(np.sqrt(np.mean(e2))), "n": n}


def _factors(ev: Evaluator, vals: dict[str, float]) -> dict[float, tuple[FloatArray, FloatArray]]:
    """Per strike (group id): the ``(f, g)`` estimates and their standard errors (a third,
    unused, column)."""
    kc, dc, cie = (PARAMETERS[s].key for s in ("kc", "dc", "cie"))
    moved_kc = {**vals, kc: vals[kc] * (1 + _STEP), dc: vals[dc] * (1 + _STEP)}
    moved_cie = {**vals, cie: vals[cie] * (1 + _STEP)}
    out: dict[float, tuple[FloatArray, FloatArray]] = {}
    for held_out in (False, True):
        groups: list[FloatArray] = []
        r0, r_kc, r_cie = ev.residuals_of([vals, moved_kc, moved_cie], held_out=held_out,
                                          groups=groups)
        if not len(r0):
            continue
        gid = np.concatenate(groups)
        J = np.column_stack([(r_kc - r0) / _STEP, (r_cie - r0) / _STEP,
                             np.zeros_like(r0)])
        order = np.argsort(gid, kind="stable")
        bounds = np.flatnonzero(np.diff(gid[order])) + 1
        for chunk in np.split(order, bounds):
            key = float(gid[chunk[0]])
            if key <= 0:  # θe outside every collision's cycle
                continue
            Jg, rg = J[chunk], r0[chunk]
            est = np.full(3, math.nan)
            se = np.full(3, math.nan)
            # the robot side (θr, F) for the stiffness, the plate's θe for the drag; the
            # residuals are in units of each signal's noise level, so (JᵀJ)⁻¹ is the error the
            # measurement noise gives. (The offset's own step, fitted with the stiffness, took
            # up the misfit of a model without the rig's loop: on the shipped campaign's
            # viscous fit it moved the stiffness to 0.071 and the offset to 0.016 against true
            # 0.05 and 0.02; it is kept apart, the column ``2`` left unused.)
            for cols, offsets in (((0,), (1.0,)), ((1,), (1.0,))):
                A = Jg[:, cols]
                rows = np.any(np.abs(A) > 0, axis=1)
                A, b = A[rows], rg[rows]
                if len(b) < 4 or not np.all(np.linalg.norm(A, axis=0) > 0):
                    continue
                AtA = A.T @ A
                try:
                    cov = np.linalg.inv(AtA)
                except np.linalg.LinAlgError:
                    continue
                step = -cov @ (A.T @ b)
                for i, col in enumerate(cols):
                    est[col] = offsets[i] + float(step[i])
                    se[col] = math.sqrt(max(float(cov[i, i]), 0.0))
            out[key] = (est, se)
    return out


def estimate_variation(result: FitResult, *, executor: Executor | None = None,
                       workers: int = 1) -> dict[str, Any]:
    """The identified variation of ``result``'s logs (module docstring): ``{"terms": {term:
    {"value", "ci95", "unit", ...}}, "strikes": [per strike: log, collision, each estimate and
    its standard error]}``."""
    problem = result.problem
    extra = [PARAMETERS[s] for s in ("kc", "dc", "cie") if PARAMETERS[s] not in problem.fitted]
    prob = with_specs(problem, extra) if extra else problem
    ev = Evaluator(problem=prob, executor=executor, workers=workers)
    vals = {**prob.initial, **result.values}
    factors = _factors(ev, vals)
    strikes: list[dict[str, Any]] = []
    first = 0
    for log in prob.logs:
        params = log.params.with_overrides(**{k: v for k, v in vals.items() if k in RIG_KEYS})
        delay = vals.get("load_cell_delay_s", log.delay_s)
        nz = log.noise
        kc = max(params.contact_stiffness_n_per_m, 1e-9)
        eps_se = math.sqrt(nz.theta_e_rad ** 2 + nz.theta_r_rad ** 2
                           + (nz.force_n / (params.pinion_radius_m * kc)) ** 2)
        for j, w in enumerate(log.windows):
            est, se = factors.get(float(first + 1 + j), (np.full(3, math.nan),
                                                         np.full(3, math.nan)))
            aligned = contact_offset(w, delay, offset_n=log.force_offset_n, params=params)
            strikes.append({
                "log": log.name, "collision": int(w.collision),
                "held_out": not log.train[j],
                "contact_offset_rad": aligned,
                "contact_offset_se_rad": eps_se,
                "contact_stiffness_factor": float(est[0]),
                "contact_stiffness_factor_se": float(se[0]),
                "friction_factor": float(est[1]), "friction_factor_se": float(se[1]),
            })
        first += len(log.windows)
    logs = [s["log"] for s in strikes]

    def rel(name: str) -> tuple[list[float], list[float]]:
        # relative to each log's mean factor (about 1)
        means = {lg: float(np.nanmean([s[name] for s in strikes if s["log"] == lg]))
                 for lg in set(logs)}
        return ([s[name] / means[s["log"]] for s in strikes],
                [s[f"{name}_se"] / means[s["log"]] for s in strikes])

    found = {
        "contact_stiffness_rel_std": deconvolved_std(*rel("contact_stiffness_factor"), logs),
        "friction_rel_std": deconvolved_std(*rel("friction_factor"), logs),
        "contact_offset_std_rad": deconvolved_std(
            [s["contact_offset_rad"] for s in strikes],
            [s["contact_offset_se_rad"] for s in strikes], logs),
    }
    terms = {name: {"value": entry["value"] if math.isfinite(entry["value"]) else None,
                    "ci95": entry["ci95"], "unit": TERMS[name][0],
                    "meaning": TERMS[name][1], "n_strikes": entry["n"],
                    "raw_std": entry["raw_std"] if math.isfinite(entry["raw_std"]) else None,
                    "estimation_se": (entry["estimation_se"]
                                      if math.isfinite(entry["estimation_se"]) else None)}
             for name, entry in found.items()}
    return {"terms": terms, "strikes": strikes,
            "method": ("per-strike estimates at the fit's optimum (alignment's contact offset; "
                       "one Gauss-Newton step per strike for the contact stiffness and drag "
                       "factors), each log's mean removed, their estimation error deconvolved "
                       "by maximum likelihood; 95 % intervals by the profile likelihood")}


def strike_variation(terms: dict[str, Any], *, seed: int = 0) -> StrikeVariation:
    """The :class:`StrikeVariation` of identified ``terms`` (a term not identified: none)."""
    def value(name: str) -> float:
        v = terms.get(name, {}).get("value")
        return float(v) if v is not None and math.isfinite(float(v)) else 0.0

    return StrikeVariation(contact_stiffness_rel_std=value("contact_stiffness_rel_std"),
                           friction_rel_std=value("friction_rel_std"),
                           contact_offset_std_rad=value("contact_offset_std_rad"), seed=seed)
