"""What a fit found (:class:`FitResult`) and its ``identification.json`` document."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rigtwin.pipeline import __version__
from rigtwin.pipeline.fit.evaluator import Evaluator, TracePoint
from rigtwin.pipeline.fit.problem import Problem

__all__ = ["FitResult"]


@dataclass(kw_only=True)
class FitResult:
    """What a fit found; ``converged = False`` is a result, not an error."""

    problem: Problem
    values: dict[str, float]
    initial: dict[str, float]
    converged: bool
    status: int
    message: str
    cost: float
    initial_cost: float
    iterations: int
    nfev: int
    n_residuals: int
    parameters: dict[str, dict[str, Any]]
    validation: dict[str, Any]
    alignment: dict[str, Any]
    trace: list[TracePoint]
    seconds: float
    workers: int
    twin_runs: int
    evaluator: Evaluator
    """The evaluator at the optimum (its cached replays draw the fit page)."""
    nuisance: dict[str, dict[str, Any]] = field(default_factory=dict)
    """The nuisance parameters' entries (same shape as ``parameters``)."""
    batch_runs: int = 0
    """Log evaluations by the batched robot side (:mod:`rigtwin.pipeline.fit.batch`)."""
    confirmation: dict[str, Any] = field(default_factory=dict)
    """The PyBullet twin's scores at the optimum of a batched fit (empty for a fit on
    replays): ``confirmed_by``, ``held_out``, ``training``, ``twin_runs``."""
    structures: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Every candidate structure's entry (``rigtwin.pipeline.fit.structures.structure_entry``)."""
    selected: str = ""
    """The structure this result is the fit of (``--structure``)."""
    selection: dict[str, Any] = field(default_factory=dict)
    """How it was selected: the rule, the best, the candidates within noise."""
    adequacy: dict[str, Any] = field(default_factory=dict)
    """Whether the twin explains the logs (:mod:`rigtwin.pipeline.fit.adequacy`)."""
    knife_edges: list[dict[str, Any]] = field(default_factory=list)
    """Decisions taken within a hair of their threshold (:mod:`rigtwin.pipeline.fit.decisions`),
    the parameters' own besides."""
    predictive: dict[str, Any] = field(default_factory=dict)
    """What predicts the rig beyond the mean dynamics (``rigtwin.pipeline.fit.holdout.attach``):
    ``variation``, ``variation_strikes``, ``parameter_covariance`` and, with held-out
    conditions, ``prediction_check``; each is a key of identification.json."""

    def entries(self) -> dict[str, dict[str, Any]]:
        """``parameters`` then ``nuisance``: every fitted parameter's entry."""
        return {**self.parameters, **self.nuisance}

    @property
    def warnings(self) -> list[str]:
        """What a reader of the result should know before trusting it."""
        out = []
        if not self.converged:
            out.append(f"not converged ({self.message}); the values are the last iterate's")
        train = self.validation.get("training", {}).get("peak_force_error_pct", {})
        fitted = {s.short for s in self.problem.fitted}
        if train and abs(train["mean"]) > 5.0:
            hint = ("the contact may differ from its nominal stiffness/damping: fit it, "
                    "--nuisance kc,dc (the default)" if not {"kc", "dc"} <= fitted else
                    "the model does not explain the logs' peaks")
            out.append(f"the fitted twin's peak forces are {train['mean']:+.1f} % off the logs' "
                       f"on average, so the fit is biased and its intervals too narrow; {hint}")
        return out

    def as_json(self) -> dict[str, Any]:
        p = self.problem
        return {
            "parameters": self.parameters,
            "nuisance": self.nuisance,
            "nuisance_note": ("fitted with the parameters (same Jacobian, so the parameters' "
                              "intervals account for them) and reported apart; --nuisance none "
                              "holds them at their nominal values"),
            "converged": self.converged,
            "cost": self.cost,
            "initial_cost": self.initial_cost,
            "iterations": self.iterations,
            "nfev": self.nfev,
            "status": self.status,
            "message": self.message,
            "n_collisions": p.n_train,
            "n_holdout": p.n_holdout,
            "n_logs": len(p.logs),
            "n_residuals": self.n_residuals,
            "validation": self.validation,
            "warnings": self.warnings,
            "alignment": self.alignment,
            "noise": {log.name: log.noise.as_dict() for log in p.logs},
            "trace": [{"evaluation": t.evaluation, "cost": t.cost,
                       **{s.key: t.values[s.key] for s in p.fitted}} for t in self.trace],
            "model": p.model,
            "model_note": ("robot side: the twin's step scheme over every collision window "
                           "in one numpy batch, with the recorded plate motion, confirmed by "
                           "PyBullet twin replays at the optimum (\"confirmation\"); "
                           "environment side: Model 2's linear environment equation driven by "
                           "the recorded force (exact discretisation)") if self.batch_runs else
                          ("robot side: PyBullet twin window runs with the recorded plate motion; "
                           "environment side: Model 2's linear environment equation driven by "
                           "the recorded force (exact discretisation)") if p.model == "twin" else
                          f"robot side: {p.model} window runs; environment: linear model",
            "dataset": p.dataset,
            "holdout": p.holdout,
            "seed": p.seed,
            "workers": self.workers,
            "seconds": self.seconds,
            "twin_runs": self.twin_runs,
            "batch_runs": self.batch_runs,
            "confirmed_by": self.confirmation.get("confirmed_by"),
            "confirmation": self.confirmation,
            "structures": self.structures,
            "selected": self.selected,
            "selection": self.selection,
            "adequacy": self.adequacy,
            "knife_edges": [*self.knife_edges, *(
                {**edge, "parameter": key} for key, e in self.entries().items()
                for edge in e.get("knife_edges", []))],
            "software_version": __version__,
            **self.predictive,
        }
