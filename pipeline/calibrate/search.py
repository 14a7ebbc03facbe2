"""CMA-ES over the unit cube of the free parameters, with restarts (the ``cma`` package), each
restart polished by Levenberg–Marquardt.

The search minimises :func:`~rigtwin.pipeline.calibrate.objective.objective_value` over
``u ∈ [0, 1]^P`` (:mod:`~rigtwin.pipeline.calibrate.space`): each generation's population is
evaluated at once, so the executor runs it in parallel. ``budget`` CMA-ES evaluations are shared by
the restarts (the first takes the remainder): restart 1 starts at the parameters' start, every
other at a seeded uniformly drawn point (inside [0.05, 0.95] on each axis). CMA-ES's own random
numbers come from a seed derived from ``--seed`` and the restart, so the same command proposes the
same candidates, finds them in the store, and a re-run continues where the last one stopped.

A CMA-ES run ends when its share of the budget is spent or it stops on its own (``tolx``: the step
size fell below 1e-3 of the range; ``tolfun``: the objective changed by < 1e-6 over the recent
generations); why is recorded. Then ``polish`` Levenberg–Marquardt iterations refine its best
point: the objective is a sum of squared residuals, so one sensitivity matrix (P evaluations,
:func:`~rigtwin.pipeline.calibrate.analysis.jacobian`) and two damped Gauss–Newton trial steps
(:func:`~rigtwin.pipeline.calibrate.analysis.damped_step`, damping ``μ`` and ``30·μ``, evaluated
together) go further than a CMA-ES generation when the start is near a valley; a step that does
not lower the objective is rejected and the damping raised. So each restart ends at a local
optimum, and the restarts' spread shows whether the optimum is one point or several. Not
converging within the budget is a result, not an error.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import cma
import numpy as np

from rigtwin.pipeline.calibrate.analysis import REFIT_DAMPING, damped_step, jacobian
from rigtwin.pipeline.calibrate.defaults import DEFAULT_POLISH
from rigtwin.pipeline.calibrate.objective import Evaluation, Evaluator
from rigtwin.pipeline.errors import CalibrationError

__all__ = ["RestartResult", "SearchResult", "cma_search"]

DEFAULT_SIGMA0 = 0.15
"""Initial CMA-ES step size in the unit cube: 15 % of every parameter's range (a quarter sent most
of the first generation of the paper's targets into trajectories that never strike)."""



@dataclass(frozen=True, kw_only=True, eq=False)
class RestartResult:
    """One CMA-ES run: where it started, the best candidate it found, why it stopped."""

    number: int
    start: dict[str, float]
    best: Evaluation
    """After the polish."""
    cma_best: Evaluation
    evaluations: int
    generations: int
    stop: str
    trace: tuple[tuple[int, float], ...]
    """``(evaluations of this restart so far, best objective so far)`` after each generation and
    each polish iteration."""
    polish_steps: int
    """Polish iterations whose step was accepted."""
    jacobian: np.ndarray | None = None
    """``∂r/∂u`` at :attr:`best` when the polish left one there (else None)."""


@dataclass(frozen=True, kw_only=True, eq=False)
class SearchResult:
    restarts: tuple[RestartResult, ...]
    best: Evaluation
    """The best candidate of all restarts."""
    popsize: int
    jacobian: np.ndarray | None = None
    """``∂r/∂u`` at :attr:`best` if the polish computed it there."""


def _cma_seed(seed: int, restart: int) -> int:
    # cma reads seed 0 as "from the clock": keep it away from 0.
    return (int(seed) * 7919 + 104729 * restart) % (2**31 - 2) + 1


def _start(evaluator: Evaluator, restart: int, seed: int) -> np.ndarray:
    if restart == 1:
        return evaluator.space.start_unit()
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, restart])
    return rng.uniform(0.05, 0.95, size=len(evaluator.space.free))


