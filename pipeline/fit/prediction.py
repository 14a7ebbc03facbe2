"""What the identified twin predicts the rig will measure: N new strikes of a condition, with 95 %
prediction intervals.

A prediction draws ``draws`` twins: each draw takes the rig's parameters from the fit's
covariance (:func:`parameter_covariance`: the correlations of ``(JᵀJ)⁻¹`` at the optimum scaled
to the reported standard errors, which hold the cluster-robust and alignment parts and any
widening across structures) and the variation's standard deviations from their intervals
(normal, the half-width of the 95 % interval over 1.96, cut at 0), then runs ``N`` strikes of
every condition on that twin, each strike with its own draws of the variation
(:class:`rigtwin.twin.variation.StrikeVariation`), in one batch
(:func:`rigtwin.twin.strike_batch.simulate_strikes`, each condition's strikes a series as on the
rig). Each strike is measured by docs/metrics.md's definitions
(:func:`rigtwin.pipeline.analysis.metrics.collision_metrics`, with the campaign's nominal ``kr``
and ``cir`` for the RMS power, as a hardware log is) and each draw's N strikes are summarised
(:func:`rigtwin.pipeline.analysis.metrics.summary_table`).

The draws' statistics are the predictive distribution of what N new strikes will measure: it
holds the parameters' uncertainty, the variation's (and its uncertainty) and the sampling of N
strikes. The prediction is their centre; the twin's own 95 % interval is
``centre ± t(0.975, M−1)·s·√(1 + 1/M)`` over the ``M`` draws, on the log scale for the spreads
(standard deviation, coefficients of variation, ``Cvr``: positive and skewed), on the natural
scale for the means.

That distribution is the twin's: it does not hold the bias of its structure, which models the rig
only approximately. The prediction and its 95 % **prediction** interval take in the twin's
structural misfit measured on the conditions it was fitted to (``IdentifiedTwin.discrepancy``,
:mod:`rigtwin.pipeline.fit.discrepancy`): the centre corrected by the misfit common to them
(``b``: × ``1 + b`` for a mean, × ``e^b`` on the log scale) and the interval
``centre ± t(0.975, ν)·√(s²·(1 + 1/M) + τ² + se(b)²)`` (``τ`` and ``se(b)`` × the centre for a
mean), ``τ`` the misfit's scatter between conditions beyond the twin's own, ``ν`` the
Welch–Satterthwaite degrees of freedom of the sum.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from rigtwin.pipeline.analysis.metrics import (
    CONSTANT_DECIMALS,
    TRIAL_COLUMNS,
    collision_metrics,
    summary_table,
)
from rigtwin.pipeline.analysis.segment import SegmentThresholds, split_collisions
from rigtwin.pipeline.fit.discrepancy import LOG_SCALE, combined_interval
from rigtwin.pipeline.fit.parameters import RIG_KEYS
from rigtwin.pipeline.fit.result import FitResult
from rigtwin.pipeline.storage.schema import derive_seed
from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.strike_batch import Strike, simulate_strikes
from rigtwin.twin.variation import StrikeVariation

__all__ = [
    "DEFAULT_DRAWS",
    "STATISTICS",
    "Condition",
    "IdentifiedTwin",
    "Prediction",
    "parameter_covariance",
    "predict_conditions",
    "predictive_moments",
    "with_nominal_feedforward",
]

FloatArray = npt.NDArray[np.float64]

STATISTICS: dict[str, str] = {
    "peak_force_mean_n": "peak_force_mean",
    "peak_force_std_n": "peak_force_std",
    "cv_force": "peak_force_cv",
    "cv_velocity": "peak_velocity_cv",
    "cv_displacement": "peak_displacement_cv",
    "cvr": "cvr",
    "rms_power_mean_w": "rms_power_mean",
}
"""The predicted statistics (docs/metrics.md) → their column of the summary table."""

_LOG_SCALE = LOG_SCALE

DEFAULT_DRAWS = 60
"""Twins drawn per prediction. The interval's half-width is ``t(0.975, M − 1)·s`` with ``s``
estimated from the ``M`` draws: at 20 draws ``t`` is 2.09 and ``s`` itself scatters by ±16 %
(``1/√(2(M − 1))``), so the same condition's interval came out 16 % wider or narrower from one
set of draws to another; at 60, 2.00 and ±9 % (docs/rig.md, "Predictions and their check").
The shipped campaign's 12 conditions of 20 strikes: 14 400 strikes, about 20 s on 2 cores."""

