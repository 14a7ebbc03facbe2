"""The calibration driver: start, search, analyse, write the page and the calibrated rig.

Order of the evaluations (each stored in ``DIR/results``, so a re-run redoes none of them):

1. the start (the parameters before calibration, for the page's "before" column);
2. the search: ``budget`` evaluations of CMA-ES over ``restarts`` runs, each polished by
   ``polish`` Levenberg–Marquardt iterations of at most P + 2 evaluations
   (:mod:`~rigtwin.pipeline.calibrate.search`);
3. at the optimum (:mod:`~rigtwin.pipeline.calibrate.analysis`): P for the sensitivities (none when
   the polish left them there), two per group for the refits without it, ``bootstrap`` replicates
   with fresh strikes.

So a calibration costs at most ``1 + budget + restarts·polish·(P + 2) + P + 2G + B`` evaluations
(P free parameters, G groups of targets); each is ``strikes × 3 profiles × (number of η)``
simulated strikes.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from rigtwin.pipeline import __version__
from rigtwin.pipeline.calibrate import analysis
from rigtwin.pipeline.calibrate.defaults import (
    DEFAULT_BOOTSTRAP,
    DEFAULT_BUDGET,
    DEFAULT_POLISH,
    DEFAULT_RESTARTS,
)
from rigtwin.pipeline.calibrate.objective import Evaluator, Settings
from rigtwin.pipeline.calibrate.outcome import CalibrationOutcome
from rigtwin.pipeline.calibrate.page import write_outputs
from rigtwin.pipeline.calibrate.search import DEFAULT_SIGMA0, cma_search
from rigtwin.pipeline.calibrate.space import ParameterSpace
from rigtwin.pipeline.calibrate.targets import TargetSet
from rigtwin.pipeline.errors import CalibrationError
from rigtwin.pipeline.progress import progress_bar
from rigtwin.pipeline.storage.outputs import claim_work_folder, owned_output
from rigtwin.pipeline.sweep import store
from rigtwin.pipeline.sweep.executors import Executor, InProcess

__all__ = ["CalibrationOutcome", "run_calibration"]


def run_calibration(
    targets: TargetSet,
    space: ParameterSpace,
    settings: Settings,
    out: Path,
    *,
    executor: Executor | None = None,
    budget: int = DEFAULT_BUDGET,
    restarts: int = DEFAULT_RESTARTS,
    polish: int = DEFAULT_POLISH,
    bootstrap_replicates: int = DEFAULT_BOOTSTRAP,
    popsize: int | None = None,
    sigma0: float = DEFAULT_SIGMA0,
    progress: bool = True,
    page: bool = True,
    info: Mapping[str, Any] | None = None,
) -> CalibrationOutcome:
    """Calibrate ``space`` to ``targets`` (module docstring); write the results into ``out``.

    ``executor`` defaults to :class:`~rigtwin.pipeline.sweep.executors.InProcess` and is not
    closed here. Progress (``rigtwin.pipeline.progress``: on a terminal only) counts evaluations.
    """
    if bootstrap_replicates < 0:
        raise CalibrationError(f"--bootstrap {bootstrap_replicates}: need 0 or more replicates")
    out = Path(out)
    claim_work_folder(out, "calibrate")  # a folder not ours is refused before any work
    store.remove_partials(out)
    executor = executor or InProcess()
    groups = targets.groups
    n = len(space.free)
    total = 1 + budget + restarts * polish * (n + 2) + n + 2 * len(groups) + bootstrap_replicates
    started = time.perf_counter()
    with progress_bar(total=total, show=progress, unit="eval", smoothing=0.1,
                      desc=f"calibrate ({settings.model}, {executor.name})") as bar:
        evaluator = Evaluator(targets.targets, space, settings, out, executor,
                              progress=bar.update)
        start = evaluator.evaluate([{p.name: p.start for p in space.free}], phase="start")[0]
        search = cma_search(evaluator, budget=budget, restarts=restarts, seed=settings.seed,
                            sigma0=sigma0, popsize=popsize, polish=polish, start=start)
        best = search.best
        J = search.jacobian if search.jacobian is not None else analysis.jacobian(
            evaluator, best)[0]
        ident = analysis.identifiability(evaluator, best, J)
        gradients, cosines = analysis.tension(evaluator, best, J, groups)
        refits = analysis.refits_without_groups(evaluator, best, J, groups)
        closest = analysis.closest_per_group(evaluator, groups, seed=settings.seed)
        boot = analysis.bootstrap(evaluator, best, bootstrap_replicates)
        bar.total = bar.n  # the polish may stop early: the bar ends at what was done
        bar.refresh()
    elapsed = time.perf_counter() - started
    details = {
        "software_version": __version__,
        "backend": f"{executor.name} ({executor.workers} worker(s))",
        "budget": budget, "restarts": restarts, "polish": polish, "popsize": search.popsize,
        "sigma0": sigma0,
        "bootstrap": bootstrap_replicates, **(info or {}),
    }
    outcome = CalibrationOutcome(
        targets=targets, space=space, settings=settings, start=start, search=search, best=best,
        jacobian=J, identifiability=ident, gradients=gradients, cosines=cosines,
        refits=tuple(refits), closest=tuple(closest), bootstrap=boot,
        history=tuple(evaluator.history), computed=evaluator.computed, cached=evaluator.cached,
        elapsed_s=elapsed, info=details,
    )
    # one swap: the chunks this calibration read, its documents and page replace the folder
    with owned_output(out, "calibrate") as stage:
        store.stage_chunks(out, stage, evaluator.keys)
        if page:
            written = write_outputs(outcome, stage)
    if page:
        outcome = replace(outcome, page=out / written.relative_to(stage))
    return outcome
