"""Whether the fitted twin explains the logs: ``identification.json["adequacy"]``.

Every candidate structure (docs/actuator.md) is a model; a plant outside all of them (a smooth or
dynamic friction law, a compliant drive, load-cell dynamics, a nonlinear contact) is fitted all
the same, and its parameters take up what the model lacks: a wrong ``kr`` with a tight interval.
The verdict judges, from evidence the fit has or gets cheaply, whether that happened:

1. **held-out errors against the nominal model's**: a fitted twin that predicts the held-out
   collisions significantly worse than the campaign's nominal parameters do (the structure
   comparison's score per collision, ``NRMSE(θr) + NRMSE(F) + |peak-force error| / 100``, the
   paired mean difference's 95 % bootstrap interval above 0) has not found the plant. Each
   signal's errors are reported beside it; they alone do not decide, since a nominal contact that
   happens to be right predicts forces as well as a fit of a few strikes does;
2. **structures the data cannot tell apart that disagree**: when candidates within noise of the
   best disagree on a requested parameter beyond their intervals
   (:func:`rigtwin.pipeline.fit.structures.disagreement`), none of them is the plant's: were one
   of them, every richer candidate would contain it and agree with it, and every poorer one
   would score worse;
3. **the requested parameters refitted on disjoint parts of the campaign**: the hyperbolic logs
   against the constant-damping ones, and the lower against the higher η (each side refitted
   from the optimum, a few iterations of the same batched fit, :data:`SUBSET_NFEV`). A model
   that is right gives the same ``kr``, ``cir``, ``cie`` on both sides; a wrong one bends them
   differently under different damping. Two sides disagree when their 95 % intervals do not
   overlap and they differ by more than :data:`SUBSET_RELEVANT`;
4. **training residuals against each log's measured noise, per signal and per phase of a
   collision** (approach, contact, rebound, rest: :mod:`rigtwin.pipeline.fit.diagnostics`), all
   reported. The strike-to-strike variation the operator cannot see (contact stiffness, impact
   speed) leaves residuals of tens of noise levels in the contact and rebound phases of a fit
   whose model is right, with means of several noise levels either way, so those phases do not
   decide. Before contact it does not act: the robot rests under its controller, and a mean θr
   residual beyond :data:`BIAS_LIMIT` encoder noise levels there is a robot at rest the twin
   does not explain (friction, compliance, the loop). After the strike, once the robot has
   settled (the rest phase), a mean θr residual beyond :data:`REST_LIMIT`, the offset the fit's
   own diagnostics note (:mod:`rigtwin.pipeline.fit.diagnostics`), that lies on the same side
   strike after strike (:data:`REST_CONFIDENCE`) is a robot the twin lets settle elsewhere than
   the rig does (measured: a compliant drive with backlash fitted as ``viscous``, +26.7 noise
   levels, t = 8.4 over 9 collisions; Model 2 fitted by its own structure, −5.7 and t = −0.9);
5. **the PyBullet confirmation against the batch**: the twin's own replays at the optimum must
   score as the batched inner loop did (:data:`CONFIRMATION_PP` percentage points of peak force,
   :data:`CONFIRMATION_REL` of NRMSE(F)).

``adequate`` is true when no evidence says otherwise; ``reasons`` says, in words, which evidence
says so and names the parameters it caught; ``affected`` lists every requested parameter when
the verdict is inadequate: a twin that lacks the plant's law biases each parameter fitted with
it, whichever one the evidence happened to catch. Each threshold is a decision
that snaps (:mod:`rigtwin.pipeline.fit.decisions`), so the verdict does not hinge on the last
bit, and one on a knife edge is listed.

When the verdict is inadequate the reported intervals are widened by the spread the evidence
shows (:func:`widen`): docs/actuator.md, "Intervals that hold when the structure is wrong".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.stats import t as student_t

from rigtwin.pipeline.fit.decisions import KnifeEdges, at_most
from rigtwin.pipeline.fit.diagnostics import OFFSET_SIGMA

__all__ = [
    "BIAS_LIMIT",
    "CONFIRMATION_PP",
    "CONFIRMATION_REL",
    "REST_CONFIDENCE",
    "REST_LIMIT",
    "SUBSET_NFEV",
    "SUBSET_RELEVANT",
    "WIDEN_RULE",
    "subset_disagreement",
    "verdict",
    "widen",
]

SUBSET_NFEV = 4
"""Solver evaluations of each subset refit, from the full fit's optimum."""
BIAS_LIMIT = 3.0
"""A mean θr residual of the approach phase beyond this many encoder noise levels is a
structured misfit of the robot at rest."""
REST_LIMIT = OFFSET_SIGMA
"""A mean θr residual of the rest phase (after the strike, the robot settled) beyond this many
encoder noise levels is a structured misfit of where the robot settles: the limit of the fit's
own diagnostic note (:data:`rigtwin.pipeline.fit.diagnostics.OFFSET_SIGMA`)."""
REST_CONFIDENCE = 0.99
"""... and only when the collisions' own mean offsets lie on one side beyond what their scatter
allows: the t statistic of their mean beyond Student's two-sided 99 % quantile (``n − 1``
degrees of freedom). The strike-to-strike variation moves where a right model's robot settles
too (Model 2 fitted by its own structure: −5.7 noise levels, t = −0.9), but not to one side."""
SUBSET_RELEVANT = 0.05
"""Subset refits that differ by less than this fraction of the value do not disagree, whatever
their intervals (a few strikes a side make the intervals narrow, and a difference below the
accuracy asked of ``kr`` is none)."""
BOOTSTRAP_RESAMPLES = 2000
CONFIRMATION_PP = 1.0
"""The PyBullet confirmation's mean |peak-force error| may differ from the batch's by this many
percentage points."""
CONFIRMATION_REL = 0.25
"""... and its NRMSE(F) by this fraction."""

