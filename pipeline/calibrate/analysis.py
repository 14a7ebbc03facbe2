"""What the optimum means: identifiability, tension between groups of targets, bootstrap intervals.

All of it is computed around the optimum ``u*`` of the search, in the unit cube
(:mod:`~rigtwin.pipeline.calibrate.space`), from the standardised residuals
``r = (twin − value)/scale`` (:mod:`~rigtwin.pipeline.calibrate.objective`):

- **Sensitivities** ``J = ∂r/∂u`` by forward differences of step :data:`JACOBIAN_STEP` (backward
  at the upper bound): P evaluations.
- **Identifiability**: reading each target's tolerance (or uncertainty) as one standard deviation,
  the parameters' covariance is ``(JᵀWJ)⁻¹`` (Gauss–Newton; ``W`` the weights). A parameter is
  *identifiable* when its standard error is at most :data:`IDENTIFIABLE_REL_SE` of its value; the
  eigenvector of ``JᵀWJ`` with the smallest eigenvalue names the combination the targets pin least.
- **Tension**: each group's gradient ``g = JᵀW r`` over its own targets says which way the group
  pulls each parameter; the cosine between two groups' gradients is −1 when they pull exactly
  against each other (at an optimum the gradients cancel, so the groups that pull hardest are the
  ones in tension).
- **Refit without each group**: the bounded, damped Gauss–Newton steps that minimise the other
  targets' linearised residuals (``scipy.optimize.lsq_linear``; two dampings,
  :data:`REFIT_DAMPINGS`, steps ≤ :data:`REFIT_MAX_STEP` per axis, inside the bounds), then
  *simulated* (two evaluations per group), and the better kept: the page shows what really moves,
  the parameters and every target.
- **Closest for each group alone**: of every candidate the search evaluated (same strikes), the one
  that fits that group best — what the twin can do for that group when nothing else counts.
- **Bootstrap**: the optimum simulated again with ``B`` fresh seeds (new strike-to-strike draws,
  each a new experiment of ``strikes`` trials per condition: a parametric bootstrap); the 2.5–97.5 %
  percentiles of each target's statistic over the replicates, and how often a replicate meets it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import lsq_linear

from rigtwin.pipeline.calibrate.objective import Evaluation, Evaluator

__all__ = [
    "IDENTIFIABLE_REL_SE",
    "JACOBIAN_STEP",
    "Bootstrap",
    "GroupFit",
    "Identifiability",
    "bootstrap",
    "closest_per_group",
    "damped_step",
    "identifiability",
    "jacobian",
    "refits_without_groups",
    "tension",
]

FloatArray = npt.NDArray[np.float64]

JACOBIAN_STEP = 0.02
"""Finite-difference step in the unit cube (2 % of each parameter's range: with the paper's targets
a 5 % step of the trajectory's l0 moved some statistics by more than their band)."""
IDENTIFIABLE_REL_SE = 0.10
"""A parameter whose standard error is at most this fraction of its value is identifiable: the
targets pin it to within 10 % (one standard error)."""
REFIT_DAMPING = 1e-3
"""Levenberg–Marquardt damping relative to the mean diagonal of ``JᵀWJ`` where the polish starts
(:mod:`~rigtwin.pipeline.calibrate.search`): keeps a parameter no target pins where it is instead
of letting it drift."""
REFIT_DAMPINGS = (3e-2, 1.0)
"""The two dampings of each refit's trial steps (:func:`refits_without_groups`)."""
REFIT_MAX_STEP = 0.1
"""Largest refit or polish step per axis in the unit cube: beyond it the linearisation is not
trusted."""


def jacobian(evaluator: Evaluator, centre: Evaluation, *,
             phase: str = "jacobian") -> tuple[FloatArray, list[Evaluation]]:
    """``∂r/∂u`` at ``centre`` (targets × parameters) and the P evaluations it took.

    Forward differences (backward where the step would leave the bounds): one evaluation per
    parameter, the centre being the optimum already evaluated. A residual that is NaN on either
    side gives a 0 entry (no information).
    """
    u = centre.unit
    points, steps = [], []
    for k in range(len(u)):
        step = JACOBIAN_STEP if u[k] + JACOBIAN_STEP <= 1.0 else -JACOBIAN_STEP
        moved = u.copy()
        moved[k] = min(max(u[k] + step, 0.0), 1.0)
        points.append(evaluator.space.values(moved))
        steps.append(moved[k] - u[k])
    done = evaluator.evaluate(points, phase=phase)
    J = np.zeros((len(evaluator.targets), len(u)))
    for k, step in enumerate(steps):
        diff = (done[k].residuals - centre.residuals) / step if step else np.zeros(len(J))
        J[:, k] = np.where(np.isfinite(diff), diff, 0.0)
    return J, done


@dataclass(frozen=True, kw_only=True)
class Identifiability:
    """Standard errors and what the targets pin down, at the optimum."""

    se: tuple[float, ...]
    """Standard error of each parameter, in its own unit (inf: not determined at all)."""
    rel_se: tuple[float, ...]
    identifiable: tuple[bool, ...]
    correlation: tuple[tuple[float, ...], ...]
    eigenvalues: tuple[float, ...]
    """Of ``JᵀWJ`` in the unit cube, ascending."""
    weakest: tuple[float, ...]
    """Unit eigenvector of the smallest eigenvalue (per parameter): the least pinned combination."""


def identifiability(evaluator: Evaluator, best: Evaluation, J: FloatArray) -> Identifiability:
    """Standard errors (module docstring) of the parameters at ``best``."""
    w = evaluator.weights
    F = J.T @ (w[:, None] * J)
    vals, vecs = np.linalg.eigh(F)
    floor = max(float(vals.max()), 1e-300) * 1e-12
    inv = vecs @ np.diag(1.0 / np.maximum(vals, floor)) @ vecs.T
    var_u = (vecs**2) @ (1.0 / np.maximum(vals, floor))
    undetermined = vals <= floor
    if undetermined.any():  # a direction no target sees: every parameter in it is free
        var_u[(vecs[:, undetermined] ** 2).sum(axis=1) > 1e-6] = math.inf
    se, rel = [], []
    for p, v in zip(evaluator.space.free, var_u, strict=True):
        su = math.sqrt(v) if math.isfinite(v) else math.inf
        x = best.values[p.name]
        if p.log:
            r = su * math.log(p.high / p.low)
            se.append(r * abs(x))
            rel.append(r)
        else:
            s = su * (p.high - p.low)
            se.append(s)
            rel.append(s / abs(x) if x != 0 else math.inf)
    d = np.sqrt(np.abs(np.diag(inv)))
    corr = inv / np.outer(d, d) if np.all(d > 0) else np.full_like(inv, math.nan)
    return Identifiability(
        se=tuple(se), rel_se=tuple(rel),
        identifiable=tuple(bool(math.isfinite(r) and r <= IDENTIFIABLE_REL_SE) for r in rel),
        correlation=tuple(tuple(float(c) for c in row) for row in corr),
        eigenvalues=tuple(float(v) for v in vals),
        weakest=tuple(float(v) for v in vecs[:, 0]),
    )


def _masked(residuals: FloatArray) -> FloatArray:
    return np.where(np.isfinite(residuals), residuals, 0.0)


def tension(evaluator: Evaluator, best: Evaluation, J: FloatArray, groups: Sequence[str]) -> tuple[
        FloatArray, FloatArray]:
    """``(gradients, cosines)``: each group's ``JᵀW r`` (groups × parameters) and their cosines."""
    w, r = evaluator.weights, _masked(best.residuals)
    grads = []
    for group in groups:
        mask = np.array([t.group == group for t in evaluator.targets])
        grads.append(J[mask].T @ (w[mask] * r[mask]))
    G = np.array(grads)
    norms = np.linalg.norm(G, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = (G @ G.T) / np.outer(norms, norms)
    return G, np.where(np.isfinite(cos), cos, math.nan)


@dataclass(frozen=True, kw_only=True, eq=False)
class GroupFit:
    """A refit without one group (or the closest candidate for one group alone)."""

    group: str
    evaluation: Evaluation
    objective_rest: float
    """Objective over the targets the fit used."""
    objective_group: float
    """Objective over the group's own targets."""
    optimum_rest: float = math.nan
    """At the calibrated optimum: the objective over the targets the fit used."""
    optimum_group: float = math.nan
    """At the calibrated optimum: the objective over the group's own targets."""


def damped_step(J: FloatArray, centre: Evaluation, weights: FloatArray, *, damping: float,
                keep: npt.NDArray[np.bool_] | None = None) -> FloatArray:
    """The bounded, damped Gauss–Newton step from ``centre`` (unit cube) over the targets ``keep``.

    Minimises ``Σ w (r + J·du)² + μ·|du|²`` with ``μ = damping × mean diag(JᵀWJ)``, ``u + du``
    inside the bounds and ``|du| ≤ REFIT_MAX_STEP`` per axis (``scipy.optimize.lsq_linear``).
    """
    u, r = centre.unit, _masked(centre.residuals)
    keep = np.ones(len(r), dtype=bool) if keep is None else keep
    if not keep.any():
        return np.zeros_like(u)
    F = J.T @ (weights[:, None] * J)
    mu = damping * max(float(np.mean(np.diag(F))), 1e-12)
    sw = np.sqrt(weights[keep])
    A = np.vstack([sw[:, None] * J[keep], math.sqrt(mu) * np.eye(len(u))])
    b = -np.concatenate([sw * r[keep], np.zeros(len(u))])
    lower = np.maximum(-u, -REFIT_MAX_STEP)
    upper = np.minimum(1.0 - u, REFIT_MAX_STEP)
    step = lsq_linear(A, b, bounds=(lower, np.maximum(upper, lower + 1e-15))).x
    return np.asarray(np.clip(u + step, 0.0, 1.0) - u, dtype=float)


def refits_without_groups(evaluator: Evaluator, best: Evaluation, J: FloatArray,
                          groups: Sequence[str]) -> list[GroupFit]:
    """The damped Gauss–Newton refit without each group, simulated (module docstring).

    Two steps per group, damped by each of :data:`REFIT_DAMPINGS`, are simulated together; the
    one that fits the kept targets better is the refit. Where neither fits them better than the
    optimum does, the linearisation has nothing to offer and the refit is the optimum itself
    (nothing moves).
    """
    points, masks = [], []
    for group in groups:
        keep = np.array([t.group != group for t in evaluator.targets])
        for damping in REFIT_DAMPINGS:
            step = damped_step(J, best, evaluator.weights, damping=damping, keep=keep)
            points.append(evaluator.space.values(best.unit + step))
        masks.append(keep)
    done = evaluator.evaluate(points, phase="refit")
    out = []
    for g, (group, keep) in enumerate(zip(groups, masks, strict=True)):
        tried = done[g * len(REFIT_DAMPINGS):(g + 1) * len(REFIT_DAMPINGS)]
        chosen = min([best, *tried], key=lambda e: evaluator.subset_objective(e, keep))
        out.append(GroupFit(group=group, evaluation=chosen,
                            objective_rest=evaluator.subset_objective(chosen, keep),
                            objective_group=evaluator.subset_objective(chosen, ~keep),
                            optimum_rest=evaluator.subset_objective(best, keep),
                            optimum_group=evaluator.subset_objective(best, ~keep)))
    return out


def closest_per_group(evaluator: Evaluator, groups: Sequence[str], *, seed: int) -> list[GroupFit]:
    """For each group, the evaluated candidate (strikes of ``seed``) that fits it best alone."""
    pool = [e for e in evaluator.history if e.seed == seed and e.key]
    out = []
    for group in groups:
        mask = np.array([t.group == group for t in evaluator.targets])
        best = min(pool, key=lambda e: evaluator.subset_objective(e, mask))
        out.append(GroupFit(group=group, evaluation=best,
                            objective_rest=evaluator.subset_objective(best, ~mask),
                            objective_group=evaluator.subset_objective(best, mask)))
    return out


@dataclass(frozen=True, kw_only=True, eq=False)
class Bootstrap:
    """The optimum over ``B`` fresh sets of strikes."""

    seeds: tuple[int, ...]
    statistics: FloatArray
    """Replicates × targets."""
    low: FloatArray
    high: FloatArray
    met_fraction: FloatArray
    """Per target: the fraction of replicates that meet it."""


def bootstrap(evaluator: Evaluator, best: Evaluation, replicates: int) -> Bootstrap:
    """The parametric bootstrap of every target's statistic at ``best`` (module docstring)."""
    base = evaluator.settings.seed
    seeds = tuple(base + 1 + b for b in range(replicates))
    runs = evaluator.evaluate([best.values] * replicates, phase="bootstrap", seeds=seeds)
    stats = np.array([r.statistics for r in runs]) if runs else np.empty((0, len(best.statistics)))
    n = len(evaluator.targets)
    if len(runs) == 0:
        nan = np.full(n, math.nan)
        return Bootstrap(seeds=seeds, statistics=stats, low=nan, high=nan, met_fraction=nan)
    finite = np.isfinite(stats)
    with np.errstate(all="ignore"):
        low = np.array([np.percentile(stats[finite[:, i], i], 2.5) if finite[:, i].any()
                        else math.nan for i in range(n)])
        high = np.array([np.percentile(stats[finite[:, i], i], 97.5) if finite[:, i].any()
                         else math.nan for i in range(n)])
    met = np.array([np.mean([t.met(float(v)) for v in stats[:, i]])
                    for i, t in enumerate(evaluator.targets)])
    return Bootstrap(seeds=seeds, statistics=stats, low=low, high=high, met_fraction=met)