VARIATION_TERMS = ("contact_stiffness_rel_std", "friction_rel_std", "contact_offset_std_rad")


@dataclass(frozen=True, kw_only=True)
class Condition:
    """A condition to predict: the profile (``hyperbolic``, ``peak_constant``,
    ``medium_constant``), η, the constant damping (``None`` for the hyperbolic profile), and
    rig values it changes (a sweep design's ``c0``, ``cmax``, the plate's amplitude...)."""

    profile: str
    eta: float
    damping_nms_per_rad: float | None = None
    overrides: tuple[tuple[str, Any], ...] = ()

    @property
    def key(self) -> tuple[str, float, float | None]:
        return (self.profile, float(self.eta), self.damping_nms_per_rad)


@dataclass(frozen=True, kw_only=True, eq=False)
class IdentifiedTwin:
    """The identified rig: its parameters, their covariance, its variation and their
    uncertainty, and what the metrics take from the campaign (nominal ``kr``, ``cir``; the
    segmentation thresholds)."""

    params: RigParams
    keys: tuple[str, ...]
    """The rig parameters drawn from the covariance."""
    covariance: FloatArray
    variation: Mapping[str, Mapping[str, Any]]
    """Per :data:`VARIATION_TERMS` term: ``value`` and ``ci95``."""
    metric_kr_nm_per_rad: float
    metric_cir_nms_per_rad: float
    thresholds: SegmentThresholds = field(default_factory=SegmentThresholds)
    discrepancy: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Per statistic (:data:`STATISTICS`) the structural misfit measured on the training
    conditions (:func:`rigtwin.pipeline.fit.discrepancy.discrepancy_term`: ``rel_std``, ``df``),
    added to the prediction intervals; empty: the twin's own uncertainty only."""

    def draw_params(self, rng: np.random.Generator) -> RigParams:
        """One draw of the rig's parameters (kept positive)."""
        if not self.keys:
            return self.params
        mean = np.array([float(getattr(self.params, k)) for k in self.keys])
        vals, vecs = np.linalg.eigh(0.5 * (self.covariance + self.covariance.T))
        z = vecs @ (np.sqrt(np.clip(vals, 0.0, None)) * rng.standard_normal(len(mean)))
        drawn = np.maximum(mean + z, 1e-6 * np.abs(mean))
        return self.params.with_overrides(**dict(zip(self.keys, drawn.tolist(), strict=True)))

    def draw_variation(self, rng: np.random.Generator) -> dict[str, float]:
        """One draw of the variation's standard deviations from their intervals."""
        out: dict[str, float] = {}
        for term in VARIATION_TERMS:
            entry = self.variation.get(term, {})
            value = entry.get("value")
            if value is None or not math.isfinite(float(value)):
                out[term] = 0.0
                continue
            ci = entry.get("ci95")
            sd = (float(ci[1]) - float(ci[0])) / (2 * 1.959964) if ci else 0.0
            out[term] = max(float(value) + sd * float(rng.standard_normal()), 0.0)
        return out


def with_nominal_feedforward(params: RigParams, nominal: RigParams) -> RigParams:
    """``params`` with the plate controller's feed-forward ``ĉie`` pinned to ``nominal``'s.

    The controller was programmed with the campaign's ``cie``; identification fits the plant's
    ``cie`` with that feed-forward held (docs/rig.md, Model 2). A rig table that leaves the
    feed-forward unset makes it follow ``cie``, which would drive the twin's plate harder by the
    identified excess (on an emulated rig with ``cie`` 25 % above nominal: +7 % peak force)."""
    if params.cie_feedforward_nms_per_rad is not None:
        return params
    return params.with_overrides(cie_feedforward_nms_per_rad=nominal.cie_ff_nms_per_rad)


