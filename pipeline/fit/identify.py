"""``rigtwin identify``: fit the twin's ``kr``, ``cir``, ``cie`` (and more) to hardware logs.

Bounded nonlinear least squares (scipy's trust-region-reflective ``least_squares``) jointly over
every hardware collision of a dataset, from the campaign's nominal values (``meta.params``).

Nuisance parameters (``--nuisance``, default ``kc,dc``, the contact law's stiffness and
damping): fitted with the requested ``--params`` and reported apart, under ``"nuisance"`` in
identification.json (same entries: value, ci95, initial, identifiable). The robot's θr and F
around an impact depend on the contact as much as on ``kr`` and ``cir``; a contact held at
nominal values that the plant does not have biases the requested parameters and makes their
intervals confidently wrong (the shipped campaign: kr 7.2 [7.0, 7.3] against a true 8.64).
Fitted, they are columns of the same Jacobian, so the requested parameters' intervals include
their uncertainty. ``--nuisance none`` holds them at nominal.

What one evaluation simulates, and why (docs/rig.md, Model 2):

- **The robot side** (``kr``, ``cir``, contact ``kc``, ``dc``): every collision window of every
  log in one numpy batch (:mod:`rigtwin.pipeline.fit.batch`, the PyBullet twin's own step scheme
  written out: :mod:`rigtwin.twin.model2_batch`): the plate driven by the *recorded* plate motion
  of the window (each strike shifted by its contact offset ε, ``rigtwin.pipeline.analysis.align``),
  the robot started from the recorded state at the window's start. Its θr and F in every
  collision window (``rigtwin.pipeline.analysis.align.collision_windows``: 30 ms before the onset
  to the end of the metrics window) are compared with the log. Driving the plate with its
  recording takes everything on the environment side out of the robot's fit. The PyBullet twin
  confirms the optimum: one replay of every window from the same recorded start state
  (``rigtwin.pipeline.fit.driver.replay_window``), its held-out errors reported as
  ``"confirmation"`` (``"confirmed_by": "pybullet"``) in identification.json. ``--model
  physical`` fits on ODE replays of each window instead.
- **The environment side** (``cie``): the plate's motion under its PD controller and
  feed-forward (``ĉie`` nominal), pushed by the *recorded* contact force, over the whole log.
  Model 2's environment equation is linear,
  ``Je·θ̈e + (ce + cie)·θ̇e + ke·θe = ke·θe* + (ce + ĉie)·θ̇e* + r·F``;
  it is solved exactly (zero-order-hold discretisation, one IIR filter,
  :func:`rigtwin.twin.environment.environment_response`) rather than in PyBullet.
  This is the one place the twin is not used, for speed: it is the twin's own equation (a test
  checks this solution against a twin run), and it costs a millisecond per log where a twin run
  of a whole log costs a quarter of a second, for every evaluation.
- **The load cell** (optional ``delay``, ``gain``, ``offset``): ``F_log(t) = gain·F(t − delay) +
  offset``. By default each log keeps the delay and offset that alignment estimated from it;
  fitting one replaces them by one common value.

Residuals on θr, F (each collision window) and θe (the whole log) are divided by each log's
noise level (``rigtwin.pipeline.analysis.align.noise_levels``). Parameters are scaled by their
initial values. The Jacobian is by forward differences, computed by block: a robot-side parameter
needs the robot side of every window again, a load-cell or environment parameter none. The work
is split by collision windows, not by logs (:mod:`rigtwin.pipeline.fit.shards`): an evaluation's
windows (a Jacobian's for all its parameter vectors at once) are cut into balanced shards, one
per worker of a local pool (``--workers``, 2 by default) or of a Dask cluster (``--cluster``),
so one long log keeps every worker busy; results are cached by parameter values.

95 % intervals come from the Jacobian at the optimum: ``(JᵀJ)⁻¹`` scaled by the residual
variance, and — since the residuals of one strike are correlated (unseen strike-to-strike
variation) — the cluster-robust ("sandwich", one cluster per collision) estimate; the wider of
the two is reported, widened by the alignment's own uncertainty (each strike's ε is estimated,
not fitted: :func:`rigtwin.pipeline.fit.intervals.alignment_covariance`), times Student's t
quantile with ``G − 1`` degrees of freedom for ``G`` clusters (a small-sample correction). A
parameter whose column is negligible, which lies in a near-null direction of ``J``, or whose
interval spans more than ±50 % of its value is flagged ``"identifiable": false`` with no
interval, held at its initial value, and the others are refitted without it. Held-out
collisions (``--holdout``, a seeded split per log) validate the fit: NRMSE of θr, θ̇r, θe and
F, and the peak-force error, before and after.

Speed: one structure's fit of the shipped campaign (12 logs, 132 collisions, kr, cir, cie and
the nuisance kc, dc) takes about 12 evaluations and 8 Jacobians; a Jacobian's base and perturbed
parameter vectors are one batch of every window (about 660 windows), a few tenths of a second
(each window's plate motion and contact offsets are cached across evaluations, the plate's
linear model by its inputs), and ``--structure viscous`` about 4 s with the PyBullet
confirmation (a replay of every window, in the workers' shards, each worker on one reused rig,
``PyBulletTwin(reuse=True)``). ``--structure auto`` fits five structures and profiles two loop
grids (:func:`rigtwin.pipeline.fit.structures.grid_search`), about 45 s, and confirms only the
selected one.

After the selection, the selected structure is refitted on each side of two splits of the
campaign (hyperbolic against constant logs, lower against higher η: :func:`subset_refits`, a few
warm-started evaluations of the batch in this process while the workers run the PyBullet
confirmation), and the adequacy verdict (:mod:`rigtwin.pipeline.fit.adequacy`) judges from them,
the held-out errors, the residuals by phase and the confirmation whether the twin explains the
logs; when it does not, the intervals are widened by the spread that evidence shows.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares, minimize_scalar

from rigtwin.pipeline.cluster import dask_executor
from rigtwin.pipeline.fit.adequacy import (
    SUBSET_NFEV,
    WIDEN_RULE,
    subset_disagreement,
    verdict,
    widen,
)
from rigtwin.pipeline.fit.decisions import KnifeEdges, lowest
from rigtwin.pipeline.fit.diagnostics import phase_diagnostics
from rigtwin.pipeline.fit.evaluator import Evaluator, start_pool, warm_pool
from rigtwin.pipeline.fit.holdout import attach, parse_holdout_conditions, split_conditions
from rigtwin.pipeline.fit.intervals import intervals
from rigtwin.pipeline.fit.outputs import write_outputs
from rigtwin.pipeline.fit.page import DRAWING_MODULES, Figures, draw_figures
from rigtwin.pipeline.fit.parameters import (
    DEFAULT_NUISANCE,
    DEFAULT_PARAMS,
    PARAMETERS,
    ParamSpec,
    parse_nuisance,
    parse_params,
)
from rigtwin.pipeline.fit.problem import Problem, build_problem, with_specs
from rigtwin.pipeline.fit.result import FitResult
from rigtwin.pipeline.fit.structures import (
    INTERVAL_RULE,
    UNDECIDED_RULE,
    Structure,
    across_structures,
    compare,
    criterion,
    disagreement,
    grid_search,
    loop_problem,
    parse_structures,
    select,
    structure_entry,
    with_load_cell_delay,
)
from rigtwin.pipeline.fit.validation import alignment_summary, collision_scores, summary, validation
from rigtwin.pipeline.pool import PendingPool
from rigtwin.pipeline.progress import progress_bar
from rigtwin.pipeline.storage.dataset import LogRecord, read_logs
from rigtwin.pipeline.storage.outputs import check_output, owned_output

__all__ = ["confirm", "fit", "fit_structures", "identify"]

FloatArray = npt.NDArray[np.float64]


@contextlib.contextmanager
def _pool(workers: int, executor: Executor | None, problem: Problem | None = None
          ) -> Iterator[Executor | None]:
    """``executor``, or a local pool of ``workers`` made (and shut down) for this block, its
    workers readied for ``problem``'s replays."""
    if executor is not None:
        yield executor
        return
    pool = start_pool(workers, problem, preload=_PRELOAD)
    try:
        yield pool
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)


