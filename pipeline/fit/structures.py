"""``rigtwin identify --structure``: fit candidate actuator structures and choose one.

The candidates (docs/actuator.md), from the simplest:

- ``viscous``: Model 2 as the paper has it, the robot's viscous ``cir`` only;
- ``coulomb``: + the Coulomb friction of the robot's gearhead ``robot_coulomb_nm`` and of the
  plate's drive ``environment_coulomb_nm`` (an environment-side parameter, beside ``cie``);
- ``smooth``: + the gearhead's smooth law, Coulomb through ``tanh(ω/w)`` with the width
  ``robot_friction_width_rad_s`` fitted, and the plate drive's Coulomb friction;
- ``dahl``: + the gearhead's dynamic (pre-sliding) law, Dahl's model with its bristle
  stiffness ``robot_bristle_stiffness_nm_per_rad`` fitted, and the plate drive's Coulomb;
- ``stribeck``: + Coulomb and the Stribeck hump (``robot_stribeck_nm`` ≥ ``Fc``, fitted as the
  excess ``Fs − Fc``, and ``robot_stribeck_velocity_rad_s``), and the plate drive's Coulomb;
- ``loop``: the robot's sampled EPOS loop, its integer delay ``controller_delay_periods`` and
  velocity averaging ``velocity_average_samples`` searched on a grid (delay 0–3 periods, 1–8
  samples) at the campaign's ``controller_period_s`` (1 ms when the campaign gives none);
- ``smooth_loop``: ``smooth`` and the loop;
- ``full``: ``stribeck`` and the loop.

``auto`` fits the candidates marked :attr:`Structure.auto` (viscous, coulomb, stribeck, loop,
full), ``all`` every one.

Each is fitted (:func:`rigtwin.pipeline.fit.identify.fit`, the batched inner loop). A loop's
integers are chosen first, on a profile of the grid (:func:`grid_search`): from the fit of the
structure without the loop, every grid point's robot-side parameters take a few Gauss–Newton
steps, all grid points in one numpy batch per step, on the first training collisions of each
log; the point of lowest training cost wins and the continuous parameters are refitted there.
(Scored at the loop-free fit's parameters, the grid chose wrong integers: those parameters had
already made up for the missing loop — a delay acts much like less damping.)

The comparison, on the held-out collisions: per collision the score
``NRMSE(θr) + NRMSE(F) + |peak-force error| / 100``, and on the training residuals (normalised by
each log's noise level, ``n`` of them, ``RSS = 2·cost``) ``AIC = n·ln(RSS/n) + 2k`` and
``BIC = n·ln(RSS/n) + k·ln n``, ``k`` the fitted parameters (a loop's two integers count).

Selection ("within noise of the best"): the structure with the lowest mean held-out score is the
best; for every other one the paired difference of scores over the held-out collisions is
bootstrapped (2000 resamples of the collisions, seeded); a structure is within noise when the
2.5 % quantile of its mean difference is ≤ 0 (the data cannot say it is worse). The simplest
(fewest parameters) within noise is selected. With no held-out collision the simplest candidate
is (BIC, on the training residuals alone, prefers friction terms that fit noise).

Intervals across the structures (:func:`across_structures`): a within-structure interval is
conditional on the selected structure being right; when it lacks a term the plant has (the
shipped campaign's ``coulomb`` has no EPOS loop) its parameters take up the missing term and the
interval misses the truth however narrow the noise. The selected structure's reported ``ci95``
is therefore the hull of the within-structure 95 % intervals of every candidate within noise of
the best that fits the parameter (and identifies it); the conditional one stays as
``ci95_within_structure``. A candidate within noise that fits the parameter but finds its
interval too wide to identify it (a richer one, whose loop or Stribeck terms trade off against
the Coulomb level) leaves the parameter not identifiable: the held-out collisions cannot say
whether those terms are there, and with them the parameter is not determined. This follows the
selection rule: the held-out collisions cannot tell
those candidates apart, so the parameter is known only as well as they agree. Model-averaged
"unconditional" standard errors (Burnham & Anderson 2002, §4.3, Akaike weights) were not taken:
with some 10⁵ residuals the candidates' AIC differ by hundreds or more, so the weights are 0 or 1
on the lowest AIC — a richer structure than the held-out rule selected (the training residuals
favour richer ones) — and the average is that one structure's interval again, centred off the
reported value.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rigtwin.pipeline.errors import IdentifyError
from rigtwin.pipeline.fit.batch import batch_outputs
from rigtwin.pipeline.fit.decisions import KnifeEdges, at_most, lowest
from rigtwin.pipeline.fit.evaluator import Evaluator
from rigtwin.pipeline.fit.intervals import too_wide
from rigtwin.pipeline.fit.parameters import PARAMETERS, ParamSpec, Side
from rigtwin.pipeline.fit.problem import Problem, initial_values
from rigtwin.pipeline.fit.result import FitResult
from rigtwin.pipeline.fit.shards import Item, Values, shard_of

__all__ = [
    "AVERAGE_GRID",
    "DELAY_GRID",
    "INTERVAL_RULE",
    "STRUCTURES",
    "UNDECIDED_RULE",
    "Structure",
    "across_structures",
    "compare",
    "compare_scores",
    "criterion",
    "disagreement",
    "grid_search",
    "loop_problem",
    "parse_structures",
    "select",
    "structure_entry",
    "with_load_cell_delay",
]

DELAY_GRID = (0, 1, 2, 3)
"""``controller_delay_periods`` searched by the loop structures [loop periods]."""
AVERAGE_GRID = (1, 2, 3, 4, 5, 6, 7, 8)
"""``velocity_average_samples`` searched by the loop structures [samples]."""
DEFAULT_PERIOD_S = 1e-3
"""The EPOS loop period when the campaign gives none [s] (a 1 kHz loop)."""
BOOTSTRAP_RESAMPLES = 2000


@dataclass(frozen=True, kw_only=True)
class Structure:
    """A candidate: the friction parameters it adds to ``--params`` and whether it has the loop."""

    name: str
    friction: tuple[str, ...]
    loop: bool
    description: str
    auto: bool = True
    """Whether ``--structure auto`` fits it (every candidate is fitted by ``all`` or by name)."""

    @property
    def specs(self) -> tuple[ParamSpec, ...]:
        return tuple(PARAMETERS[s] for s in self.friction)

    @property
    def n_extra(self) -> int:
        """The parameters it adds (a loop's two integers count)."""
        return len(self.friction) + (2 if self.loop else 0)


STRUCTURES: Mapping[str, Structure] = {
    "viscous": Structure(name="viscous", friction=(), loop=False,
                         description="viscous cir only (the paper's Model 2)"),
    "coulomb": Structure(name="coulomb", friction=("fc", "fce"), loop=False,
                         description="+ Coulomb friction of the gearhead and the plate's drive"),
    "smooth": Structure(name="smooth", friction=("fc", "fw", "fce"), loop=False,
                        description="+ smooth (tanh) gearhead Coulomb friction of fitted width, "
                                    "the plate drive's Coulomb friction", auto=False),
    "dahl": Structure(name="dahl", friction=("fc", "s0", "fce"), loop=False,
                      description="+ dynamic (Dahl, pre-sliding) gearhead friction, the plate "
                                  "drive's Coulomb friction", auto=False),
    "stribeck": Structure(name="stribeck", friction=("fc", "fs", "vs", "fce"), loop=False,
                          description="+ Coulomb and Stribeck friction"),
    "loop": Structure(name="loop", friction=(), loop=True,
                      description="+ EPOS loop delay and velocity averaging"),
    "smooth_loop": Structure(name="smooth_loop", friction=("fc", "fw", "fce"), loop=True,
                             description="smooth friction and the EPOS loop", auto=False),
    "full": Structure(name="full", friction=("fc", "fs", "vs", "fce"), loop=True,
                      description="Coulomb–Stribeck friction and the EPOS loop"),
}
"""Every ``--structure`` candidate, simplest first."""


def parse_structures(text: str) -> tuple[Structure, ...]:
    """``--structure``: ``auto`` (the candidates marked :attr:`Structure.auto`), ``all`` (every
    candidate) or ``NAME[,NAME...]``, in the order of :data:`STRUCTURES`."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise IdentifyError("--structure: no structure given; use auto, all or a "
                            f"comma-separated list of {', '.join(STRUCTURES)}")
    if names == ["auto"]:
        return tuple(s for s in STRUCTURES.values() if s.auto)
    if names == ["all"]:
        return tuple(STRUCTURES.values())
    unknown = [n for n in names if n not in STRUCTURES]
    if unknown:
        raise IdentifyError(f"--structure: unknown structure {', '.join(map(repr, unknown))}; "
                            f"use auto, all or a comma-separated list of "
                            f"{', '.join(STRUCTURES)}")
    return tuple(s for s in STRUCTURES.values() if s.name in names)


def with_load_cell_delay(problem: Problem) -> Problem:
    """``problem`` fitting one load-cell delay for every log (a nuisance parameter, from the
    median of the alignment's estimates) instead of holding each log's estimate.

    The alignment estimates a log's delay from Model 2's robot equation with a continuous
    controller (:func:`rigtwin.pipeline.analysis.align.load_cell_delay`); on a plant with the
    EPOS loop that estimate takes up the loop's lag (about a millisecond and a half for two
    periods' delay), and a loop structure held at it finds no delay in the controller."""
    spec = PARAMETERS["delay"]
    if spec in problem.fitted:
        return problem
    return replace(problem, nuisance=(*problem.nuisance, spec),
                   initial={**problem.initial, **initial_values(problem.logs, (spec,))})


def loop_problem(problem: Problem, delay_periods: int, average_samples: int) -> Problem:
    """``problem`` with every log's robot on the sampled EPOS loop (its period the campaign's,
    or :data:`DEFAULT_PERIOD_S`), the given delay and averaging."""
    logs = []
    for log in problem.logs:
        period = log.params.controller_period_s or DEFAULT_PERIOD_S
        logs.append(replace(log, params=log.params.with_overrides(
            controller_period_s=period, controller_delay_periods=delay_periods,
            velocity_average_samples=average_samples)))
    return replace(problem, logs=tuple(logs))


GRID_ITERATIONS = 2
"""Gauss–Newton steps of the robot-side parameters at every loop grid point."""
GRID_COLLISIONS = 4
"""Training collisions per log the grid is scored on."""
GRID_STEP = 0.25
"""The largest Gauss–Newton step of the grid, relative to each parameter (scaled: its initial
value, or its scale when that is 0): a step beyond it is cut back to it."""


def grid_problem(problem: Problem, per_log: int) -> Problem:
    """``problem`` with each log's first ``per_log`` training collisions only (the grid's)."""
    logs = []
    for log in problem.logs:
        keep = tuple(w for w, tr in zip(log.windows, log.train, strict=True) if tr)[:per_log]
        logs.append(replace(log, windows=keep, train=(True,) * len(keep)))
    return replace(problem, logs=tuple(logs))


def grid_search(problem: Problem, values: Mapping[str, float], *,
                iterations: int = GRID_ITERATIONS, per_log: int = GRID_COLLISIONS,
                held: Collection[str] | None = None
                ) -> tuple[dict[tuple[int, int], float], dict[tuple[int, int], dict[str, float]]]:
    """Every loop grid point's training cost ``½·Σr²`` with the robot-side parameters refitted
    there (profiled), and those parameters.

    From ``values`` (the fit of the structure without the loop), ``iterations`` Gauss–Newton
    steps of the fitted robot-side parameters at every grid point at once: each step's
    residuals and forward-difference Jacobians of every grid point are ONE numpy batch of every
    window (:func:`rigtwin.pipeline.fit.batch.batch_outputs`); the plate's side does not
    depend on the loop. The cost is the one at the last step's parameters. ``held``: keys kept at
    their value in ``values`` (what the loop-free fit could not identify). Scoring the grid at
    ``values`` instead would score it with parameters that made up for the missing loop.
    """
    grid = [(d, n) for d in DELAY_GRID for n in AVERAGE_GRID]
    plate: OrderedDict[tuple[Any, ...], Any] = OrderedDict()
    sub = grid_problem(problem, per_log)
    evs = {g: Evaluator(problem=loop_problem(sub, *g), executor=None, plate=plate)
           for g in grid}
    robot = [i for i, s in enumerate(problem.fitted) if s.side == Side.ROBOT
             and (held is None or s.key not in held)]
    lo, hi = evs[grid[0]].bounds()
    xs = {g: np.clip(evs[g].x_of(values), lo, hi) for g in grid}
    costs: dict[tuple[int, int], float] = {}
    for step in range(iterations + 1):
        last = step == iterations
        vectors: dict[tuple[int, int], list[tuple[float, dict[str, float]]]] = {}
        for g in grid:
            ev, x = evs[g], xs[g]
            vectors[g] = [(0.0, ev.values(x))]
            if not last:
                for i in robot:
                    h = 1e-3 * max(abs(x[i]), 1.0)
                    h = -h if x[i] + h > hi[i] else h
                    xp = x.copy()
                    xp[i] += h
                    vectors[g].append((h, ev.values(xp)))
        _prefetch_all({g: (evs[g], [v for _, v in vectors[g]]) for g in grid})
        for g in grid:
            ev, x = evs[g], xs[g]
            r0 = ev.residuals(vectors[g][0][1])
            costs[g] = 0.5 * float(r0 @ r0)
            if last:
                continue
            J = np.column_stack([(ev.residuals(v) - r0) / h for h, v in vectors[g][1:]])
            delta = np.linalg.lstsq(J, -r0, rcond=None)[0]
            # a trust region: at most GRID_STEP of each (scaled) parameter per step
            delta = np.clip(delta, -GRID_STEP * np.maximum(np.abs(x[robot]), 1.0),
                            GRID_STEP * np.maximum(np.abs(x[robot]), 1.0))
            x_new = x.copy()
            x_new[robot] = np.clip(x[robot] + delta, lo[robot], hi[robot])
            xs[g] = x_new
            ev.cache.clear()  # the next step's vectors are new ones
    return costs, {g: evs[g].values(xs[g]) for g in grid}


def _prefetch_all(jobs: Mapping[Any, tuple[Evaluator, Sequence[Mapping[str, float]]]]) -> None:
    """Fill the caches of several evaluators of one problem's loop variants with ONE numpy batch
    of every window of every log, for every parameter vector of every evaluator."""
    batch: list[Item] = []
    owners: list[tuple[Evaluator, tuple[int, Values]]] = []
    seen: set[tuple[int, tuple[int, Values]]] = set()
    for k, (ev, all_vals) in enumerate(jobs.values()):
        for vals in all_vals:
            rv = ev._robot_values(vals)
            for log in ev.problem.logs:
                key = (log.index, rv)
                if key in ev.cache or (k, key) in seen:
                    continue
                seen.add((k, key))
                batch.append((shard_of(log), rv))
                owners.append((ev, key))
    if not batch:
        return
    for (ev, key), out in zip(owners, batch_outputs(batch), strict=True):
        ev.cache[key] = out
        ev.batch_runs += 1


def held_out_scores(result: FitResult) -> dict[tuple[str, int], float]:
    """Per held-out collision ``(log, collision)``: ``NRMSE(θr) + NRMSE(F) + |peak| / 100``."""
    rows = result.validation.get("collisions", [])
    return {(row["log"], int(row["collision"])): float(
        row["nrmse_theta_r"] + row["nrmse_force"] + abs(row["peak_force_error_pct"]) / 100.0)
        for row in rows}


def criterion(result: FitResult, n_extra_integers: int) -> dict[str, float]:
    """AIC and BIC of the training residuals (module docstring)."""
    n = max(result.n_residuals, 1)
    k = sum(1 for e in result.entries().values() if e["identifiable"]) + n_extra_integers
    rss = max(2.0 * result.cost, 1e-300)
    base = n * math.log(rss / n)
    return {"aic": base + 2.0 * k, "bic": base + k * math.log(n), "k": float(k),
            "n_residuals": float(n)}


def compare(results: Mapping[str, FitResult], *, seed: int = 0) -> dict[str, Any]:
    """The held-out comparison and the selection (module docstring)."""
    return compare_scores({name: held_out_scores(r) for name, r in results.items()},
                          costs={name: r.cost for name, r in results.items()}, seed=seed)


def compare_scores(scores: Mapping[str, Mapping[tuple[str, int], float]], *,
                   costs: Mapping[str, float] | None = None, seed: int = 0) -> dict[str, Any]:
    """:func:`compare` of per-candidate held-out scores (``{(log, collision): score}``), the
    candidates in the order of :data:`STRUCTURES` (simplest first: ties go to the first).

    Decisions at a threshold snap (:mod:`rigtwin.pipeline.fit.decisions`): the best is the
    lowest mean score, means within a relative 1e-9 of it tying to the simplest; a candidate is
    within noise when the 2.5 % quantile of its bootstrapped mean difference is ≤ 0, a quantile
    within 1e-9 of the mean score above 0 counting as 0. Decisions closer than 1e-6 to their
    threshold are listed in ``"knife_edges"``."""
    names = list(scores)
    common = sorted(set.intersection(*(set(s) for s in scores.values()))) if names else []
    means = {name: float(np.mean([scores[name][c] for c in common])) if common else math.nan
             for name in names}
    edges: KnifeEdges = []
    rule = ("per held-out collision the score NRMSE(θr) + NRMSE(F) + |peak-force error|/100; "
            "the best is the lowest mean; another is within noise of it when the 2.5 % "
            f"quantile of the paired mean difference over {BOOTSTRAP_RESAMPLES} bootstrap "
            "resamples of the held-out collisions is <= 0; the simplest within noise is "
            "selected, unless the candidates within noise disagree on a requested parameter "
            "beyond their intervals: then the best is selected")
    within: dict[str, dict[str, float | bool]] = {}
    if common:
        scale = max(float(np.mean([abs(m) for m in means.values()])), 1e-300)
        best = lowest(names, lambda n: means[n], what="the best mean held-out score",
                      scale=scale, edges=edges)
        rng = np.random.default_rng(seed)
        idx = rng.integers(0, len(common), size=(BOOTSTRAP_RESAMPLES, len(common)))
        ref = np.array([scores[best][c] for c in common])
        for name in names:
            diff = np.array([scores[name][c] for c in common]) - ref
            boot = diff[idx].mean(axis=1)
            lo, hi = np.quantile(boot, [0.025, 0.975])
            inside = name == best or at_most(
                float(lo), 0.0, what=f"{name} within noise of {best} (2.5 % quantile of the "
                "mean score difference <= 0)", scale=scale, edges=edges)
            within[name] = {"mean_difference": float(diff.mean()), "ci95_low": float(lo),
                            "ci95_high": float(hi), "within_noise": bool(inside)}
        candidates = [n for n in names if within[n]["within_noise"]]
    else:
        costs = costs or {}
        best = lowest(names, lambda n: costs.get(n, math.nan), what="the lowest training cost",
                      edges=edges)
        rule = ("no held-out collisions (--holdout 0): nothing to validate a richer structure "
                "on, so the simplest candidate is selected")
        candidates = names
    return {"best": best, "mean_score": means, "versus_best": within, "rule": rule,
            "candidates": candidates, "n_held_out": len(common), "knife_edges": edges}


def select(structures: Sequence[Structure], comparison: Mapping[str, Any],
           bic: Mapping[str, float], edges: KnifeEdges | None = None) -> str:
    """The simplest candidate within noise of the best (ties: the lower BIC, BICs within a
    relative 1e-9 tying to the first)."""
    allowed = [s for s in structures if s.name in comparison["candidates"]]
    if comparison["n_held_out"] == 0:
        return min(allowed, key=lambda s: s.n_extra).name
    fewest = min(s.n_extra for s in allowed)
    return lowest([s for s in allowed if s.n_extra == fewest], lambda s: bic[s.name],
                  what="the lower BIC among the simplest within noise", name=lambda s: s.name,
                  edges=edges).name


UNDECIDED_RULE = ("when candidates within noise of the best disagree on a requested parameter "
                  "(their within-structure 95 % intervals do not overlap), the held-out "
                  "collisions cannot choose between them: the best-scoring candidate is "
                  "selected (its value is reported) and the interval is the hull over them")
"""identification.json's ``selection.undecided_rule`` (module docstring)."""


def disagreement(parameters: Mapping[str, Mapping[str, Mapping[str, Any]]],
                 within: Sequence[str], keys: Sequence[str],
                 edges: KnifeEdges | None = None) -> dict[str, dict[str, Any]]:
    """The requested ``keys`` on which candidates in ``within`` (that identify them) disagree:
    two of them whose within-structure 95 % intervals do not overlap (a gap within a relative
    1e-9 of the values counting as overlap). Per key: each such candidate's value and interval,
    and the pairs that disagree."""
    out: dict[str, dict[str, Any]] = {}
    for key in keys:
        have = [n for n in within if parameters.get(n, {}).get(key, {}).get("identifiable")
                and parameters[n][key].get("ci95")]
        pairs = []
        for i, a in enumerate(have):
            for b in have[i + 1:]:
                (alo, ahi), (blo, bhi) = parameters[a][key]["ci95"], parameters[b][key]["ci95"]
                gap = max(blo - ahi, alo - bhi)
                scale = max(abs(parameters[a][key]["value"]), abs(parameters[b][key]["value"]))
                if not at_most(gap, 0.0, what=f"{key}: intervals of {a} and {b} overlap",
                               scale=scale, edges=edges):
                    pairs.append([a, b])
        if pairs:
            out[key] = {"pairs": pairs, "values": {
                n: {"value": parameters[n][key]["value"], "ci95": parameters[n][key]["ci95"]}
                for n in have}}
    return out


INTERVAL_RULE = ("ci95: the hull of the within-structure 95 % intervals of every candidate within "
                 "noise of the best that identifies the parameter (the held-out collisions cannot "
                 "tell them apart); ci95_within_structure: the selected structure's own")
"""identification.json's ``selection.interval_rule`` (module docstring)."""


def across_structures(selected: str, parameters: Mapping[str, Mapping[str, Mapping[str, Any]]],
                      within: Collection[str], specs: Mapping[str, ParamSpec] | None = None,
                      *, edges: KnifeEdges | None = None) -> dict[str, dict[str, Any]]:
    """The ``selected`` structure's parameter entries with ``ci95`` across the structures.

    ``parameters``: per candidate, its entries (``value``, ``ci95``, ``identifiable``);
    ``within``: the candidates within noise of the best. Each identifiable parameter's ``ci95``
    becomes the hull of its own interval and those of the other candidates in ``within`` that
    identify it (``ci95_within_structure`` keeps its own, ``ci95_structures`` names the
    candidates the hull is over); a candidate without the parameter, or that cannot identify
    it (its value is then the nominal one held, not an estimate), does not widen it. A
    parameter the selected structure cannot identify keeps ``ci95`` ``None``. With ``specs``
    (the fitted parameters by key), the identifiability rule applies to the widened interval
    too: one reaching further from the value than the rule allows
    (:func:`rigtwin.pipeline.fit.intervals.too_wide`) leaves the parameter not identifiable,
    its ``ci95`` ``None`` and the reason naming the structures that disagree; so does another
    candidate in ``within`` that fits the parameter but measured a within-structure interval
    too wide to identify it (it has a standard error; a column the residuals do not depend on
    has none): the data cannot tell it from the selected one, and it leaves the parameter
    undetermined."""
    out: dict[str, dict[str, Any]] = {}
    for key, entry in parameters[selected].items():
        own = entry["ci95"]
        new = {**entry, "ci95_within_structure": list(own) if own else None}
        if own and entry["identifiable"]:
            names = [selected] + [n for n in parameters if n != selected and n in within
                                  and parameters[n].get(key, {}).get("identifiable")
                                  and parameters[n][key]["ci95"]]
            cis = [parameters[n][key]["ci95"] for n in names]
            new["ci95"] = [float(min(c[0] for c in cis)), float(max(c[1] for c in cis))]
            new["ci95_structures"] = names
            spec = (specs or {}).get(key)
            value = float(entry["value"])
            wide = spec and too_wide(spec, value, max(value - new["ci95"][0],
                                                      new["ci95"][1] - value), edges=edges)
            # a candidate within noise that fits the parameter and measured an interval too
            # wide to identify it says the structures the data cannot tell apart leave it
            # undetermined (its value is held, its width is a measurement)
            vague = [n for n in parameters if n != selected and n in within
                     and _too_wide_to_identify(parameters[n].get(key))]
            if wide:
                new.update({"ci95": None, "identifiable": False, "reason": (
                    f"95 % interval across the structures within noise of the best "
                    f"({', '.join(names)}) {wide}")})
            elif spec and vague:
                new.update({"ci95": None, "identifiable": False, "reason": (
                    f"within noise of the best, {', '.join(vague)} cannot identify it: "
                    + "; ".join(f"{n}: {parameters[n][key]['reason']}" for n in vague))})
        out[key] = new
    return out


def _too_wide_to_identify(entry: Mapping[str, Any] | None) -> bool:
    """Whether a candidate's entry is not identifiable for its interval's width: it has a
    standard error (a column the residuals do not depend on, or a rank-deficient one, has
    none)."""
    return (entry is not None and not entry["identifiable"]
            and entry.get("std_error") is not None)


def structure_entry(st: Structure, result: FitResult, crit: Mapping[str, float],
                    grid: Mapping[str, Any] | None, versus_best: Mapping[str, Any] | None,
                    mean_score: float) -> dict[str, Any]:
    """identification.json's ``"structures"`` entry of one candidate."""
    v = result.validation
    held: dict[str, Any] = {}
    if v.get("n_collisions"):
        held = {"nrmse_theta_r": v["nrmse"]["theta_r"]["after"]["mean"],
                "nrmse_force": v["nrmse"]["force"]["after"]["mean"],
                "peak_force_error_pct": v["peak_force_error_pct"]["after"]["mean_abs"],
                "score": mean_score}
    return {
        "description": st.description,
        "parameters": {k: {"value": e["value"], "ci95": e["ci95"],
                           "identifiable": e["identifiable"], "unit": e["unit"],
                           **({"reason": e["reason"]} if "reason" in e else {})}
                       for k, e in result.entries().items()},
        "loop": dict(grid) if grid else None,
        "cost": result.cost,
        "converged": result.converged,
        "held_out": held,
        "criterion": dict(crit),
        "versus_best": dict(versus_best) if versus_best else None,
        "n_parameters": len(result.problem.fitted) + (2 if st.loop else 0),
    }