def parameter_covariance(result: FitResult) -> dict[str, Any]:
    """The covariance of the identified rig parameters (module docstring): ``{"keys",
    "matrix", "correlation"}``, the identifiable rig parameters only."""
    entries = result.entries()
    fitted = [s for s in result.problem.fitted
              if s.key in RIG_KEYS and entries[s.key].get("identifiable")
              and entries[s.key].get("std_error") is not None]
    keys = [s.key for s in fitted]
    if not keys:
        return {"keys": [], "matrix": [], "correlation": []}
    ev = result.evaluator
    x = ev.x_of(result.values)
    J = ev.jac_fd(x)
    index = [ev.problem.fitted.index(s) for s in fitted]
    Jk = J[:, index]
    inv = np.linalg.pinv(Jk.T @ Jk)
    d = np.sqrt(np.clip(np.diag(inv), 1e-300, None))
    corr = np.clip(inv / np.outer(d, d), -1.0, 1.0)
    np.fill_diagonal(corr, 1.0)
    se = np.array([float(entries[k]["std_error"]) for k in keys])
    cov = corr * np.outer(se, se)
    return {"keys": keys, "matrix": cov.tolist(), "correlation": corr.tolist()}


@dataclass(frozen=True, kw_only=True, eq=False)
class Prediction:
    """Per condition and statistic the prediction and its 95 % prediction interval (``rows``:
    ``profile, eta, damping_nms_per_rad, statistic, predicted, pi95_low, pi95_high``), and
    every draw's statistics (``draws``: one row per condition and draw)."""

    rows: pd.DataFrame
    draws: pd.DataFrame
    n_strikes: int
    n_draws: int
    conditions: tuple[Condition, ...]


def _profile(condition: Condition, params: RigParams) -> Hyperbolic | Constant:
    if condition.profile == "hyperbolic":
        return Hyperbolic(c0_nms_per_rad=params.c0_nms_per_rad,
                          cmax_nms_per_rad=params.cmax_nms_per_rad, eta=condition.eta)
    if condition.damping_nms_per_rad is None:
        raise ValueError(f"condition {condition.key}: a constant profile needs its damping")
    return Constant(c_nms_per_rad=float(condition.damping_nms_per_rad))


@dataclass(frozen=True, kw_only=True)
class _Series:
    """One condition on one drawn twin: N strikes."""

    condition: int
    draw: int
    params: RigParams
    profile: Hyperbolic | Constant
    factors: tuple[tuple[float, float, float], ...]


def run_series(series: Sequence[_Series], thresholds: SegmentThresholds, kr: float,
               cir: float) -> list[dict[str, Any]]:
    """The strikes of every series in one batch, measured (docs/metrics.md): one trial row
    (:data:`TRIAL_COLUMNS`) per strike, ``source`` the draw, ``log`` the condition."""
    strikes: list[Strike] = []
    follows: list[bool] = []
    owner: list[tuple[int, int]] = []
    for j, s in enumerate(series):
        for k, (fk, ff, eps) in enumerate(s.factors):
            strikes.append(Strike(params=s.params, profile=s.profile,
                                  contact_stiffness_factor=fk, friction_factor=ff,
                                  contact_offset_rad=eps))
            follows.append(k > 0)
            owner.append((j, k + 1))
    runs = simulate_strikes(strikes, follows=follows, post_s=thresholds.window_s + 0.1)
    t = runs.t_s
    dt = float(t[1] - t[0])
    rows: list[dict[str, Any]] = []
    for i, (j, number) in enumerate(owner):
        s = series[j]
        row: dict[str, Any] = {
            "source": str(s.draw), "campaign": "prediction", "log": str(s.condition),
            "collision": number, "profile": "prediction", "eta": float(s.condition),
            "damping_nms_per_rad": math.nan, "onset_s": math.nan, "complete": False,
            "peak_force_n": math.nan, "peak_displacement_rad": math.nan,
            "peak_velocity_rad_s": math.nan, "rms_power_w": math.nan,
            "damping_at_peak_nms_per_rad": math.nan,
        }
        if runs.reached[i]:
            force = runs.force_n[i]
            found = split_collisions(t, force, thresholds)
            if found:
                c = found[0]
                row["onset_s"], row["complete"] = c.t_on_s, bool(c.complete)
                row.update(collision_metrics(t, runs.theta_r_rad[i], runs.omega_r_rad_s[i],
                                             force, c, profile=s.profile, kr_nm_per_rad=kr,
                                             cir_nms_per_rad=cir, dt_s=dt))
        rows.append(row)
    return rows