_PRELOAD = (draw_figures.__module__, *DRAWING_MODULES)
"""What a local pool's workers import at start beside the evaluator: they draw the fit page's
figures too (matplotlib)."""


@contextlib.contextmanager
def _pool_started_early(workers: int) -> Iterator[tuple[Executor | None,
                                                         Callable[[Problem], None]]]:
    """A local pool of ``workers`` made in the background (:class:`PendingPool`: its processes
    take seconds to start and import) while the command reads the dataset and fits, and a
    function to call with the problem once it is read: the workers then ready their PyBullet
    rigs (:func:`warm_pool`). Shut down at the end of the block."""
    if workers <= 1:
        yield None, lambda _problem: None
        return
    problem_read: Future[Problem] = Future()

    def start() -> Executor:
        pool = start_pool(workers, preload=_PRELOAD)
        assert pool is not None  # more than one worker
        try:
            problem = problem_read.result()
        except BaseException:
            pool.shutdown()
            raise
        warm_pool(pool, workers, problem)
        return pool

    pending = PendingPool(start)
    try:
        yield pending, problem_read.set_result
    finally:
        if not problem_read.done():
            problem_read.cancel()
        pending.shutdown(cancel_futures=True)


def fit(
    problem: Problem,
    *,
    workers: int = 2,
    executor: Executor | None = None,
    max_nfev: int | None = None,
    progress: bool = False,
    ftol: float = 1e-4,
    xtol: float = 1e-4,
    confirm: bool = True,
    start: Mapping[str, float] | None = None,
    solved: Callable[[Evaluator, dict[str, float]], None] | None = None,
) -> FitResult:
    """Fit ``problem`` (see the module docstring); never raises for a fit that fails to converge.

    ``ftol``/``xtol`` (relative change of the cost / of the parameters) stop the solver once it
    moves the parameters by less than a hundredth of a per cent, far inside their intervals.
    ``confirm``: the PyBullet twin's replay at the optimum of a batched fit. ``start``: values
    the solver starts from instead of ``problem.initial`` (which stays the "before").
    ``executor``: where the tasks of ``workers`` shards run (default: a local pool of
    ``workers`` processes made for this fit). ``solved`` is called with the evaluator and the
    values each time the solver stops (twice when a refit follows), before the intervals.
    """
    started = time.perf_counter()
    with _pool(workers, executor, problem) as executor, progress_bar(
            desc="identify: robot-side runs", unit="log", show=progress) as bar:
        ev = Evaluator(problem=problem, executor=executor, workers=workers, progress=bar)
        begin = {**problem.initial, **{k: v for k, v in (start or {}).items()
                                       if k in problem.initial}}
        if confirm:
            solved = _starting_replays(solved)
        begin = _environment_start(ev, begin)
        sol, vals, parameters, r = _solve(ev, begin, max_nfev, ftol, xtol, solved)
        nfev, njev = int(sol.nfev), int(sol.njev or 0)
        fitted = problem.fitted
        flagged = [s for s in fitted if not parameters[s.key]["identifiable"]]
        if flagged and len(flagged) < len(fitted) and sol.status > 0:
            # hold what the data cannot determine where the solve started (its initial value
            # unless ``start`` says otherwise: a loop structure's friction stays at the
            # loop-free fit's, not at none), refit the rest
            rest = tuple(s for s in fitted if s not in flagged)
            held = {s.key: begin[s.key] for s in flagged}
            ev2 = Evaluator(problem=replace(
                problem, specs=tuple(s for s in problem.specs if s not in flagged),
                nuisance=tuple(s for s in problem.nuisance if s not in flagged),
                initial={**problem.initial, **held}),
                executor=executor, workers=workers, progress=bar, cache=ev.cache,
                trace=ev.trace, twin_runs=ev.twin_runs, batch_runs=ev.batch_runs,
                tasks=ev.tasks)
            if all(vals[k] == v for k, v in held.items()):
                # the solver never moved them: its optimum is the refit's, and only the
                # intervals change (the held columns leave the Jacobian)
                second = _held_intervals(ev2, vals, sol, fitted, flagged)
            else:
                start = {**problem.initial, **held, **{s.key: vals[s.key] for s in rest}}
                sol, vals, second, r = _solve(ev2, start, max_nfev, ftol, xtol, solved)
                nfev, njev = nfev + int(sol.nfev), njev + int(sol.njev or 0)
            where = "its initial value" if held == {k: problem.initial[k] for k in held} else (
                "the value the fit started from")
            for spec in flagged:
                entry = parameters[spec.key]
                entry["fitted_value"] = entry["value"]
                entry["value"] = held[spec.key]
                entry["reason"] += f"; held at {where} and the others refitted"
            parameters = {s.key: second.get(s.key, parameters[s.key]) for s in fitted}
            # the "before" of the validation stays the problem's initial values
            ev = replace(ev2, problem=replace(ev2.problem, initial=problem.initial))
        checks = validation(ev, vals)
        checks["training"] = summary(collision_scores(ev, vals, held_out=False))
        alignment = alignment_summary(ev, vals)
        confirmation = _confirm(ev, vals, bar, _early(solved)) if confirm else {}
    return FitResult(
        problem=problem, values=vals, initial=dict(problem.initial),
        converged=bool(sol.status > 0), status=int(sol.status), message=str(sol.message),
        cost=float(0.5 * r @ r), initial_cost=ev.trace[0].cost if ev.trace else math.nan,
        iterations=njev, nfev=nfev, n_residuals=len(r),
        parameters={s.key: parameters[s.key] for s in problem.specs},
        nuisance={s.key: parameters[s.key] for s in problem.nuisance},
        validation=checks, alignment=alignment, trace=ev.trace,
        seconds=time.perf_counter() - started, workers=workers,
        twin_runs=ev.twin_runs + int(confirmation.get("twin_runs", 0)),
        batch_runs=ev.batch_runs, evaluator=ev, confirmation=confirmation,
    )


