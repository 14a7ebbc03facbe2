"""The sweep on the identified rig (``rigtwin sweep --identified DIR``).

``DIR`` is what ``rigtwin identify --out`` wrote. The sweep then runs on the identified
parameters (``identified.toml``'s ``[rig]``, with the campaign's test settings: trajectory,
``c0``, ``cmax``, the load cell's range) and the identified strike-to-strike variation
(``identification.json``'s ``"variation"``, each term at its value) instead of the manifest's
parameters and :class:`~rigtwin.twin.variation.StrikeVariation`'s defaults, and every design is
first judged, as without ``--identified``, on its simulated strikes
(:mod:`rigtwin.pipeline.sweep.analysis`).

Then the designs the sweep's verdicts name get **prediction intervals**: what
``--collisions`` new strikes of the design on the rig will measure (the parameters' uncertainty
from the fit's covariance, the identified variation and its uncertainty, the sampling of N
strikes), by the machinery of ``rigtwin predict``
(:func:`rigtwin.pipeline.fit.prediction.predict_conditions`: each design's hyperbolic profile
and its two constants derived per drawn twin by the Table I procedure). A design is feasible
only when, besides its simulated strikes, the upper end of the 95 % prediction interval of the
mean peak force of each of its three profiles is below the force limit (testing it means running
its constants too).

An interval costs about sixty times the sweep's own strikes of the design (``--pi-draws``, 60 drawn
twins), so not every design gets one (:func:`check_designs`). The recommendation always does: the
feasible design of smallest ``Cvr`` is checked, and where its interval fails it turns infeasible
and the next takes its place, until one passes or none is left, so the recommendation is the design
of smallest ``Cvr`` whose interval is within the limit. Then the designs the sweep cannot tell from
it (the paired bootstrap) and those on the Pareto front are checked too, by ``Cvr``, up to
:data:`PI_DESIGNS` of them (``--pi-designs``); each round re-analyses, since a design that fails
changes the sets. The other designs, with larger ``Cvr`` and on no verdict, keep the verdict of
their simulated strikes (``pi_checked`` false in ``designs.csv``; the page counts them). Which
designs are checked follows the analysis' own verdicts, which are taken off knife edges
(``rigtwin.pipeline.sweep.analysis``, point 5).

An interval's end within ``KNIFE_EDGE`` (relative) of the limit is taken as infeasible and
reported as a knife edge, as the nominal force verdict is.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rigtwin.pipeline.errors import PredictError, SweepError
from rigtwin.pipeline.fit.identified import load_twin
from rigtwin.pipeline.fit.prediction import (
    DEFAULT_DRAWS,
    STATISTICS,
    Condition,
    IdentifiedTwin,
    predict_conditions,
)
from rigtwin.pipeline.fit.variation import strike_variation
from rigtwin.pipeline.storage.manifest import Manifest
from rigtwin.pipeline.sweep.analysis import (
    KNIFE_EDGE,
    ForceLimit,
    SweepAnalysis,
    analyse,
    argmin_cvr,
)
from rigtwin.pipeline.sweep.grid import AXES, Candidate, GridSpec
from rigtwin.twin.params import RigParams
from rigtwin.twin.variation import StrikeVariation

__all__ = [
    "PI_BATCH",
    "PI_DESIGNS",
    "PREDICTED_COLUMNS",
    "TEST_CONDITIONS",
    "IdentifiedRig",
    "by_cvr",
    "check_designs",
    "design_conditions",
    "load_identified",
    "predict_designs",
    "test_condition_notes",
    "within_limit",
]

PI_DESIGNS = 24
"""The most designs checked for the indistinguishable set and the front, beyond the search for the
recommendation (module docstring): at 20 strikes about 0.8 s each on two cores."""

PI_BATCH = 4
"""Designs predicted together in one round (the work spreads over the workers)."""

TEST_CONDITIONS: tuple[str, ...] = ("amplitude", "frequency")
"""The grid's axes that set the test (the plate's motion) rather than the damper."""

PREDICTED_COLUMNS: tuple[str, ...] = (
    "pi_checked", "pi_feasible", "cvr_predicted", "cvr_pi95_low", "cvr_pi95_high",
    "peak_force_predicted", "peak_force_pi95_low", "peak_force_pi95_high",
    "design_peak_force_pi95_high",
)
"""``designs.csv``'s columns of a sweep on the identified rig, after the others: whether the
design's intervals were computed; whether the upper end of each profile's peak-force interval is
below the limit (empty where not computed); the hyperbolic profile's predicted ``Cvr`` and mean
peak force with their 95 % prediction intervals; the largest upper end over its three profiles
(the one the limit is compared with)."""

_PROFILES = ("hyperbolic", "peak_constant", "medium_constant")
_TERMS = ("contact_stiffness_rel_std", "friction_rel_std", "contact_offset_std_rad")


@dataclass(frozen=True, kw_only=True, eq=False)
class IdentifiedRig:
    """An identify folder read for a sweep: the twin the intervals draw from, the rig and the
    variation the sweep's own strikes run with."""

    folder: Path
    twin: IdentifiedTwin
    rig: RigParams
    variation: StrikeVariation
    terms: Mapping[str, Mapping[str, Any]]
    adequacy_reasons: tuple[str, ...] | None = None
    """Why identify found that the twin does not explain the logs (``identification.json``'s
    ``"adequacy"``); ``None`` where it does, or where the file does not say."""
    draws: int = DEFAULT_DRAWS

    def describe(self) -> dict[str, Any]:
        """What ``optimum.json``'s ``"prediction"`` says of the identified rig."""
        return {"identified": str(self.folder), "draws": self.draws,
                "twin_explains_the_logs": self.adequacy_reasons is None,
                "adequacy_reasons": list(self.adequacy_reasons or ())}