def predictive_moments(values: FloatArray, log: bool) -> tuple[float, float, int]:
    """``(centre, variance, df)`` of the draws' ``values`` of one statistic on its scale (the
    log's for ``log``): their mean, the predictive variance ``s²·(1 + 1/M)`` of a new value and
    ``M − 1`` (NaN, NaN, 0 with fewer than two usable draws)."""
    v = values[np.isfinite(values)]
    if log:
        v = v[v > 0]
    m = len(v)
    if m < 2:
        return math.nan, math.nan, 0
    x = np.log(v) if log else v
    sd = float(np.std(x, ddof=1))
    return float(np.mean(x)), sd * sd * (1.0 + 1.0 / m), m - 1


def _interval(values: FloatArray, log: bool, term: Mapping[str, Any] | None = None
              ) -> tuple[float, float, float]:
    centre, variance, df = predictive_moments(values, log)
    if df < 1:
        return math.nan, math.nan, math.nan
    return combined_interval(centre, variance, df, term, log=log)


def _series_of(twin: IdentifiedTwin, conditions: Sequence[Condition], n_strikes: int,
               draws: int, seed: int, dampings: Mapping[tuple[int, int], float] | None = None,
               ) -> list[_Series]:
    out = []
    for m in range(draws):
        rng = np.random.default_rng(derive_seed("prediction", seed, m))
        params = twin.draw_params(rng)
        sigma = twin.draw_variation(rng)
        for ci, cond in enumerate(conditions):
            p = params.with_overrides(**dict(cond.overrides)) if cond.overrides else params
            if dampings is not None:
                if (ci, m) not in dampings:
                    continue  # no constant to run: this draw's hyperbolic strikes gave none
                cond = Condition(profile=cond.profile, eta=cond.eta,
                                 damping_nms_per_rad=dampings[(ci, m)], overrides=cond.overrides)
            var = StrikeVariation(**sigma, seed=derive_seed("prediction strikes", seed, m,
                                                            list(cond.key)[:2]))
            d = var.draw(n_strikes)
            factors = tuple((float(d.contact_stiffness_factor[k]), float(d.friction_factor[k]),
                             float(d.contact_offset_rad[k])) for k in range(1, n_strikes + 1))
            out.append(_Series(condition=ci, draw=m, params=p, profile=_profile(cond, p),
                               factors=factors))
    return out


def _run_all(twin: IdentifiedTwin, series: Sequence[_Series], executor: Executor | None,
             workers: int, tick: Callable[[int], None]) -> pd.DataFrame:
    """Every series' trial rows, in ``workers`` tasks on ``executor`` (here when ``None``)."""
    args = (twin.thresholds, twin.metric_kr_nm_per_rad, twin.metric_cir_nms_per_rad)
    per_task = max(1, math.ceil(len(series) / max(1, 2 * workers)))
    chunks = [list(series[i:i + per_task]) for i in range(0, len(series), per_task)]
    rows: list[dict[str, Any]] = []
    if executor is None or workers <= 1:
        for chunk in chunks:
            rows.extend(run_series(chunk, *args))
            tick(len(chunk))
    else:
        futures = [executor.submit(run_series, chunk, *args) for chunk in chunks]
        for fut, chunk in zip(futures, chunks, strict=True):
            rows.extend(fut.result())
            tick(len(chunk))
    return pd.DataFrame(rows, columns=list(TRIAL_COLUMNS))


def _summaries(trials: pd.DataFrame) -> pd.DataFrame:
    """Per (draw, condition) the summary statistics of its strikes."""
    if trials.empty:
        return pd.DataFrame()
    frame = summary_table(trials.astype({"complete": bool}))
    frame["draw"] = frame["source"].astype(int)
    frame["condition"] = frame["eta"].astype(int)
    return frame