class _StartReplays:
    """A ``solved`` hook of :func:`fit` that sends the PyBullet confirmation's replays at the
    solver's optimum to the workers at once (:meth:`Evaluator.start`): they run while this
    process computes the intervals, the validation and the page's figures, and
    :func:`_confirm` collects them. A second call (a refit follows) cancels the first's."""

    def __init__(self, then: Callable[[Evaluator, dict[str, float]], None] | None) -> None:
        self.then = then
        self.twin: Evaluator | None = None

    def __call__(self, ev: Evaluator, vals: dict[str, float]) -> None:
        if self.twin is not None:
            self.twin.cancel_started()
        if ev.batched and ev.executor is not None and ev.workers > 1:
            self.twin = _twin(ev, None)
            self.twin.start([vals])
        if self.then is not None:
            self.then(ev, vals)


def _starting_replays(solved: Callable[[Evaluator, dict[str, float]], None] | None
                      ) -> _StartReplays:
    return solved if isinstance(solved, _StartReplays) else _StartReplays(solved)


def _early(solved: Callable[[Evaluator, dict[str, float]], None] | None) -> Evaluator | None:
    """The evaluator holding the confirmation's replays ``solved`` started, if it did."""
    return solved.twin if isinstance(solved, _StartReplays) else None


def _twin(ev: Evaluator, bar: Any, early: Evaluator | None = None) -> Evaluator:
    """The replay evaluator of ``ev``'s problem, with the runs ``early`` has started or done."""
    return Evaluator(problem=ev.problem, executor=ev.executor, workers=ev.workers, progress=bar,
                     inner="replay", cache=OrderedDict() if early is None else early.cache,
                     pending={} if early is None else early.pending)