def load_identified(folder: Path, manifest: Manifest | None) -> IdentifiedRig:
    """Read and check ``folder`` (module docstring) for a sweep of ``manifest``'s test settings.

    Raises :class:`~rigtwin.pipeline.errors.SweepError` naming the folder or file and the
    remedy: no campaign, a folder that is missing or not an identify output, an identification
    without the variation (or with no term of it identified) or without the covariance."""
    folder = Path(folder)
    remedy = "pass --identified the folder rigtwin identify --out wrote"
    if manifest is None:
        raise SweepError(f"--identified {folder}: needs --campaign MANIFEST, the campaign whose "
                         "test settings (trajectory, c0, cmax, the load cell's range, the "
                         "nominal kr and cir of the metrics) the identified rig is swept under; "
                         "give the campaign.toml that was identified")
    if not folder.is_dir():
        raise SweepError(f"{folder}: no such folder; {remedy}")
    for name in ("identification.json", "identified.toml"):
        if not (folder / name).is_file():
            raise SweepError(f"{folder}: no {name}, so not an identify output; {remedy}")
    try:
        twin, doc = load_twin(folder, manifest.rig, manifest.thresholds)
    except PredictError as err:
        raise SweepError(str(err)) from err
    terms = doc["variation"]

    def identified_term(name: str) -> bool:
        entry = terms.get(name)
        if not isinstance(entry, Mapping) or entry.get("value") is None:
            return False
        value = entry["value"]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise SweepError(f"{folder / 'identification.json'}: \"variation\" {name} value "
                             f"{value!r} is not a number; run rigtwin identify again")
        return math.isfinite(float(value))

    if not [t for t in _TERMS if identified_term(t)]:
        raise SweepError(f"{folder / 'identification.json'}: its \"variation\" identifies no "
                         f"term ({', '.join(_TERMS)}: each null or missing), so the sweep would "
                         "run strikes without variation; identify logs with more complete "
                         "collisions (at least two per log), or sweep without --identified")
    rig = replace(twin.params, load_cell_range_n=manifest.rig.load_cell_range_n)
    adequacy = doc.get("adequacy")
    reasons = None
    if isinstance(adequacy, Mapping) and adequacy.get("adequate") is False:
        reasons = tuple(str(r) for r in adequacy.get("reasons", ())) or ("(no reason given)",)
    return IdentifiedRig(folder=folder, twin=twin, rig=rig, variation=strike_variation(terms),
                         terms=terms, adequacy_reasons=reasons)