def predict_conditions(
    twin: IdentifiedTwin,
    conditions: Sequence[Condition],
    *,
    n_strikes: int,
    draws: int = DEFAULT_DRAWS,
    seed: int = 0,
    executor: Executor | None = None,
    workers: int = 1,
    tick: Callable[[int], None] | None = None,
    derive_constants: bool = False,
    discrepancy: bool = True,
) -> Prediction:
    """Predict ``conditions`` (module docstring), ``n_strikes`` strikes each, ``draws`` twins.

    ``discrepancy``: the predictions are corrected by the twin's structural misfit on the
    training conditions (``twin.discrepancy``) and their intervals hold its scatter as well as
    the twin's own uncertainty; ``False``, the twin's own only (the rows' ``twin_predicted``,
    ``twin_pi95_low``, ``twin_pi95_high`` are those either way).

    ``derive_constants``: ``peak_constant`` / ``medium_constant`` conditions get their damping
    from each draw's hyperbolic strikes of the same η and overrides by the Table I procedure
    (``cp`` the mean damping at the peak displacement, ``cm = (cp + c0)/2``), as the rig's
    protocol derives them; otherwise their ``damping_nms_per_rad`` is used. A draw none of whose
    hyperbolic strikes completes has no constants to derive: it gives those conditions no value
    (an interval needs two draws that have one; without them it is NaN, which a sweep counts as
    reaching the force limit)."""
    if n_strikes < 2:
        raise ValueError("a prediction needs at least 2 strikes per condition (a spread)")
    if draws < 3:
        raise ValueError("a prediction needs at least 3 draws")
    conditions = tuple(conditions)
    count = tick or (lambda _n: None)
    hyper = [i for i, c in enumerate(conditions) if c.profile == "hyperbolic"]
    rest = [i for i in range(len(conditions)) if i not in hyper]
    frames: list[pd.DataFrame] = []
    if derive_constants and rest:
        first = _series_of(twin, [conditions[i] for i in hyper], n_strikes, draws, seed)
        first = [_Series(condition=hyper[s.condition], draw=s.draw, params=s.params,
                         profile=s.profile, factors=s.factors) for s in first]
        trials_h = _run_all(twin, first, executor, workers, count)
        frames.append(trials_h)
        dampings: dict[tuple[int, int], float] = {}
        done = trials_h[trials_h["complete"].astype(bool)]
        for i in rest:
            cond = conditions[i]
            match = [h for h in hyper if conditions[h].eta == cond.eta
                     and conditions[h].overrides == cond.overrides]
            if not match:
                raise ValueError(f"condition {cond.key}: no hyperbolic condition at η "
                                 f"{cond.eta:g} to derive its constant from")
            for m in range(draws):
                sel = done[(done["log"] == str(match[0])) & (done["source"] == str(m))]
                cp = float(sel["damping_at_peak_nms_per_rad"].mean()) if len(sel) else math.nan
                if not math.isfinite(cp):
                    continue  # no complete strike: the draw has no value of the constants
                cp = round(cp, CONSTANT_DECIMALS)
                c0 = twin.params.with_overrides(**dict(cond.overrides)).c0_nms_per_rad
                dampings[(i, m)] = (cp if cond.profile == "peak_constant"
                                    else round((cp + c0) / 2, CONSTANT_DECIMALS))
        second = _series_of(twin, [conditions[i] for i in rest], n_strikes, draws, seed,
                            {(rest.index(i), m): v for (i, m), v in dampings.items()})
        second = [_Series(condition=rest[s.condition], draw=s.draw, params=s.params,
                          profile=s.profile, factors=s.factors) for s in second]
        frames.append(_run_all(twin, second, executor, workers, count))
    else:
        frames.append(_run_all(twin, _series_of(twin, conditions, n_strikes, draws, seed),
                               executor, workers, count))
    trials = pd.concat(frames, ignore_index=True)
    summary = _summaries(trials)
    rows = []
    for ci, cond in enumerate(conditions):
        sel = summary[summary["condition"] == ci] if len(summary) else summary
        for stat, column in STATISTICS.items():
            values = (sel[column].to_numpy(dtype=float) if len(sel)
                      else np.zeros(0))
            log = stat in _LOG_SCALE
            own, twin_lo, twin_hi = _interval(values, log)
            term = twin.discrepancy.get(stat) if discrepancy else None
            centre, lo, hi = _interval(values, log, term) if term else (own, twin_lo, twin_hi)
            rows.append({"profile": cond.profile, "eta": float(cond.eta),
                         "damping_nms_per_rad": (math.nan if cond.damping_nms_per_rad is None
                                                 else float(cond.damping_nms_per_rad)),
                         "statistic": stat, "predicted": centre, "pi95_low": lo,
                         "pi95_high": hi, "twin_predicted": own, "twin_pi95_low": twin_lo,
                         "twin_pi95_high": twin_hi})
    draws_frame = summary.drop(columns=["source", "campaign", "profile", "eta"],
                               errors="ignore") if len(summary) else summary
    return Prediction(rows=pd.DataFrame(rows), draws=draws_frame, n_strikes=n_strikes,
                      n_draws=draws, conditions=conditions)