def _confirm(ev: Evaluator, vals: Mapping[str, float], bar: Any,
             early: Evaluator | None = None) -> dict[str, Any]:
    """The PyBullet twin's check of a fit made with the batched robot side: one replay of every
    collision window at the optimum (in ``ev``'s executor), scored on the held-out collisions
    (and the training ones) as the fit's own validation is. Empty when the fit ran on replays
    already. ``early``: the replay evaluator of :class:`_StartReplays`, whose runs at ``vals``
    are collected rather than sent again."""
    if not ev.batched:
        return {}
    twin = _twin(ev, bar, early)
    twin.prefetch([vals])
    held = collision_scores(twin, vals, held_out=True) if ev.problem.n_holdout else []
    return {"confirmed_by": "pybullet", "twin_runs": twin.twin_runs,
            "held_out": summary(held), "training": summary(
                collision_scores(twin, vals, held_out=False)),
            "note": ("the fit's inner loop is the numpy batch of every collision window "
                     "(the twin's step scheme, each window from its recorded start state); "
                     "the PyBullet twin replays every log once at the optimum and these are "
                     "its errors")}


def _solve(ev: Evaluator, start: Mapping[str, float], max_nfev: int | None, ftol: float,
           xtol: float, solved: Callable[[Evaluator, dict[str, float]], None] | None = None,
           ) -> tuple[Any, dict[str, float], dict[str, dict[str, Any]], FloatArray]:
    """One trust-region-reflective solve from ``start``: the solution, its values, the
    intervals and the residuals at the optimum; ``solved(ev, values)`` as soon as the solver
    stops."""
    lo, hi = ev.bounds()
    x0 = np.clip(ev.x_of(start), lo, hi)
    sol = least_squares(ev.fun, x0, jac=ev.jac, bounds=(lo, hi), method="trf",
                        x_scale=1.0, ftol=ftol, xtol=xtol, gtol=1e-10, max_nfev=max_nfev)
    vals = ev.values(sol.x)
    if solved is not None:
        solved(ev, vals)
    groups: list[FloatArray] = []
    r = ev.residuals(vals, groups=groups)
    J = np.asarray(sol.jac, dtype=float)  # trf's last Jacobian is the one at sol.x
    return sol, vals, intervals(ev, sol.x, J, r, np.concatenate(groups)), r


def _environment_start(ev: Evaluator, start: dict[str, float]) -> dict[str, float]:
    """``start`` with ``cie`` and the plate drive's Coulomb level fitted first to the plate's
    θe residuals alone (when both are fitted): the level in closed form at each ``cie``
    (:meth:`Evaluator.plate_profile`), ``cie`` by a bounded scalar search, no robot-side run.
    The two trade off along a narrow valley (on a sinusoidal trajectory a constant friction
    acts much like extra damping) with a local optimum on the bound, no Coulomb term, beside the
    interior one; a joint solve started from the nominal plate stops there, or before a small
    plate term has moved (its tolerance is on the whole cost, which the robot's residuals
    dominate)."""
    keys = {s.key for s in ev.problem.fitted}
    if not {"cie_nms_per_rad", "environment_coulomb_nm"} <= keys:
        return start
    profile = ev.plate_profile(start)
    cie0 = max(float(start["cie_nms_per_rad"]), PARAMETERS["cie"].scale)
    found = minimize_scalar(lambda c: profile(c)[0], bounds=(0.0, 4.0 * cie0),
                            method="bounded", options={"xatol": 1e-5 * cie0})
    cie = float(found.x)
    return {**start, "cie_nms_per_rad": cie, "environment_coulomb_nm": profile(cie)[1]}


def _held_intervals(ev: Evaluator, vals: Mapping[str, float], sol: Any,
                    fitted: Sequence[ParamSpec], flagged: Sequence[ParamSpec]
                    ) -> dict[str, dict[str, Any]]:
    """The intervals of ``ev``'s parameters (``fitted`` without the ``flagged`` ones, held)
    from the solve's last Jacobian at ``vals`` without the held columns (the kept parameters'
    scaled variables are the same in both evaluators: their initial values are)."""
    keep = [i for i, s in enumerate(fitted) if s not in flagged]
    J = np.asarray(sol.jac, dtype=float)[:, keep]
    groups: list[FloatArray] = []
    r = ev.residuals(vals, groups=groups)
    return intervals(ev, np.asarray(sol.x, dtype=float)[keep], J, r, np.concatenate(groups))