_NAMES = {"kr_nm_per_rad": "kr", "cir_nms_per_rad": "cir", "cie_nms_per_rad": "cie"}


def _short(key: str) -> str:
    return _NAMES.get(key, key)


def subset_disagreement(split: str, sides: Mapping[str, Mapping[str, Mapping[str, Any]]],
                        keys: Sequence[str], edges: KnifeEdges | None = None
                        ) -> dict[str, dict[str, Any]]:
    """Per requested key, the two sides' refitted values and intervals, and whether they
    disagree (95 % intervals that do not overlap; a gap within a relative 1e-9 of the values is
    an overlap). ``sides``: per side's name, its parameter entries. A side with too few
    collisions for the cluster-robust estimate (its ``std_error_cluster`` is ``None``: its
    interval is the classical one, some ten times narrower than the strike-to-strike variation
    makes it) is not judged: Model 2 refitted on one log of three training strikes gave ``cie``
    ±0.4 % and "disagreed" with its other side."""
    (a, ea), (b, eb) = list(sides.items())
    out: dict[str, dict[str, Any]] = {}
    for key in keys:
        pa, pb = ea.get(key), eb.get(key)
        if not pa or not pb:
            continue
        row: dict[str, Any] = {a: {"value": pa["value"], "ci95": pa.get("ci95")},
                               b: {"value": pb["value"], "ci95": pb.get("ci95")}}
        classical = [side for side, e in ((a, pa), (b, pb))
                     if "std_error_cluster" in e and e["std_error_cluster"] is None]
        if classical:
            row["disagree"] = False
            row["note"] = (f"too few collisions on the {classical[0]} side for a cluster-robust "
                           "interval: its classical one ignores the correlation within a strike "
                           "and is too narrow to judge by")
        elif pa.get("ci95") and pb.get("ci95"):
            (alo, ahi), (blo, bhi) = pa["ci95"], pb["ci95"]
            gap = max(blo - ahi, alo - bhi)
            scale = max(abs(pa["value"]), abs(pb["value"]))
            apart = not at_most(gap, 0.0, what=f"{key}: {split} refits' intervals overlap",
                                scale=scale, edges=edges)
            far = not at_most(abs(pa["value"] - pb["value"]), SUBSET_RELEVANT * scale,
                              what=f"{key}: {split} refits within {SUBSET_RELEVANT:.0%}",
                              scale=scale, edges=edges)
            row["disagree"] = apart and far
        else:
            row["disagree"] = False
            row["note"] = "not identifiable on one side"
        out[key] = row
    return out


