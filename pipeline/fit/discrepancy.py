"""The identified twin's structural misfit, measured on the conditions it was fitted to: the
model-discrepancy term of its prediction intervals.

The twin's own predictive distribution (:mod:`rigtwin.pipeline.fit.prediction`) holds the
parameters' uncertainty, the variation and the sampling of N strikes; it does not hold the bias
of a structure that models the rig only approximately (an actuator loop, a friction law none of
the structures has): that bias moves a condition's statistics by a few per cent, and no
parameter interval covers it. The logs the twin was fitted to show it: after the fit each
training condition is predicted for as many strikes as its logs hold, and per statistic its
misfit is

- ``d = measured/predicted − 1`` for the means (peak force, RMS power), on the natural scale
  as their intervals are;
- ``d = ln(measured/predicted)`` for the spreads (the standard deviation, the coefficients of
  variation, ``Cvr``), on the log scale as their intervals are;

and ``v``, the twin's own predictive variance on that scale (the relative ``s²·(1 + 1/M)`` over
the ``M`` draws), is what the misfit would scatter by were the twin's structure right. The
misfit is modelled as a discrepancy common to the conditions plus one of each condition
(Kennedy and O'Hagan's model discrepancy with a constant mean): ``d_i = b + δ_i + e_i``,
``δ_i ~ N(0, τ²)``, ``e_i ~ N(0, v_i)``. Over the ``K`` training conditions::

    b = mean(d),   τ² = max(0, var(d) − mean(v)),   se(b)² = var(d)/K

(``var`` with ``K − 1`` degrees of freedom). A new condition's prediction is the twin's centre
corrected by ``b`` (× ``1 + b`` for a mean, × ``e^b`` for a spread) and its interval adds
``τ² + se(b)²`` (× the centre² for a mean) to the twin's own variance, with the
Welch–Satterthwaite degrees of freedom of the sum, ``(v + a)² / (v²/(M − 1) + a²/(K − 1))``,
``a = τ² + se(b)²``: an estimate from a few conditions widens it more (and it is never
narrower than the twin's own interval, which more degrees of freedom than the twin's could make
it). With a single training condition there is no spread to tell ``b`` from ``δ``: ``b = 0``
and ``τ² = max(0, d² − v)`` with one degree of freedom.
identification.json holds the terms under ``"discrepancy"`` (docs/rig.md, "Predictions and their
check").
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

__all__ = ["LOG_SCALE", "MEAN_SCALE", "combined_interval", "discrepancy_term", "misfit"]

LOG_SCALE = frozenset({"peak_force_std_n", "cv_force", "cv_velocity", "cv_displacement", "cvr"})
"""The statistics whose intervals (and misfits) are on the log scale; the rest are means."""

MEAN_SCALE = frozenset({"peak_force_mean_n", "rms_power_mean_w"})


def misfit(statistic: str, predicted: float, measured: float) -> float:
    """The relative misfit of ``measured`` against ``predicted`` on ``statistic``'s scale
    (module docstring); NaN when either is not a positive finite number (a log scale) or the
    prediction is 0."""
    if not (math.isfinite(predicted) and math.isfinite(measured)) or predicted == 0:
        return math.nan
    if statistic in LOG_SCALE:
        if predicted <= 0 or measured <= 0:
            return math.nan
        return math.log(measured / predicted)
    return measured / predicted - 1.0


def discrepancy_term(misfits: Sequence[float], variances: Sequence[float]) -> dict[str, Any]:
    """The discrepancy of ``K`` conditions' relative ``misfits`` given the twin's own relative
    predictive ``variances`` of them (module docstring): ``{"bias", "bias_se", "rel_std", "df",
    "n_conditions", "rms_misfit", "rms_twin_std"}``. With no condition every term is 0 (nothing
    measured says the twin is biased) and ``df`` 0."""
    d = np.asarray(misfits, dtype=float)
    v = np.asarray(variances, dtype=float)
    ok = np.isfinite(d) & np.isfinite(v) & (v >= 0)
    d, v = d[ok], v[ok]
    k = len(d)
    if k == 0:
        return {"bias": 0.0, "bias_se": 0.0, "rel_std": 0.0, "df": 0, "n_conditions": 0,
                "rms_misfit": None, "rms_twin_std": None}
    mean_v = float(np.mean(v))
    rms = {"n_conditions": k, "rms_misfit": math.sqrt(float(np.mean(d * d))),
           "rms_twin_std": math.sqrt(mean_v)}
    if k == 1:
        return {"bias": 0.0, "bias_se": 0.0,
                "rel_std": math.sqrt(max(float(d[0] ** 2) - mean_v, 0.0)), "df": 1, **rms}
    spread = float(np.var(d, ddof=1))
    return {"bias": float(np.mean(d)), "bias_se": math.sqrt(spread / k),
            "rel_std": math.sqrt(max(spread - mean_v, 0.0)), "df": k - 1, **rms}


def combined_interval(centre: float, twin_variance: float, twin_df: int,
                      term: Mapping[str, Any] | None, *, log: bool
                      ) -> tuple[float, float, float]:
    """``(prediction, low, high)``: the twin's ``centre`` corrected by the discrepancy ``term``'s
    bias and the 95 % interval of the twin's own predictive variance ``twin_variance`` (with
    ``twin_df`` degrees of freedom) widened by the term's variance (module docstring;
    ``term`` ``None`` or empty: the twin's own interval). ``centre`` and the variance are on the
    statistic's scale (the log's for ``log``, else natural); the result is on the natural
    scale."""
    bias = float(term.get("bias") or 0.0) if term else 0.0
    tau = float(term.get("rel_std") or 0.0) if term else 0.0
    se = float(term.get("bias_se") or 0.0) if term else 0.0
    k = int(term.get("df") or 0) if term else 0
    if log:
        centre, added = centre + bias, tau * tau + se * se
    else:
        centre, twin_variance = centre * (1.0 + bias), twin_variance * (1.0 + bias) ** 2
        added = (tau * tau + se * se) * centre * centre
    half = float(stats.t.ppf(0.975, twin_df)) * math.sqrt(max(twin_variance, 0.0))
    if added > 0 and k > 0:
        total = twin_variance + added
        df = total * total / (twin_variance ** 2 / max(twin_df, 1) + added ** 2 / k)
        # more degrees of freedom than the twin's own may give a smaller t: never narrower
        half = max(half, float(stats.t.ppf(0.975, df)) * math.sqrt(total))
    lo, hi = centre - half, centre + half
    if log:
        return math.exp(centre), math.exp(lo), math.exp(hi)
    return centre, lo, hi