def confirm(result: FitResult, *, workers: int = 2, executor: Executor | None = None,
            progress: bool = False, started: Evaluator | None = None) -> FitResult:
    """``result`` with the PyBullet twin's confirmation at its optimum (:func:`_confirm`), in
    ``workers`` shards on ``executor`` (default: a local pool made for it). ``started``: a
    replay evaluator whose runs at the optimum were sent to ``executor`` already."""
    with _pool(workers, executor, result.problem) as executor, progress_bar(
            desc="identify: PyBullet confirmation", unit="log", show=progress) as bar:
        ev = replace(result.evaluator, executor=executor, workers=workers, progress=bar)
        confirmation = _confirm(ev, result.values, bar, started)
    return replace(result, confirmation=confirmation,
                   twin_runs=result.twin_runs + int(confirmation.get("twin_runs", 0)))


def _fit_loop(base: FitResult, max_nfev: int | None, *, workers: int,
              executor: Executor | None, progress: bool,
              solved: _StartReplays | None = None) -> tuple[FitResult, dict[str, Any]]:
    """A loop structure's fit from ``base``, the fit of its friction without the loop: the
    grid's profile (:func:`grid_search`), then the continuous parameters at its best point."""
    timed = with_load_cell_delay(base.problem)
    held = [k for k, e in base.entries().items() if not e["identifiable"]]
    costs, profiled = grid_search(timed, {**timed.initial, **base.values}, held=held)
    edges: KnifeEdges = []
    delay, average = lowest(list(costs), costs.__getitem__, what="the loop grid point of "
                            "lowest training cost", name=lambda k: f"delay {k[0]}, average {k[1]}",
                            edges=edges)
    looped = loop_problem(timed, delay, average)
    result = fit(looped, workers=workers, executor=executor, max_nfev=max_nfev,
                 progress=progress, confirm=False, start=profiled[(delay, average)],
                 solved=solved)
    return result, {"controller_delay_periods": delay, "velocity_average_samples": average,
                    "controller_period_s": looped.logs[0].params.controller_period_s,
                    "grid_cost": {f"{d},{n}": c for (d, n), c in costs.items()},
                    "knife_edges": edges}


def _candidate_task(problem: Problem, friction: tuple[str, ...], start: Mapping[str, float] | None,
                    base: FitResult | None, max_nfev: int | None
                    ) -> tuple[FitResult, dict[str, Any] | None, dict[str, Any]]:
    """A worker's task: one candidate's fit in this process, with its phase diagnostics. With
    ``base`` (the loop-free fit of its friction) a loop structure's (:func:`_fit_loop`), else
    the fit of ``friction`` from ``start``. The evaluator's cached runs are dropped before the
    result goes back (those the page needs are redone for the selected candidate)."""
    grid = None
    if base is not None:
        result, grid = _fit_loop(base, max_nfev, workers=1, executor=None, progress=False)
    else:
        specs = tuple(PARAMETERS[f] for f in friction)
        result = fit(with_specs(problem, specs), workers=1, executor=None, max_nfev=max_nfev,
                     confirm=False, start=start)
    diagnostics = phase_diagnostics(result)
    _drop_runs(result)
    return result, grid, diagnostics


def _drop_runs(result: FitResult) -> None:
    for cache in (result.evaluator.cache, result.evaluator.plate,
                  result.evaluator.plate_inputs):
        cache.clear()


def _fit_side_by_side(problem: Problem, structures: Sequence[Structure], executor: Executor,
                      max_nfev: int | None
                      ) -> tuple[dict[str, FitResult], dict[str, dict[str, Any]],
                                 dict[str, dict[str, Any]]]:
    """Every candidate's fit as a task of ``executor``, each started as soon as the fit it
    starts from is done: a friction structure from the richest simpler friction fit among the
    candidates (Stribeck, smooth, Dahl from Coulomb; Coulomb from the viscous fit), a loop
    structure from the fit of its friction without the loop (fitted too when it is no
    candidate). Returns the results, the loop grids and the phase diagnostics by name."""
    frictions = list(dict.fromkeys(st.friction for st in structures))

    def parent(f: tuple[str, ...]) -> tuple[str, ...] | None:
        simpler = [g for g in frictions if set(g) < set(f)]
        return max(simpler, key=len) if simpler else None

    continuous: dict[tuple[str, ...], FitResult] = {}
    results: dict[str, FitResult] = {}
    grids: dict[str, dict[str, Any]] = {}
    diagnostics: dict[tuple[str, ...] | str, dict[str, Any]] = {}
    running: dict[Future[Any], tuple[str, Any]] = {}
    waiting_f = list(frictions)
    waiting_l = [st for st in structures if st.loop]
    while waiting_f or waiting_l or running:
        for f in list(waiting_f):
            p = parent(f)
            if p is None or p in continuous:
                start = continuous[p].values if p is not None else None
                running[executor.submit(_candidate_task, problem, f, start, None,
                                        max_nfev)] = ("friction", f)
                waiting_f.remove(f)
        for st in list(waiting_l):
            if st.friction in continuous:
                running[executor.submit(_candidate_task, problem, st.friction, None,
                                        continuous[st.friction], max_nfev)] = ("loop", st)
                waiting_l.remove(st)
        done, _ = wait(list(running), return_when=FIRST_COMPLETED)
        for future in done:
            kind, what = running.pop(future)
            result, grid, diag = future.result()
            if kind == "friction":
                continuous[what] = result
                diagnostics[what] = diag
            else:
                results[what.name] = result
                grids[what.name] = grid
                diagnostics[what.name] = diag
    for st in structures:
        if not st.loop:
            results[st.name] = continuous[st.friction]
    named = {st.name: diagnostics[st.name if st.loop else st.friction] for st in structures}
    return {st.name: results[st.name] for st in structures}, grids, named