def _score(row: Mapping[str, Any]) -> float:
    return float(row["nrmse_theta_r"] + row["nrmse_force"]
                 + abs(row["peak_force_error_pct"]) / 100.0)


def _significantly_worse(before: Sequence[Mapping[str, Any]],
                         after: Sequence[Mapping[str, Any]], seed: int,
                         edges: KnifeEdges) -> dict[str, Any]:
    """The held-out score (the structure comparison's: ``NRMSE(θr) + NRMSE(F) + |peak| / 100``)
    of the fitted against the nominal twin, paired by collision: the mean difference's 95 %
    bootstrap interval, and whether it lies above 0 (significantly worse)."""
    b = {(r["log"], int(r["collision"])): _score(r) for r in before}
    a = {(r["log"], int(r["collision"])): _score(r) for r in after}
    common = sorted(set(a) & set(b))
    if not common:
        return {}
    diff = np.array([a[c] - b[c] for c in common])
    rng = np.random.default_rng(seed)
    boot = diff[rng.integers(0, len(common), size=(BOOTSTRAP_RESAMPLES, len(common)))].mean(
        axis=1)
    lo, hi = (float(q) for q in np.quantile(boot, [0.025, 0.975]))
    scale = float(np.mean([abs(b[c]) for c in common])) or 1.0
    worse = not at_most(lo, 0.0, what="held-out score of the fitted twin not significantly "
                        "above the nominal one's", scale=scale, edges=edges)
    return {"nominal": float(np.mean([b[c] for c in common])),
            "fitted": float(np.mean([a[c] for c in common])), "ci95": [lo, hi],
            "n_collisions": len(common), "worse": worse}


