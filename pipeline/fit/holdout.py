"""``rigtwin identify --holdout-conditions SPEC``: whole conditions left out of the fit, and what
the identified twin predicts for them beside what their logs measured.

``SPEC`` is a comma-separated list of selectors, each ``key=value`` (``eta=1.5``,
``profile=peak_constant``, ``damping=0.31``) or several joined by ``+``
(``profile=peak_constant+eta=1.5``): a log is held out when its condition matches any selector
(every part of it). The held-out logs take no part in the fit (nor in the variation's
estimate); afterwards each held-out condition is predicted on the identified twin
(:mod:`rigtwin.pipeline.fit.prediction`) for as many strikes as its logs hold complete
collisions, and identification.json's ``"prediction_check"`` holds, per condition and statistic,
the prediction, its 95 % prediction interval, what the logs measured (docs/metrics.md, the same
definitions) and whether it is inside.

:func:`attach` also puts the fit's predictive model into the result: the identified variation
(:mod:`rigtwin.pipeline.fit.variation`) and the parameters' covariance
(:func:`rigtwin.pipeline.fit.prediction.parameter_covariance`), which ``rigtwin predict`` reads.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd

from rigtwin.pipeline.analysis.metrics import log_trials, summary_table
from rigtwin.pipeline.errors import IdentifyError
from rigtwin.pipeline.fit.discrepancy import LOG_SCALE, discrepancy_term, misfit
from rigtwin.pipeline.fit.outputs import identified_params
from rigtwin.pipeline.fit.prediction import (
    DEFAULT_DRAWS,
    STATISTICS,
    Condition,
    IdentifiedTwin,
    parameter_covariance,
    predict_conditions,
    predictive_moments,
    with_nominal_feedforward,
)
from rigtwin.pipeline.fit.result import FitResult
from rigtwin.pipeline.fit.variation import estimate_variation
from rigtwin.pipeline.storage.dataset import LogRecord
from rigtwin.pipeline.storage.thresholds import SegmentThresholds

__all__ = ["Selector", "attach", "parse_holdout_conditions", "split_conditions"]

_KEYS = ("damping", "eta", "profile")

_TRAINING_STRIKES = 12000
"""The strikes the training conditions' predictions may take (all their draws): as many draws as
a prediction's (:data:`~rigtwin.pipeline.fit.prediction.DEFAULT_DRAWS`, 60) up to 200 training
strikes, fewer beyond (at least :data:`_MIN_DRAWS`)."""
_MIN_DRAWS = 5


@dataclass(frozen=True, kw_only=True)
class Selector:
    """One selector of ``--holdout-conditions``: every given part must match."""

    profile: str | None = None
    eta: float | None = None
    damping: float | None = None

    def matches(self, condition: tuple[str, float, float | None]) -> bool:
        profile, eta, damping = condition
        if self.profile is not None and profile != self.profile:
            return False
        if self.eta is not None and not math.isclose(eta, self.eta, abs_tol=1e-9):
            return False
        return not (self.damping is not None and (
            damping is None or not math.isclose(damping, self.damping, abs_tol=1e-9)))

    def describe(self) -> str:
        parts = [f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                 for k, v in (("profile", self.profile), ("eta", self.eta),
                              ("damping", self.damping)) if v is not None]
        return "+".join(parts)


def parse_holdout_conditions(text: str) -> tuple[Selector, ...]:
    """``"eta=1.5,profile=peak_constant+eta=0.5"`` → the selectors (module docstring)."""
    out: list[Selector] = []
    for item in (part.strip() for part in text.split(",")):
        if not item:
            raise IdentifyError(f"--holdout-conditions {text!r}: an empty selector; give "
                                "key=value selectors separated by commas, e.g. eta=1.5")
        fields: dict[str, Any] = {}
        for piece in item.split("+"):
            key, sep, value = piece.strip().partition("=")
            key = key.strip()
            if not sep or key not in _KEYS or not value.strip():
                raise IdentifyError(
                    f"--holdout-conditions {text!r}: {piece.strip()!r} is not key=value with a "
                    f"key of {', '.join(_KEYS)} (e.g. eta=1.5, profile=peak_constant)")
            if key in fields:
                raise IdentifyError(f"--holdout-conditions {text!r}: {key} given twice in "
                                    f"{item!r}")
            if key == "profile":
                fields[key] = value.strip()
                continue
            try:
                number = float(value)
            except ValueError:
                number = math.nan
            if not math.isfinite(number):
                raise IdentifyError(f"--holdout-conditions {text!r}: {key}={value.strip()!r} "
                                    "must be a finite number")
            fields[key] = number
        out.append(Selector(**fields))
    return tuple(out)


def _condition(record: LogRecord) -> tuple[str, float, float | None]:
    m = record.meta
    return (m.profile, float(m.eta), m.damping_nms_per_rad)


def split_conditions(records: Sequence[LogRecord], selectors: Sequence[Selector],
                     *, where: str = "the dataset") -> tuple[list[LogRecord], list[LogRecord]]:
    """``(kept, held out)`` hardware logs of ``records`` (other sources are kept as they are:
    identification ignores them)."""
    if not selectors:
        return list(records), []
    kept: list[LogRecord] = []
    held: list[LogRecord] = []
    for r in records:
        hardware = r.meta.source == "hardware"
        (held if hardware and any(s.matches(_condition(r)) for s in selectors)
         else kept).append(r)
    if not held:
        found = sorted({_condition(r) for r in records if r.meta.source == "hardware"},
                       key=lambda c: (c[0], c[1], -1.0 if c[2] is None else c[2]))
        listed = "; ".join(f"{p} η={e:g}" + ("" if d is None else f" c={d:g}")
                           for p, e, d in found) or "none"
        raise IdentifyError(f"--holdout-conditions {', '.join(s.describe() for s in selectors)}"
                            f": no hardware log of {where} matches (its conditions: {listed})")
    if not any(r.meta.source == "hardware" for r in kept):
        raise IdentifyError(f"--holdout-conditions {', '.join(s.describe() for s in selectors)}"
                            f" holds out every hardware log of {where}; leave some to fit")
    return kept, held


def twin_of(result: FitResult, predictive: dict[str, Any]) -> IdentifiedTwin:
    """The identified twin of ``result`` with its ``predictive`` model (:func:`attach`)."""
    cov = predictive["parameter_covariance"]
    first = result.problem.logs[0]
    nominal = first.params
    return IdentifiedTwin(
        params=with_nominal_feedforward(identified_params(result), nominal),
        keys=tuple(cov["keys"]),
        covariance=np.asarray(cov["matrix"], dtype=float).reshape(len(cov["keys"]),
                                                                  len(cov["keys"])),
        variation=predictive["variation"],
        discrepancy=predictive.get("discrepancy", {}).get("statistics", {}),
        metric_kr_nm_per_rad=float(result.initial.get("kr_nm_per_rad", nominal.kr_nm_per_rad)),
        metric_cir_nms_per_rad=float(result.initial.get("cir_nms_per_rad",
                                                        nominal.cir_nms_per_rad)),
    )


def measured(records: Sequence[LogRecord]) -> dict[tuple[str, float, float | None],
                                                   dict[str, Any]]:
    """Per condition of ``records``: the statistics its logs measured and ``n``."""
    trials = pd.concat([log_trials(r.signals(), r.meta) for r in records], ignore_index=True)
    trials["source"] = "hardware"
    out: dict[tuple[str, float, float | None], dict[str, Any]] = {}
    for _, row in summary_table(trials).iterrows():
        damping = row["damping_nms_per_rad"]
        key = (str(row["profile"]), float(row["eta"]),
               None if not math.isfinite(float(damping)) else float(damping))
        out[key] = {"n": int(row["n"]), **{stat: float(row[col])
                                           for stat, col in STATISTICS.items()}}
    return out


def prediction_check(result: FitResult, predictive: dict[str, Any],
                     held: Sequence[LogRecord], selectors: Sequence[Selector], *,
                     executor: Executor | None, workers: int, seed: int,
                     tick: Callable[[int], None] | None = None) -> dict[str, Any]:
    """identification.json's ``"prediction_check"`` (module docstring)."""
    twin = twin_of(result, predictive)
    thresholds = SegmentThresholds.from_mapping(held[0].meta.thresholds)
    twin = replace(twin, thresholds=thresholds)
    found = measured(held)
    conditions = []
    for key, values in sorted(found.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        if values["n"] >= 2:
            conditions.append((Condition(profile=key[0], eta=key[1],
                                         damping_nms_per_rad=key[2]), values))
    entries = []
    for cond, values in conditions:
        pred = predict_conditions(twin, [cond], n_strikes=values["n"], seed=seed,
                                  executor=executor, workers=workers, tick=tick)
        stats = {}
        for _, row in pred.rows.iterrows():
            stat = str(row["statistic"])
            value = values[stat]
            lo, hi = float(row["pi95_low"]), float(row["pi95_high"])
            stats[stat] = {"predicted": float(row["predicted"]), "pi95": [lo, hi],
                           "twin_predicted": float(row["twin_predicted"]),
                           "twin_pi95": [float(row["twin_pi95_low"]),
                                         float(row["twin_pi95_high"])],
                           "measured": value,
                           "inside": bool(math.isfinite(value) and lo <= value <= hi)}
        entries.append({"profile": cond.profile, "eta": cond.eta,
                        "damping_nms_per_rad": cond.damping_nms_per_rad,
                        "n_strikes": values["n"], "draws": pred.n_draws,
                        "logs": sorted(r.meta.log for r in held
                                       if _condition(r) == cond.key),
                        "statistics": stats})
    inside = [s["inside"] for e in entries for k, s in e["statistics"].items()
              if k in ("peak_force_mean_n", "cvr")]
    return {"held_out": [s.describe() for s in selectors], "conditions": entries,
            "inside_rate_peak_force_mean_and_cvr": (float(np.mean(inside)) if inside
                                                    else None),
            "note": ("per held-out condition, what the identified twin predicts for as many "
                     "new strikes as its logs hold (parameters drawn from the fit's covariance, "
                     "strikes from the identified variation) with the 95 % prediction interval "
                     "(pi95: with the twin's structural misfit on the training conditions, "
                     "\"discrepancy\"; twin_pi95: the twin's own uncertainty only), beside "
                     "what the logs measured (docs/metrics.md)")}


def training_discrepancy(twin: IdentifiedTwin, trained: Sequence[LogRecord], *,
                         executor: Executor | None, workers: int, seed: int,
                         tick: Callable[[int], None] | None = None) -> dict[str, Any]:
    """identification.json's ``"discrepancy"``: each training condition of ``trained`` (the
    hardware logs the fit saw) predicted on the identified ``twin`` for as many strikes as its
    logs hold, its misfit per statistic against what they measured, and per statistic the
    discrepancy term (:mod:`rigtwin.pipeline.fit.discrepancy`)."""
    found = measured(trained)
    by_n: dict[int, list[tuple[Condition, dict[str, Any]]]] = {}
    for key, values in sorted(found.items(), key=lambda kv: (kv[0][0], kv[0][1],
                                                             kv[0][2] or 0.0)):
        if values["n"] >= 2:
            by_n.setdefault(int(values["n"]), []).append(
                (Condition(profile=key[0], eta=key[1], damping_nms_per_rad=key[2]), values))
    entries: list[dict[str, Any]] = []
    misfits: dict[str, tuple[list[float], list[float]]] = {s: ([], []) for s in STATISTICS}
    strikes = sum(n * len(group) for n, group in by_n.items())
    # as many draws as a prediction's, fewer for a long log's thousands of strikes
    draws = max(_MIN_DRAWS, min(DEFAULT_DRAWS, math.ceil(_TRAINING_STRIKES / max(strikes, 1))))
    for n, group in sorted(by_n.items()):
        pred = predict_conditions(twin, [c for c, _ in group], n_strikes=n, seed=seed,
                                  draws=draws, executor=executor, workers=workers, tick=tick,
                                  discrepancy=False)
        for ci, (cond, values) in enumerate(group):
            sel = pred.draws[pred.draws["condition"] == ci] if len(pred.draws) else pred.draws
            per_stat: dict[str, Any] = {}
            for stat, column in STATISTICS.items():
                log = stat in LOG_SCALE
                drawn = (sel[column].to_numpy(dtype=float) if len(sel)
                         else np.zeros(0))
                centre, variance, _ = predictive_moments(drawn, log)
                predicted = math.exp(centre) if log and math.isfinite(centre) else centre
                d = misfit(stat, predicted, values[stat])
                rel_var = (variance if log else
                           variance / predicted ** 2 if math.isfinite(predicted) and predicted
                           else math.nan)
                misfits[stat][0].append(d)
                misfits[stat][1].append(rel_var)
                per_stat[stat] = {"predicted": predicted, "measured": values[stat],
                                  "misfit": d if math.isfinite(d) else None,
                                  "twin_rel_std": (math.sqrt(rel_var) if math.isfinite(rel_var)
                                                   else None)}
            entries.append({"profile": cond.profile, "eta": cond.eta,
                            "damping_nms_per_rad": cond.damping_nms_per_rad, "n_strikes": n,
                            "draws": pred.n_draws, "statistics": per_stat})
    terms = {stat: {**discrepancy_term(*misfits[stat]),
                    "scale": "log" if stat in LOG_SCALE else "relative"}
             for stat in STATISTICS}
    return {"statistics": terms, "conditions": entries,
            "method": ("each training condition predicted on the identified twin for as many "
                       "strikes as its logs hold (its own uncertainty only); per statistic the "
                       "misfit d (measured/predicted - 1 for the means, ln(measured/predicted) "
                       "for the spreads) over the K conditions: bias = mean(d), which corrects "
                       "every prediction, bias_se = sqrt(var(d)/K) and rel_std = sqrt(max(0, "
                       "var(d) - mean(twin_rel_std^2))), the scatter the twin's own uncertainty "
                       "does not explain, both added to every prediction interval's variance, "
                       "with Welch-Satterthwaite degrees of freedom (docs/rig.md)")}


def attach(result: FitResult, *, held: Sequence[LogRecord] = (),
           selectors: Sequence[Selector] = (), executor: Executor | None = None,
           workers: int = 1, seed: int = 0, tick: Callable[[int], None] | None = None,
           trained: Sequence[LogRecord] = ()) -> FitResult:
    """``result`` with its predictive model (module docstring), the structural misfit on the
    ``trained`` logs' conditions (``"discrepancy"``, :func:`training_discrepancy`; the fit's own
    hardware logs among them) and, when conditions were held out, their
    ``"prediction_check"``."""
    variation = estimate_variation(result, executor=executor, workers=workers)
    predictive: dict[str, Any] = {
        "variation": variation["terms"],
        "variation_strikes": variation["strikes"],
        "variation_method": variation["method"],
        "parameter_covariance": parameter_covariance(result),
    }
    keys = {log.key for log in result.problem.logs}
    fitted = [r for r in trained if r.meta.source == "hardware" and r.meta.key in keys]
    if fitted:
        twin = replace(twin_of(result, predictive),
                       thresholds=SegmentThresholds.from_mapping(fitted[0].meta.thresholds))
        predictive["discrepancy"] = training_discrepancy(
            twin, fitted, executor=executor, workers=workers, seed=seed, tick=tick)
    if held:
        predictive["prediction_check"] = prediction_check(
            result, predictive, held, selectors, executor=executor, workers=workers, seed=seed,
            tick=tick)
    return replace(result, predictive=predictive)
