"""The identification's evaluator: residuals and Jacobian of a parameter vector, and its workers.

An evaluation runs the robot side of every collision window in one numpy batch
(:mod:`rigtwin.pipeline.fit.batch`; ``inner="batch"``, the default for the twin model) or replays
every log (:func:`rigtwin.pipeline.fit.driver.replay_run`, in a process pool across logs;
``inner="replay"``, the confirmation and the ODE model), cached by the robot-side values,
solves the environment's linear model (:func:`rigtwin.twin.environment.environment_response`)
and compares both with the log through the load-cell model ``F_log(t) = gain·F(t − delay) +
offset``. Residuals on θr, F (each collision window) and θe (the whole log) are divided by each
log's noise level. The Jacobian is by forward differences; a Jacobian's robot-side runs go in one
batch (to the pool, or into one numpy batch).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from rigtwin.pipeline.analysis.align import CollisionWindow
from rigtwin.pipeline.fit.batch import batch_log_outputs
from rigtwin.pipeline.fit.driver import replay_run
from rigtwin.pipeline.fit.parameters import ROBOT_KEYS, ParamSpec, rig_overrides
from rigtwin.pipeline.fit.problem import LogData, Problem
from rigtwin.pipeline.pool import process_pool
from rigtwin.twin.damping import DampingProfile
from rigtwin.twin.environment import environment_response
from rigtwin.twin.params import RigParams
from rigtwin.twin.pybullet_twin import PyBulletTwin
from rigtwin.twin.signals import Signals

__all__ = ["EPS_SHIFT", "Evaluator", "TracePoint", "start_workers"]

FloatArray = npt.NDArray[np.float64]

EPS_SHIFT = "contact_offset_shift_rad"
"""Pseudo-parameter: every window's contact offset ε moved by this much (for the sensitivity of
the fit to the alignment, :func:`rigtwin.pipeline.fit.intervals.alignment_covariance`)."""



@dataclass(frozen=True, kw_only=True, eq=False)
class _LogTask:
    params: RigParams
    profile: DampingProfile
    signals: Signals
    windows: tuple[CollisionWindow, ...]
    delay_s: float
    offset_n: float
    sample_rate_hz: float


_TASKS: dict[int, _LogTask] = {}
_MODEL: list[str] = ["twin"]
_SIMULATOR: list[Any] = [None]


def _init_worker(tasks: dict[int, _LogTask], model: str) -> None:
    _TASKS.clear()
    _TASKS.update(tasks)
    _MODEL[0] = model
    _SIMULATOR[0] = None
    if model == "twin":  # one PyBullet rig per worker, reset for every replay
        _SIMULATOR[0] = PyBulletTwin(reuse=True)


def _simulate_log(job: tuple[int, tuple[tuple[str, float], ...]]) -> FloatArray:
    """Worker: one twin replay of a log (``rigtwin.pipeline.fit.driver.replay_run``) from its first
    window's start to its last one's end, with the robot-side values ``job[1]``: an array ``(3, n)``
    of θr, θ̇r and F on the log's samples up to the last window's end."""
    index, values = job
    task = _TASKS[index]
    given = dict(values)
    overrides = rig_overrides(given)
    params = task.params.with_overrides(**overrides) if overrides else task.params
    start, last = task.windows[0].index, task.windows[-1]
    stop = last.index + len(last.t_s)
    sig, _ = replay_run(task.signals, task.windows, params, task.profile,
                        delay_s=given.get("load_cell_delay_s", task.delay_s),
                        offset_n=task.offset_n, shift_rad=given.get(EPS_SHIFT, 0.0),
                        start=start, stop=stop, model=_MODEL[0],
                        sample_rate_hz=task.sample_rate_hz, simulator=_SIMULATOR[0])
    out = np.full((3, stop), np.nan)  # before the first window: not simulated
    n = stop - start
    out[:, start:] = np.vstack([sig.theta_r_rad[:n], sig.omega_r_rad_s[:n], sig.force_n[:n]])
    return out


# ---------------------------------------------------------------- the evaluator


@dataclass(kw_only=True)
class TracePoint:
    evaluation: int
    cost: float
    values: dict[str, float]


@dataclass(kw_only=True)
class Evaluator:
    """Residuals of a parameter vector; caches the twin's window runs by robot-side values."""

    problem: Problem
    executor: Executor | None
    progress: tqdm[Any] | None = None
    """Counts the twin replays (and shows the cost) when given."""
    cache: OrderedDict[tuple[Any, ...], FloatArray] = field(default_factory=OrderedDict)
    trace: list[TracePoint] = field(default_factory=list)
    twin_runs: int = 0
    batch_runs: int = 0
    """Log evaluations done by the batched robot side (:mod:`rigtwin.pipeline.fit.batch`)."""
    which: str = "train"
    inner: str = "batch"
    """``"batch"``: the robot side of the twin model by the numpy batch of every window
    (:mod:`rigtwin.pipeline.fit.batch`); ``"replay"``: PyBullet (or ODE) replays of each log."""
    env_cache: dict[tuple[float, ...], FloatArray] = field(default_factory=dict)
    """The plate's linear model per log by ``(log, delay, gain, offset, cie)``; evaluators of
    one problem's loop variants may share it (the loop is on the robot side)."""

    def __post_init__(self) -> None:
        self.scales = np.array([self._scale(s) for s in self.problem.fitted])

    @property
    def batched(self) -> bool:
        """Whether the robot side runs in the numpy batch (the twin model only)."""
        return self.inner == "batch" and self.problem.model == "twin"

    def _scale(self, spec: ParamSpec) -> float:
        value = abs(self.problem.initial[spec.key])
        return value if value > 1e-12 else spec.scale

    # x (scaled) ↔ values
    def values(self, x: FloatArray) -> dict[str, float]:
        vals = dict(self.problem.initial)
        for spec, xi, s in zip(self.problem.fitted, x, self.scales, strict=True):
            vals[spec.key] = float(xi * s)
        return vals

    def x_of(self, values: Mapping[str, float]) -> FloatArray:
        return np.array([values[s.key] / sc for s, sc in zip(self.problem.fitted, self.scales,
                                                               strict=True)])

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        lo = np.array([s.lower for s in self.problem.fitted]) / self.scales
        hi = np.array([s.upper for s in self.problem.fitted]) / self.scales
        return lo, hi

    # robot side
    def _robot_values(self, vals: Mapping[str, float]) -> tuple[tuple[str, float], ...]:
        # held parameters too (a refit holds what the data cannot determine): the Stribeck
        # hump needs its velocity whether that is fitted or held
        out = tuple((k, float(vals[k])) for k in ROBOT_KEYS if k in vals
                    and k in self.problem.initial)
        if EPS_SHIFT in vals:
            out += ((EPS_SHIFT, float(vals[EPS_SHIFT])),)
        return out

    def prefetch(self, all_vals: Sequence[Mapping[str, float]], *,
                 only: int | None = None) -> None:
        """Run (in the pool, all at once) the twin replays missing from the cache."""
        jobs: list[tuple[int, tuple[tuple[str, float], ...]]] = []
        for vals in all_vals:
            rv = self._robot_values(vals)
            for log in self.problem.logs:
                if only is not None and log.index != only:
                    continue
                job = (log.index, rv)
                if job not in self.cache and job not in jobs:
                    jobs.append(job)
        if not jobs:
            return
        if self.batched:
            results = batch_log_outputs({log.index: log for log in self.problem.logs}, jobs)
            self.batch_runs += len(jobs)
        elif self.executor is None:
            results = [_simulate_log(job) for job in jobs]
            self.twin_runs += len(jobs)
        else:
            results = list(self.executor.map(_simulate_log, jobs))
            self.twin_runs += len(jobs)
        for job, res in zip(jobs, results, strict=True):
            self.cache[job] = res
        limit = 2 * len(self.problem.logs) * (len(self.problem.fitted) + 2)
        pinned = self._robot_values(self.problem.initial)  # the "before" of the fit page
        for key in list(self.cache):
            if len(self.cache) <= limit:
                break
            if key[1] != pinned:
                del self.cache[key]
        if self.progress is not None:
            self.progress.update(len(jobs))

    def robot_outputs(self, log: LogData, vals: Mapping[str, float], *,
                      held_out: bool = False) -> list[FloatArray]:
        """The twin's ``(θr, θ̇r, F)`` of the log's training (or held-out) windows."""
        key = (log.index, self._robot_values(vals))
        if key not in self.cache:
            self.prefetch([vals], only=log.index)
        self.cache.move_to_end(key)
        whole = self.cache[key]
        return [whole[:, w.index:w.index + len(w.t_s)] for w in self.selected(
            log, held_out=held_out)]

    def selected(self, log: LogData, *, held_out: bool) -> list[CollisionWindow]:
        return [w for w, tr in zip(log.windows, log.train, strict=True) if tr != held_out]

    # the sensor model
    def sensor(self, log: LogData, vals: Mapping[str, float]) -> tuple[float, float, float]:
        delay = vals.get("load_cell_delay_s", log.delay_s)
        gain = vals.get("force_gain", 1.0)
        offset = vals.get("force_offset_n", log.force_offset_n)
        return delay, gain, offset

    def predicted_force(self, w: CollisionWindow, f_true: FloatArray, log: LogData,
                        vals: Mapping[str, float]) -> FloatArray:
        delay, gain, offset = self.sensor(log, vals)
        shifted = np.interp(w.t_s - delay, w.t_s, f_true, left=f_true[0], right=f_true[-1])
        return np.asarray(gain * shifted + offset, dtype=float)

    def environment(self, log: LogData, vals: Mapping[str, float]) -> FloatArray:
        delay, gain, offset = self.sensor(log, vals)
        cie = vals.get("cie_nms_per_rad", log.params.cie_nms_per_rad)
        key = (log.index, delay, gain, offset, cie)  # a robot-side column leaves it as it was
        if key not in self.env_cache:
            if len(self.env_cache) >= 8 * len(self.problem.logs):
                self.env_cache.clear()
            self.env_cache[key] = self._environment(log, delay, gain, offset, cie)
        return self.env_cache[key]

    def _environment(self, log: LogData, delay: float, gain: float, offset: float,
                     cie: float) -> FloatArray:
        sig = log.signals
        f = np.nan_to_num(sig.force_n - offset) / gain
        f = np.interp(sig.t_s + delay, sig.t_s, f)
        params = log.params
        return environment_response(sig.t_s, f, params, cie_nms_per_rad=cie,
                                    initial=(float(sig.theta_e_rad[0]),
                                             float(sig.omega_e_rad_s[0])))

    # residuals
    def residuals(self, vals: Mapping[str, float], *, held_out: bool = False,
                  groups: list[FloatArray] | None = None) -> FloatArray:
        # every log's replay in one batch: robot_outputs alone would run them one at a time
        self.prefetch([vals])
        parts: list[FloatArray] = []
        gid = 0
        for log in self.problem.logs:
            outs = self.robot_outputs(log, vals, held_out=held_out)
            nz = log.noise
            outs_iter = iter(outs)
            for w, tr in zip(log.windows, log.train, strict=True):
                gid += 1
                if tr == held_out:
                    continue
                out = next(outs_iter)
                r_th = (out[0] - w.theta_r_rad) / nz.theta_r_rad
                f_pred = self.predicted_force(w, out[2], log, vals)
                r_f = np.nan_to_num((f_pred - w.force_n) / nz.force_n)
                parts += [r_th, r_f]
                if groups is not None:
                    groups += [np.full(len(r_th) + len(r_f), gid, dtype=float)]
            mask = log.cycle_mask(held_out=held_out)
            theta_e = self.environment(log, vals)
            r_e = np.nan_to_num((theta_e - log.signals.theta_e_rad) / nz.theta_e_rad)[mask]
            parts.append(r_e)
            if groups is not None:
                groups.append(self._env_groups(log, mask, gid - len(log.windows)))
        return np.concatenate(parts) if parts else np.zeros(0)

    def _env_groups(self, log: LogData, mask: npt.NDArray[np.bool_], first: int) -> FloatArray:
        t = log.signals.t_s
        half = 0.5 / log.params.trajectory.frequency_hz
        g = np.full(len(t), -(log.index + 1.0))
        for j, w in enumerate(log.windows):
            g[(t >= w.t_on_s - half) & (t < w.t_on_s + half)] = first + j + 1
        return np.asarray(g[mask], dtype=float)

    def fun(self, x: FloatArray) -> FloatArray:
        vals = self.values(x)
        r = self.residuals(vals)
        cost = 0.5 * float(r @ r)
        self.trace.append(TracePoint(evaluation=len(self.trace) + 1, cost=cost, values=vals))
        if self.progress is not None:
            self.progress.set_postfix(cost=f"{cost:.4g}", refresh=False)
        return r

    def jac_fd(self, x: FloatArray, columns: Sequence[int] | None = None) -> FloatArray:
        """Forward differences at ``x`` (all ``columns`` by default), the twin runs of every
        robot-side column in one batch."""
        _lo, hi = self.bounds()
        cols_wanted = list(range(len(x))) if columns is None else list(columns)
        steps, perturbed = [], []
        for i in cols_wanted:
            h = 1e-3 * max(abs(x[i]), 1.0)
            if x[i] + h > hi[i]:
                h = -h
            xp = x.copy()
            xp[i] += h
            steps.append(h)
            perturbed.append(self.values(xp))
        base = self.values(x)
        self.prefetch([base, *perturbed])
        r0 = self.residuals(base)
        J = np.zeros((len(r0), len(x)))
        for i, v, h in zip(cols_wanted, perturbed, steps, strict=True):
            J[:, i] = (self.residuals(v) - r0) / h
        return J

    def jac(self, x: FloatArray, *_: Any) -> FloatArray:
        """The solver's Jacobian: forward differences (:meth:`jac_fd`). (Broyden updates of the
        robot columns were tried: they stall the trust region short of the optimum.)"""
        return self.jac_fd(x)


def _tasks(problem: Problem) -> dict[int, _LogTask]:
    return {log.index: _LogTask(params=log.params, profile=log.profile, signals=log.signals,
                                windows=log.windows, delay_s=log.delay_s,
                                offset_n=log.force_offset_n,
                                sample_rate_hz=log.sample_rate_hz)
            for log in problem.logs}


def start_workers(problem: Problem, workers: int) -> Executor | None:
    """The pool the twin replays of ``problem`` run in (``None``: in this process, ready)."""
    if workers <= 1:
        _init_worker(_tasks(problem), problem.model)
        return None
    return process_pool(workers, preload=(__name__,), initializer=_init_worker,
                        initargs=(_tasks(problem), problem.model))