def verdict(*, validation: Mapping[str, Any], confirmation: Mapping[str, Any],
            diagnostics: Mapping[str, Any], subsets: Mapping[str, Mapping[str, Any]],
            keys: Sequence[str], before: Sequence[Mapping[str, Any]] | None = None,
            undecided: Mapping[str, Mapping[str, Any]] | None = None, seed: int = 0,
            edges: KnifeEdges | None = None) -> dict[str, Any]:
    """The adequacy verdict (module docstring) of a fit: ``validation`` and ``confirmation``
    as identification.json has them, the selected structure's phase ``diagnostics``,
    ``subsets`` per split its :func:`subset_disagreement` (and the sides' logs), ``keys`` the
    requested parameters, ``before`` the held-out collisions' scores with the nominal
    parameters (rows as ``validation["collisions"]``), ``undecided`` the requested parameters
    the structures within noise disagree on
    (:func:`rigtwin.pipeline.fit.structures.disagreement`)."""
    local: KnifeEdges = []
    reasons: list[str] = []
    every = [_short(k) for k in keys]
    figures: dict[str, Any] = {}

    if validation.get("n_collisions"):
        held: dict[str, Any] = {}
        for label, v, stat in (("NRMSE(θr)", validation["nrmse"]["theta_r"], "mean"),
                               ("NRMSE(F)", validation["nrmse"]["force"], "mean"),
                               ("|peak-force error| %", validation["peak_force_error_pct"],
                                "mean_abs")):
            held[label] = {"nominal": float(v["before"][stat]), "fitted": float(v["after"][stat])}
        worse = _significantly_worse(before or [], validation.get("collisions", []), seed,
                                     local)
        held["score"] = worse
        figures["held_out"] = held
        if worse.get("worse"):
            reasons.append(
                "the fitted twin predicts the held-out collisions worse than the nominal "
                f"parameters do (mean score {worse['nominal']:.4g} → {worse['fitted']:.4g}, "
                f"the 95 % interval of the difference [{worse['ci95'][0]:.3g}, "
                f"{worse['ci95'][1]:.3g}] above 0; " + "; ".join(
                    f"{k} {v['nominal']:.3g} → {v['fitted']:.3g}" for k, v in held.items()
                    if k != "score") + "), so its parameters (" + ", ".join(every)
                + ") have taken up a term the model lacks")

    if undecided:
        figures["undecided"] = {k: row["values"] for k, row in undecided.items()}
        text = "; ".join(
            _short(k) + " " + ", ".join(f"{n} {v['value']:.4g}" for n, v in row["values"].items())
            for k, row in undecided.items())
        reasons.append("structures the held-out collisions cannot tell apart disagree beyond "
                       f"their intervals ({text}): were one of them the plant's, every richer "
                       "one would contain it and agree with it, so none of them is")

    figures["subsets"] = {}
    for split, info in subsets.items():
        rows = info["parameters"]
        figures["subsets"][split] = dict(info)
        bad = [k for k, row in rows.items() if row.get("disagree")]
        if bad:
            (a, b) = info["sides"]
            text = "; ".join(
                f"{_short(k)} {rows[k][a]['value']:.4g} [{rows[k][a]['ci95'][0]:.4g}, "
                f"{rows[k][a]['ci95'][1]:.4g}] on the {a} logs against {rows[k][b]['value']:.4g} "
                f"[{rows[k][b]['ci95'][0]:.4g}, {rows[k][b]['ci95'][1]:.4g}] on the {b} ones"
                for k in bad)
            reasons.append(f"refitted on disjoint parts of the campaign ({split}), the "
                           "parameters disagree beyond their intervals and by more than "
                           f"{SUBSET_RELEVANT:.0%}: {text}")

    phases = diagnostics.get("phases", {})
    residuals: dict[str, Any] = {}
    for phase, phase_row in phases.items():
        for sig in ("theta_r", "force"):
            level = phase_row.get(sig) or {}
            if level.get("mean") is not None:
                residuals[f"{phase}/{sig}"] = {"mean": level["mean"], "rms": level["rms"],
                                               "n_samples": phase_row.get("n_samples", 0),
                                               "n_collisions": level.get("n_collisions"),
                                               "t": level.get("t")}
    figures["residuals"] = {"unit": "residual ÷ the log's noise level", "phases": residuals}
    resting = residuals.get("approach/theta_r")
    if resting and not at_most(abs(resting["mean"]), BIAS_LIMIT,
                               what=f"approach θr mean residual <= {BIAS_LIMIT:g} noise levels",
                               edges=local):
        reasons.append(
            "before contact, where the robot rests under its controller and no strike-to-strike "
            f"variation acts, the twin holds it {resting['mean']:+.1f} encoder noise levels off "
            "where the logs have it (mean θr residual of the approach phase): its robot at "
            "rest lacks a term (friction, compliance, the loop)")
    settled = residuals.get("rest/theta_r")
    if settled and settled.get("t") is not None and not at_most(
            abs(settled["mean"]), REST_LIMIT,
            what=f"rest θr mean residual <= {REST_LIMIT:g} noise levels", edges=local):
        n = int(settled["n_collisions"])
        critical = float(student_t.ppf(0.5 + REST_CONFIDENCE / 2, n - 1))
        if not at_most(abs(settled["t"]), critical, what="rest θr offset's t statistic across "
                       f"the collisions <= Student's {0.5 + REST_CONFIDENCE / 2:.1%} quantile",
                       edges=local):
            reasons.append(
                "after the strike, where the robot has settled under its controller, the twin "
                f"holds it {settled['mean']:+.1f} encoder noise levels off where the logs have "
                f"it (mean θr residual of the rest phase), on the same side in strike after "
                f"strike (t = {settled['t']:+.1f} over {n} collisions, beyond {critical:.2f}): "
                "it lacks a term that decides where the robot settles (friction, compliance, "
                "the loop)")

    fit_held = confirmation.get("held_out") or {}
    if fit_held and validation.get("n_collisions"):
        pk_twin = float(fit_held["peak_force_error_pct"]["mean_abs"])
        pk_batch = float(validation["peak_force_error_pct"]["after"]["mean_abs"])
        f_twin = float(fit_held["force"]["mean"])
        f_batch = float(validation["nrmse"]["force"]["after"]["mean"])
        figures["confirmation"] = {"peak_force_error_pct": {"pybullet": pk_twin,
                                                            "batch": pk_batch},
                                   "nrmse_force": {"pybullet": f_twin, "batch": f_batch}}
        off = []
        if not at_most(abs(pk_twin - pk_batch), CONFIRMATION_PP,
                       what="PyBullet against the batch, |peak-force error| difference",
                       edges=local):
            off.append(f"|peak-force error| {pk_batch:.2f} % (batch) against {pk_twin:.2f} % "
                       "(PyBullet)")
        if not at_most(abs(f_twin - f_batch), CONFIRMATION_REL * abs(f_batch),
                       what="PyBullet against the batch, NRMSE(F) difference", edges=local):
            off.append(f"NRMSE(F) {f_batch:.3f} (batch) against {f_twin:.3f} (PyBullet)")
        if off:
            reasons.append("the PyBullet twin does not confirm the batched fit at its optimum: "
                           + "; ".join(off))

    if edges is not None:
        edges.extend(local)
    return {"adequate": not reasons, "reasons": reasons,
            "affected": every if reasons else [], **figures,
            "knife_edges": local,
            "rule": ("inadequate when the fitted twin predicts held-out collisions significantly "
                     "worse than the nominal one, when the structures within noise of the best "
                     "disagree on a requested parameter beyond their intervals, when refits on "
                     "disjoint parts of the campaign (hyperbolic against constant logs, lower "
                     "against higher η) disagree beyond their 95 % intervals and by more than "
                     f"{SUBSET_RELEVANT:.0%}, when the robot at rest before contact is held off "
                     f"the logs by more than {BIAS_LIMIT:g} encoder noise levels (mean θr "
                     "residual of the approach phase), when the robot settled after the strike "
                     f"is held off them by more than {REST_LIMIT:g} (the rest phase's) on the "
                     "same side strike after strike (its t statistic across the collisions "
                     f"beyond Student's two-sided {REST_CONFIDENCE:.0%} quantile), or when "
                     "the PyBullet confirmation departs from the batch")}