def design_conditions(candidates: Sequence[Candidate]) -> list[Condition]:
    """Each design's three conditions for a prediction: its hyperbolic profile, then its peak
    and medium constants (derived per drawn twin), with the design's ``c0``, ``cmax`` and
    trajectory."""
    out: list[Condition] = []
    for cand in candidates:
        overrides = (("c0_nms_per_rad", cand.c0_nms_per_rad),
                     ("cmax_nms_per_rad", cand.cmax_nms_per_rad),
                     ("trajectory", {"amplitude_rad": cand.amplitude_rad,
                                     "frequency_hz": cand.frequency_hz}))
        for profile in _PROFILES:
            out.append(Condition(profile=profile, eta=cand.eta, overrides=overrides))
    return out


def within_limit(upper_n: float, limit: ForceLimit) -> bool:
    """Whether a peak-force interval's upper end keeps a design feasible: below the limit by
    more than ``KNIFE_EDGE`` of it (an end on the limit may be a saturated reading; one that
    could not be computed counts as on it)."""
    return bool(math.isfinite(upper_n) and upper_n < limit.limit_n * (1.0 - KNIFE_EDGE))


def predict_designs(
    identified: IdentifiedRig,
    candidates: Sequence[Candidate],
    *,
    strikes: int,
    seed: int,
    limit: ForceLimit,
    executor: Executor | None = None,
    workers: int = 1,
    tick: Callable[[int], None] | None = None,
) -> pd.DataFrame:
    """The prediction intervals of ``candidates``: one row per design and profile with
    ``candidate``, ``profile`` and :data:`PREDICTED_COLUMNS` (the design-level ones repeated on
    each of its rows)."""
    if not candidates:
        frame = pd.DataFrame({"candidate": pd.Series(dtype="int64"),
                              "profile": pd.Series(dtype=object),
                              **{c: pd.Series(dtype=float) for c in PREDICTED_COLUMNS}})
        return frame.astype({"pi_checked": bool, "pi_feasible": bool})
    conditions = design_conditions(candidates)
    prediction = predict_conditions(identified.twin, conditions, n_strikes=strikes,
                                    draws=identified.draws, seed=seed, executor=executor,
                                    workers=workers, tick=tick, derive_constants=True)
    table = prediction.rows.reset_index(drop=True)
    n_stats = len(STATISTICS)
    rows: list[dict[str, Any]] = []
    for i, _cond in enumerate(conditions):
        cand = candidates[i // len(_PROFILES)]
        block = table.iloc[i * n_stats:(i + 1) * n_stats].set_index("statistic")
        rows.append({
            "candidate": cand.index, "profile": _PROFILES[i % len(_PROFILES)],
            "cvr_predicted": float(block.loc["cvr", "predicted"]),
            "cvr_pi95_low": float(block.loc["cvr", "pi95_low"]),
            "cvr_pi95_high": float(block.loc["cvr", "pi95_high"]),
            "peak_force_predicted": float(block.loc["peak_force_mean_n", "predicted"]),
            "peak_force_pi95_low": float(block.loc["peak_force_mean_n", "pi95_low"]),
            "peak_force_pi95_high": float(block.loc["peak_force_mean_n", "pi95_high"]),
        })
    frame = pd.DataFrame(rows)
    upper = frame.groupby("candidate")["peak_force_pi95_high"].agg(
        lambda s: float(s.max()) if s.notna().all() else math.nan)
    frame["design_peak_force_pi95_high"] = frame["candidate"].map(upper).astype(float)
    frame["pi_feasible"] = [within_limit(u, limit)
                            for u in frame["design_peak_force_pi95_high"].to_numpy(float)]
    frame["pi_checked"] = True
    return frame[["candidate", "profile", *PREDICTED_COLUMNS]]


def by_cvr(designs: pd.DataFrame) -> list[int]:
    """The candidates of ``designs`` (hyperbolic rows with a finite ``Cvr``) by ``Cvr`` as
    :func:`~rigtwin.pipeline.sweep.analysis.argmin_cvr` picks: smallest first, values within
    ``KNIFE_EDGE`` of each other by candidate index."""
    rows = designs[np.isfinite(designs["cvr"].to_numpy(float))]
    out: list[int] = []
    while len(rows):
        best = int(argmin_cvr(rows)["candidate"])
        out.append(best)
        rows = rows[rows["candidate"] != best]
    return out


def _next_optima(analysis: SweepAnalysis, checked: set[int]) -> list[int]:
    """The optimum and the feasible designs that take its place should it fail, by ``Cvr``:
    :data:`PI_BATCH` not yet checked."""
    d = analysis.designs
    return [c for c in by_cvr(d[d["feasible"]]) if c not in checked][:PI_BATCH]


def _verdict_designs(analysis: SweepAnalysis) -> list[int]:
    """The feasible designs the verdicts name besides the optimum: those indistinguishable from
    it by ``Cvr``, then those on the front by ``Cvr``."""
    d = analysis.designs[analysis.designs["feasible"]]
    return [*by_cvr(d[d["indistinguishable"]]),
            *by_cvr(d[d["on_front"] & ~d["indistinguishable"]])]


def check_designs(
    results: pd.DataFrame,
    spec: GridSpec,
    identified: IdentifiedRig,
    *,
    strikes: int,
    seed: int,
    limit: ForceLimit,
    n_boot: int,
    budget: int = PI_DESIGNS,
    executor: Executor | None = None,
    workers: int = 1,
    tick: Callable[[int], None] | None = None,
) -> SweepAnalysis:
    """The sweep's analysis with the prediction intervals of the designs its verdicts name
    (module docstring): the optimum (with the designs next to it by ``Cvr``, :data:`PI_BATCH`
    a round) until one passes, then up to ``budget`` designs indistinguishable from it or on the
    front, re-analysing after each round with the designs that failed on their interval
    infeasible."""
    if budget < 0:
        raise SweepError(f"--pi-designs {budget}: need at least 0")
    by_index = {c.index: c for c in spec.candidates()}
    frames: list[pd.DataFrame] = []
    checked: set[int] = set()
    extra = 0
    analysis = analyse(results, limit=limit, n_boot=n_boot, seed=seed)
    while True:
        best = analysis.optimum
        if best is not None and int(best["candidate"]) not in checked:
            todo = _next_optima(analysis, checked)  # the recommendation: not charged to budget
        else:
            room = min(PI_BATCH, budget - extra)
            todo = [c for c in _verdict_designs(analysis) if c not in checked][:max(room, 0)]
            extra += len(todo)
        if not todo:
            break
        frames.append(predict_designs(identified, [by_index[c] for c in todo],
                                      strikes=strikes, seed=seed, limit=limit,
                                      executor=executor, workers=workers, tick=tick))
        checked.update(todo)
        analysis = analyse(results, limit=limit, n_boot=n_boot, seed=seed,
                           predicted=pd.concat(frames, ignore_index=True))
    if not frames:  # no design is feasible on its simulated strikes: nothing to predict
        empty = predict_designs(identified, [], strikes=strikes, seed=seed, limit=limit)
        analysis = analyse(results, limit=limit, n_boot=n_boot, seed=seed, predicted=empty)
    if analysis.predicted is not None:
        analysis.predicted.attrs.update(budget=budget, **identified.describe())
    return analysis


def _campaign_value(base: RigParams, name: str) -> float:
    traj = base.trajectory
    return float(traj.amplitude_rad if name == "amplitude" else traj.frequency_hz)


def test_condition_notes(analysis: SweepAnalysis, spec: GridSpec, base: RigParams) -> list[str]:
    """Sentences saying where the recommendation, and the feasibility of the designs, rest on a
    test condition (:data:`TEST_CONDITIONS`: the plate's amplitude or frequency) rather than on
    damping: where it differs from the campaign's (``base``), and what the same damping gives at
    the campaign's condition."""
    axes = {a.name: a for a in AXES}
    designs = analysis.designs

    def differs(row: Mapping[str, Any], name: str) -> bool:
        value, own = float(row[axes[name].column]), _campaign_value(base, name)
        return not math.isclose(value, own, rel_tol=1e-9, abs_tol=1e-12)

    def campaign_mask() -> np.ndarray:
        mask = np.ones(len(designs), dtype=bool)
        for name in TEST_CONDITIONS:
            own = _campaign_value(base, name)
            mask &= np.isclose(designs[axes[name].column].to_numpy(float), own, rtol=1e-9,
                               atol=1e-12)
        return mask

    def describe(name: str, value: float) -> str:
        what = "amplitude A" if name == "amplitude" else "frequency f"
        unit = "rad" if name == "amplitude" else "Hz"
        return (f"the plate's {what} = {value:.4g} {unit} (the campaign's: "
                f"{_campaign_value(base, name):.4g} {unit})")

    out: list[str] = []
    varied = [a.name for a in spec.axes if a.name in TEST_CONDITIONS
              and (a.swept or any(differs({a.column: v}, a.name) for v in a.values))]
    if not varied:
        return out
    best = analysis.optimum
    at_campaign = campaign_mask()
    feasible_there = int((at_campaign & (designs["status"] == "feasible").to_numpy()).sum())
    if best is not None:
        moved = [n for n in TEST_CONDITIONS if differs(best, n)]
        if moved:
            said = "; ".join(describe(n, float(best[axes[n].column])) for n in moved)
            same = designs[at_campaign]
            for name in ("eta", "c0", "cmax"):
                col = axes[name].column
                same = same[np.isclose(same[col].to_numpy(float), float(best[col]), rtol=1e-9,
                                       atol=1e-12)]
            if same.empty:
                there = "the grid does not hold the same damping at the campaign's condition"
            else:
                row = same.iloc[0]
                there = (f"the same damping at the campaign's condition is design "
                         f"{int(row['candidate'])}: {row['status']}"
                         + (f", Cvr {float(row['cvr']):.4g}" if math.isfinite(float(row['cvr']))
                            else ""))
            out.append(f"The recommendation relies on a test condition, not on damping: "
                       f"{said}. That is how the rig is driven, not a property of the damper; "
                       f"{there}.")
        else:
            out.append("The recommendation runs at the campaign's test condition (amplitude "
                       "and frequency): its Cvr and feasibility rest on damping.")
    changed = " or ".join(varied)
    if not at_campaign.any():
        own = ", ".join(f"{'amplitude A' if n == 'amplitude' else 'frequency f'} = "
                        f"{_campaign_value(base, n):.4g} {'rad' if n == 'amplitude' else 'Hz'}"
                        for n in TEST_CONDITIONS)
        out.append(f"The grid holds no design at the campaign's test condition ({own}): every "
                   f"design's Cvr and feasibility rest on the changed {changed} as much as on "
                   "its damping.")
    elif feasible_there == 0 and analysis.n_feasible:
        out.append(f"No design is feasible at the campaign's test condition: all "
                   f"{analysis.n_feasible} feasible designs rely on a changed {changed} rather "
                   "than on damping.")
    elif analysis.n_feasible and analysis.n_feasible > feasible_there:
        out.append(f"{analysis.n_feasible - feasible_there} of the {analysis.n_feasible} "
                   f"feasible designs run at a test condition other than the campaign's "
                   f"({changed} changed); {feasible_there} are feasible at the campaign's own.")
    return out