def _one_restart(evaluator: Evaluator, number: int, budget: int, seed: int, sigma0: float,
                 popsize: int, polish: int, start: Evaluation | None) -> RestartResult:
    space = evaluator.space
    u0 = _start(evaluator, number, seed)
    options = {
        "bounds": [0.0, 1.0], "seed": _cma_seed(seed, number), "popsize": popsize,
        "verbose": -9, "verb_log": 0, "verb_disp": 0, "maxfevals": budget,
        "tolx": 1e-3, "tolfun": 1e-6, "tolflatfitness": 3,
    }
    phase = f"restart {number}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # cma warns on flat fitness; the stop reason records it
        es = cma.CMAEvolutionStrategy(list(u0), sigma0, options)
        best: Evaluation | None = start
        used, generations, stop = 0, 0, "budget"
        trace: list[tuple[int, float]] = []
        while used < budget:
            if es.stop():
                stop = ", ".join(sorted(str(k) for k in es.stop()))
                break
            asked = [np.clip(np.asarray(x, dtype=float), 0.0, 1.0) for x in es.ask()]
            population = asked[: budget - used]
            results = evaluator.evaluate([space.values(x) for x in population], phase=phase)
            used += len(results)
            for result in results:
                if best is None or result.objective < best.objective:
                    best = result
            if len(population) == len(asked):
                es.tell(asked, [r.objective for r in results])
                generations += 1
            trace.append((used, best.objective if best else math.nan))
    if best is None:
        raise CalibrationError(f"--budget {budget}: a restart needs at least one evaluation")
    polished, J, accepted, used = _polish(evaluator, best, polish, phase, trace, used)
    return RestartResult(number=number, start=space.values(u0), best=polished, cma_best=best,
                         evaluations=used, generations=generations, stop=stop,
                         trace=tuple(trace), polish_steps=accepted, jacobian=J)


def _polish(evaluator: Evaluator, best: Evaluation, iterations: int, phase: str,
            trace: list[tuple[int, float]], used: int) -> tuple[
                Evaluation, np.ndarray | None, int, int]:
    """Levenberg–Marquardt from ``best`` (module docstring).

    Returns ``(best, J at best or None, accepted steps, evaluations used so far)``.
    """
    J: np.ndarray | None = None
    damping, accepted = REFIT_DAMPING, 0
    for _ in range(iterations):
        if J is None:
            J, done = jacobian(evaluator, best, phase=f"{phase} polish")
            used += len(done)
        steps = [damped_step(J, best, evaluator.weights, damping=d)
                 for d in (damping, 30 * damping)]
        points = [evaluator.space.values(best.unit + step) for step in steps]
        trials = evaluator.evaluate(points, phase=f"{phase} polish")
        used += len(trials)
        winner = min(range(len(trials)), key=lambda i: trials[i].objective)
        if trials[winner].objective < best.objective:
            best, J, accepted = trials[winner], None, accepted + 1
            damping = damping / 10 if winner == 0 else damping * 3
        else:
            damping *= 100
        trace.append((used, best.objective))
    return best, J, accepted, used


def default_popsize(n_parameters: int) -> int:
    """CMA-ES's default population, ``4 + ⌊3·ln P⌋``."""
    return 4 + int(3 * math.log(max(n_parameters, 1)))


def cma_search(evaluator: Evaluator, *, budget: int, restarts: int = 2, seed: int = 0,
               sigma0: float = DEFAULT_SIGMA0, popsize: int | None = None,
               polish: int = DEFAULT_POLISH, start: Evaluation | None = None) -> SearchResult:
    """Minimise the objective with ``restarts`` CMA-ES runs sharing ``budget`` evaluations, each
    followed by ``polish`` Levenberg–Marquardt iterations (at most ``P + 2`` evaluations each).

    ``start``, the start already evaluated, competes with restart 1's candidates for its best.
    """
    if restarts < 1:
        raise CalibrationError(f"--restarts {restarts}: need at least 1")
    if polish < 0:
        raise CalibrationError(f"--polish {polish}: need 0 or more iterations")
    lam = popsize or default_popsize(len(evaluator.space.free))
    if budget < restarts * lam:
        raise CalibrationError(
            f"--budget {budget}: {restarts} restart(s) of population {lam} need at least "
            f"{restarts * lam} evaluations; raise --budget or lower --restarts")
    shares = [budget // restarts] * restarts
    shares[0] += budget - sum(shares)
    runs: Sequence[RestartResult] = [
        _one_restart(evaluator, k + 1, share, seed, sigma0, lam, polish, start if k == 0 else None)
        for k, share in enumerate(shares)
    ]
    winner = min(runs, key=lambda r: r.best.objective)
    return SearchResult(restarts=tuple(runs), best=winner.best, popsize=lam,
                        jacobian=winner.jacobian)