def fit_structures(
    problem: Problem,
    structures: Sequence[Structure],
    *,
    workers: int = 2,
    executor: Executor | None = None,
    max_nfev: int | None = None,
    progress: bool = False,
    selected: Callable[[FitResult], None] | None = None,
) -> FitResult:
    """Fit every candidate of ``structures`` on ``problem`` (its ``--params``), compare them and
    return the selected one's result, confirmed by the PyBullet twin, carrying the comparison
    (:mod:`rigtwin.pipeline.fit.structures`). Every fit's tasks run in ``workers`` shards on
    ``executor`` (default: one local pool made for them all). ``selected`` is called with the
    selected structure's result (its comparison, not yet its confirmation or its intervals
    across structures) before the confirmation starts: what needs only the fit can go on
    beside it."""
    with _pool(workers, executor, problem) as pool:
        return _fit_structures(problem, structures, workers=workers, executor=pool,
                               max_nfev=max_nfev, progress=progress, on_selected=selected)


SIDE_BY_SIDE = True
"""Whether several candidates on a pool are fitted side by side, one task each
(:func:`_fit_side_by_side`), rather than one after the other in this process."""


def _fit_structures(problem: Problem, structures: Sequence[Structure], *, workers: int,
                    executor: Executor | None, max_nfev: int | None, progress: bool,
                    on_selected: Callable[[FitResult], None] | None = None) -> FitResult:
    started_at = time.perf_counter()
    grid_edges: KnifeEdges = []
    results: dict[str, FitResult] = {}
    grids: dict[str, dict[str, Any]] = {}
    continuous: dict[tuple[str, ...], FitResult] = {}

    # one candidate is the one confirmed: its replays start as soon as its solver stops
    early = _StartReplays(None) if len(structures) == 1 else None
    diagnostics: dict[str, dict[str, Any]] = {}
    if SIDE_BY_SIDE and early is None and executor is not None and workers > 1:
        # several candidates on a pool: each candidate's fit is one task, in a worker's own
        # numpy batch, the candidates side by side (a fit's batch runs in one process)
        results, grids, diagnostics = _fit_side_by_side(problem, structures, executor,
                                                        max_nfev)
        results = {name: replace(r, workers=workers) for name, r in results.items()}
        structures = [st for st in structures if st.name in results]

    def fit_friction(friction: tuple[str, ...], solved: _StartReplays | None = None
                     ) -> FitResult:
        if friction not in continuous:
            # warm start from the richest simpler fit done (Stribeck from Coulomb): from no
            # friction at all, the hump and its velocity have no gradient
            simpler = [continuous[f] for f in continuous if set(f) < set(friction)]
            start = max(simpler, key=lambda r: len(r.problem.fitted)).values if simpler else None
            specs = tuple(PARAMETERS[f] for f in friction)
            continuous[friction] = fit(with_specs(problem, specs), workers=workers,
                                       executor=executor, max_nfev=max_nfev,
                                       progress=progress, confirm=False, start=start,
                                       solved=solved)
        return continuous[friction]

    for st in structures:
        if st.name in results:
            continue
        if not st.loop:
            results[st.name] = fit_friction(st.friction, early)
            continue
        base = fit_friction(st.friction)
        results[st.name], grids[st.name] = _fit_loop(base, max_nfev, workers=workers,
                                                     executor=executor, progress=progress,
                                                     solved=early)
    for name, grid in grids.items():  # the loop grid points chosen within a hair of another
        grid_edges.extend({**edge, "decision": f"{name}: {edge['decision']}"}
                          for edge in grid.pop("knife_edges", []))
    comparison = compare(results, seed=problem.seed)
    edges: KnifeEdges = list(comparison.pop("knife_edges"))
    edges.extend(grid_edges)
    entries: dict[str, dict[str, Any]] = {}
    bic: dict[str, float] = {}
    for st in structures:
        res = results[st.name]
        crit = criterion(res, 2 if st.loop else 0)
        bic[st.name] = crit["bic"]
        entries[st.name] = structure_entry(st, res, crit, grids.get(st.name),
                                           comparison["versus_best"].get(st.name),
                                           comparison["mean_score"][st.name])
        entries[st.name]["diagnostics"] = (diagnostics[st.name] if st.name in diagnostics
                                           else phase_diagnostics(res))
    selected = select(structures, comparison, bic, edges)
    requested = [s.key for s in problem.specs]
    # without held-out collisions every candidate counts as within noise, and they always
    # disagree somewhere: nothing to undecide between
    undecided = disagreement({n: r.entries() for n, r in results.items()},
                             comparison["candidates"], requested, edges
                             ) if comparison["n_held_out"] else {}
    if undecided:
        selected = comparison["best"]
    if on_selected is not None:
        on_selected(replace(results[selected], structures=entries, selected=selected))
    started = _early(early)
    res = results[selected]
    if (started is None and executor is not None and workers > 1 and res.evaluator.batched):
        # the confirmation's replays run in the workers while this process refits the subsets
        started = _twin(replace(res.evaluator, executor=executor, workers=workers), None)
        started.start([res.values])
    refits = subset_refits(res)
    chosen = confirm(res, workers=workers, executor=executor, progress=progress,
                     started=started)
    widened = across_structures(selected, {**{n: r.entries() for n, r in results.items()},
                                          selected: chosen.entries()},
                                comparison["candidates"],
                                {s.key: s for s in chosen.problem.fitted}, edges=edges)
    subsets = {split: {"sides": list(sides), "logs": {side: logs for side, (logs, _e) in
                                                      sides.items()},
                       "parameters": subset_disagreement(
                           split, {side: e for side, (_l, e) in sides.items()}, requested,
                           edges)}
               for split, sides in refits.items()}
    ev = chosen.evaluator
    before = (collision_scores(ev, ev.problem.initial, held_out=True)
              if ev.problem.n_holdout else [])
    judged = verdict(validation=chosen.validation, confirmation=chosen.confirmation,
                     diagnostics=entries[selected]["diagnostics"], subsets=subsets,
                     keys=requested, before=before, undecided=undecided, seed=problem.seed)
    edges.extend(judged["knife_edges"])
    if not judged["adequate"]:
        every = {n: r.entries() for n, r in results.items()}
        flat = {f"{split}: {side}": e for split, sides in refits.items()
                for side, (_l, e) in sides.items()}
        widened = widen(widened, every, flat,
                        {s.key: s.lower for s in chosen.problem.fitted})
    judged["interval_rule"] = WIDEN_RULE
    selection = {**{k: v for k, v in comparison.items() if k != "versus_best"},
                 "interval_rule": INTERVAL_RULE, "undecided": undecided or None,
                 "undecided_rule": UNDECIDED_RULE}
    if undecided:
        names = sorted({n for row in undecided.values() for n in row["values"]})
        selection["undecided_note"] = (
            "the data cannot choose between " + ", ".join(names) + ": they are within noise "
            "of each other on the held-out collisions and disagree on "
            + ", ".join(undecided) + " beyond their intervals; " + selected
            + " (the best-scoring) is reported, with the interval over them all")
    return replace(chosen, structures=entries, selected=selected,
                   parameters={k: widened[k] for k in chosen.parameters},
                   nuisance={k: widened[k] for k in chosen.nuisance},
                   selection=selection, adequacy=judged, knife_edges=edges,
                   seconds=time.perf_counter() - started_at)