WIDEN_RULE = ("adequate: ci95 is the hull over the candidates within noise of the best; "
              "inadequate: the hull of that, of every candidate's interval that identifies the "
              "parameter (within noise or not: the held-out comparison cannot rank models none "
              "of which is right) and of the subset refits' intervals, widened on each side by "
              "half its width")
"""identification.json's ``adequacy.interval_rule``."""


def widen(entries: Mapping[str, Mapping[str, Any]],
          structures: Mapping[str, Mapping[str, Mapping[str, Any]]],
          refits: Mapping[str, Mapping[str, Mapping[str, Any]]],
          lower: Mapping[str, float] | None = None) -> dict[str, dict[str, Any]]:
    """``entries`` (the selected structure's, ``ci95`` already across the structures within
    noise) with ``ci95`` widened as :data:`WIDEN_RULE` says, for an inadequate fit; the interval
    before is kept as ``ci95_adequate``, what it spans as ``ci95_evidence``. A parameter
    without an interval stays without one; ``lower`` (per key, its bound) keeps a widened
    interval from reaching below what the parameter can be.

    Why this rule: a fit whose model lacks the plant's law is biased, and every candidate and
    subset is biased by its own amount; their spread is the only measure of that bias the data
    give, and a handful of biased estimates spans less than their bias does, so the hull is
    widened by half its width each side."""
    out: dict[str, dict[str, Any]] = {}
    for key, entry in entries.items():
        new = dict(entry)
        ci = entry.get("ci95")
        if ci and entry.get("identifiable"):
            spans: list[tuple[str, list[float]]] = [("selected", list(ci))]
            for name, params in structures.items():
                e = params.get(key)
                if e and e.get("identifiable") and e.get("ci95"):
                    spans.append((name, list(e["ci95"])))
            for name, params in refits.items():
                e = params.get(key)
                if e and e.get("identifiable") and e.get("ci95"):
                    spans.append((name, list(e["ci95"])))
            lo = min(s[1][0] for s in spans)
            hi = max(s[1][1] for s in spans)
            half = 0.5 * (hi - lo)
            floor = (lower or {}).get(key, -np.inf)
            new.update({"ci95": [float(max(lo - half, floor)), float(hi + half)],
                        "ci95_adequate": list(ci),
                        "ci95_evidence": sorted({s[0] for s in spans})})
        out[key] = new
    return out