def campaign_halves(logs: Sequence[Any]) -> dict[str, dict[str, list[Any]]]:
    """How :func:`subset_refits` cuts a campaign in two, per split that has logs on both sides:
    hyperbolic against constant-damping logs, and the lower against the higher η (the logs at
    or below the median η against those above)."""
    out: dict[str, dict[str, list[Any]]] = {}
    hyper = [log for log in logs if log.condition[0] == "hyperbolic"]
    const = [log for log in logs if log.condition[0] != "hyperbolic"]
    if hyper and const:
        out["hyperbolic against constant damping"] = {"hyperbolic": hyper, "constant": const}
    etas = sorted({float(log.condition[1]) for log in logs})
    if len(etas) > 1:
        cut = etas[(len(etas) - 1) // 2]
        low = [log for log in logs if float(log.condition[1]) <= cut]
        high = [log for log in logs if float(log.condition[1]) > cut]
        out["lower against higher η"] = {f"η ≤ {cut:g}": low, f"η > {cut:g}": high}
    return out


def subset_refits(result: FitResult, *, max_nfev: int = SUBSET_NFEV
                  ) -> dict[str, dict[str, tuple[list[str], dict[str, dict[str, Any]]]]]:
    """``result``'s structure refitted on each side of each split of the campaign
    (:func:`campaign_halves`): from its optimum, ``max_nfev`` evaluations of the batched fit in
    this process, parameters it could not identify held as it held them. Per split and side:
    the side's log names and its parameter entries (values, intervals). None for a fit on
    replays (``--model physical``)."""
    base = result.evaluator.problem
    out: dict[str, dict[str, tuple[list[str], dict[str, dict[str, Any]]]]] = {}
    if not result.evaluator.batched:
        # a fit on replays (--model physical) would refit on ODE runs of every window: not
        # cheap evidence any more
        return out
    for split, sides in campaign_halves(base.logs).items():
        out[split] = {}
        for side, logs in sides.items():
            # held parameters stay where the fit held them (the evaluator fills what it does
            # not fit from ``initial``)
            sub = replace(base, logs=tuple(logs), initial={**base.initial, **result.values})
            ev = Evaluator(problem=sub, executor=None, workers=1)
            try:
                _sol, _vals, parameters, _r = _solve(ev, result.values, max_nfev, 1e-4, 1e-4)
            except (np.linalg.LinAlgError, ValueError):
                continue
            out[split][side] = ([log.name for log in logs], parameters)
        if len(out[split]) < 2:
            del out[split]
    return out


def identify(
    dataset: Path,
    out: Path | None = None,
    *,
    params: str | Sequence[str] = DEFAULT_PARAMS,
    nuisance: str | Sequence[str] = DEFAULT_NUISANCE,
    structure: str = "auto",
    holdout: float = 0.2,
    logs: Sequence[str] = (),
    workers: int = 2,
    cluster: str | None = None,
    seed: int = 0,
    model: str = "twin",
    max_nfev: int | None = None,
    progress: bool = False,
    page: bool = True,
    holdout_conditions: str | None = None,
) -> FitResult:
    """Read ``dataset``, fit every ``structure`` candidate and return the selected one's result;
    its outputs (and the comparison) are written to ``out`` when one is given.

    The tasks run in a local pool of ``workers`` processes, or with ``cluster`` (a Dask
    scheduler's address) on that cluster's workers, as many shards as it has threads.
    ``holdout_conditions`` leaves whole conditions out of the fit and checks the identified
    twin's predictions of them (:mod:`rigtwin.pipeline.fit.holdout`); the result carries the
    identified variation and the twin's structural misfit on the conditions it was fitted to
    either way (``result.predictive``)."""
    specs = parse_params(params)
    candidates = parse_structures(structure)
    nuisance_specs = parse_nuisance(nuisance, specs)
    selectors = parse_holdout_conditions(holdout_conditions) if holdout_conditions else ()
    held: list[LogRecord] = []
    trained: list[LogRecord] = []

    def problem_of(dataset: Path) -> Problem:
        kept, held[:] = split_conditions(read_logs(dataset), selectors, where=str(dataset))
        trained[:] = kept
        return build_problem(kept, specs=specs, nuisance=nuisance_specs,
                             holdout=holdout, seed=seed, model=model, logs=logs,
                             dataset=str(dataset))

    def predictive(result: FitResult, executor: Executor | None, n: int) -> FitResult:
        with progress_bar(desc="identify: variation and held-out conditions", unit="series",
                          show=progress) as bar:
            return attach(result, held=held, selectors=selectors, executor=executor,
                          workers=n, seed=seed, tick=bar.update, trained=trained)


    if out is not None:  # a folder not ours is refused before the fit, not after it
        check_output(Path(out), "identify", inputs=[Path(dataset)])
    if cluster is not None:
        problem = problem_of(Path(dataset))
        with dask_executor(cluster) as (executor, threads):
            result = fit_structures(problem, candidates, workers=threads, executor=executor,
                                    max_nfev=max_nfev, progress=progress)
            result = predictive(result, executor, threads)
        if out is not None:  # the figures are drawn here: a cluster's workers have other disks
            with owned_output(Path(out), "identify", inputs=[Path(dataset)]) as folder:
                write_outputs(result, folder, page=page)
        return result
    # the outputs go to a new folder swapped in for the old one whole (the pool, which draws
    # figures into it, is shut down first): never a new identified.toml beside an old page
    with (_staged(out, dataset) as stage, _pool_started_early(workers) as (pool, read)):
        problem = problem_of(Path(dataset))
        read(problem)
        figures: list[Figures] = []

        def draw(chosen: FitResult) -> None:
            # the page's figures need only the fit: the same workers draw them while they run
            # the PyBullet confirmation
            if stage is not None and page and pool is not None:
                figures.append(draw_figures(chosen, stage, pool))

        result = fit_structures(problem, candidates, workers=workers, executor=pool,
                                max_nfev=max_nfev, progress=progress, selected=draw)
        result = predictive(result, pool, workers)
        if stage is not None:
            write_outputs(result, stage, page=page, executor=pool,
                          figures=figures[0] if figures else None)
    return result


@contextlib.contextmanager
def _staged(out: Path | None, dataset: Path) -> Iterator[Path | None]:
    """The folder to write identify's outputs into, swapped in for ``out`` at the end
    (:func:`~rigtwin.pipeline.storage.outputs.owned_output`); ``None`` without ``out``."""
    if out is None:
        yield None
        return
    with owned_output(Path(out), "identify", inputs=[Path(dataset)], checked=True) as stage:
        yield stage
