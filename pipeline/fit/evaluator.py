"""The identification's evaluator: residuals and Jacobian of a parameter vector, and its workers.

An evaluation runs the robot side of every collision window, each from the recorded state at its
first sample: in one numpy batch (:mod:`rigtwin.pipeline.fit.batch`; ``inner="batch"``, the
default for the twin model) or by one replay per window
(:func:`rigtwin.pipeline.fit.driver.replay_window`; ``inner="replay"``, the PyBullet
confirmation and the ODE model). The windows are the unit of work: the ones an evaluation needs
are cut into balanced shards (:func:`rigtwin.pipeline.fit.shards.split`), one task per worker of
the executor (the local pool, or a Dask cluster), so one long log keeps every worker busy; a
worker receives only its shard's windows. The numpy batch stays in this process unless asked
(:data:`BATCH_SHARD_MIN_RUNS`): shipping its windows costs about what it saves.
Results are cached by the robot-side values; the evaluator then solves the environment's linear
model (:func:`rigtwin.twin.environment.environment_response`) and compares both with the log
through the load-cell model ``F_log(t) = gain·F(t − delay) + offset``. Residuals on θr, F (each
collision window) and θe (the whole log) are divided by each log's noise level. The Jacobian is
by forward differences; a Jacobian's robot-side runs go in one batch of tasks.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, Future
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from rigtwin.pipeline.analysis.align import CollisionWindow
from rigtwin.pipeline.fit.batch import batch_outputs
from rigtwin.pipeline.fit.driver import replay_window, twin_step
from rigtwin.pipeline.fit.parameters import ROBOT_KEYS, ParamSpec, rig_overrides
from rigtwin.pipeline.fit.problem import LogData, Problem, WindowSamples, cycle_bounds
from rigtwin.pipeline.fit.shards import EPS_SHIFT, Item, Values, shard_of, split
from rigtwin.pipeline.pool import process_pool
from rigtwin.pipeline.testhook import pause_point
from rigtwin.twin.actuator import MotorFriction
from rigtwin.twin.environment import PlateInput, plate_friction
from rigtwin.twin.params import RigParams
from rigtwin.twin.pybullet_twin import PyBulletTwin, shared_rig

__all__ = ["BATCH_SHARD_MIN_RUNS", "EPS_SHIFT", "REPLAY_TASKS_PER_WORKER", "TASKS_SUBMITTED",
           "Evaluator", "TracePoint", "run_shards", "start_pool", "warm_pool"]

FloatArray = npt.NDArray[np.float64]

TASKS_SUBMITTED = "identify-tasks-submitted"
"""The test hook's point (:func:`rigtwin.pipeline.storage.atomic.pause_point`) once an
evaluation's tasks are with the workers: where a kill test stops the command."""

BATCH_SHARD_MIN_RUNS: int | None = None
"""Window runs (windows × parameter vectors) from which the numpy batch is sharded across the
workers too; ``None``: never, the default, because on a local pool it does not pay. Measured on
one log of 600 collisions with 2 workers: a Jacobian's batch (5 parameter vectors, 3 000 window
runs) took 1.3 s in this process against 1.8–2.3 s in two shards, and the whole ``rigtwin
identify --structure viscous`` 35–52 s against 55–59 s with the batch sharded from 2 000 runs:
shipping every window to the workers and the outputs back costs about what the batch itself
does. The replays, each window a PyBullet or ODE run, always go to the workers."""


REPLAY_TASKS_PER_WORKER = 4
"""Tasks a replay evaluation is cut into per worker: the workers draw the fit page's figures
meanwhile, of unequal lengths, and smaller tasks let the pool's queue even them out."""


def run_shards(inner: str, model: str, items: Sequence[Item]) -> list[list[FloatArray]]:
    """The task a worker runs: per ``(shard, values)`` item, each window's ``(3, n)`` array of
    the twin's θr [rad], θ̇r [rad/s] and F [N] on the window's samples.

    ``inner="batch"``: every window of every item in one numpy batch; ``inner="replay"``: one
    ``model`` run per window (``"twin"``: PyBullet, on this process's reused rig;
    ``"physical"``: the ODE)."""
    if inner == "batch":
        return batch_outputs(items)
    if model != "twin":
        return _replays(model, items, None)
    # the reused rig is this process's: tasks in threads of one process (a Dask worker's) take
    # turns on it
    with _RIG_LOCK:
        return _replays(model, items, PyBulletTwin(reuse=True))


_RIG_LOCK = threading.Lock()


def _replays(model: str, items: Sequence[Item], simulator: Any) -> list[list[FloatArray]]:
    out: list[list[FloatArray]] = []
    for shard, values in items:
        given = dict(values)
        overrides = rig_overrides(given)
        params = shard.params.with_overrides(**overrides) if overrides else shard.params
        runs = []
        for w, start in zip(shard.windows, shard.starts, strict=True):
            sig = replay_window(w, start, params, shard.profile,
                                delay_s=given.get("load_cell_delay_s", shard.delay_s),
                                offset_n=shard.offset_n, shift_rad=given.get(EPS_SHIFT, 0.0),
                                model=model, sample_rate_hz=shard.sample_rate_hz,
                                simulator=simulator)
            n = len(w.t_s)
            runs.append(np.vstack([sig.theta_r_rad[:n], sig.omega_r_rad_s[:n],
                                   sig.force_n[:n]]))
        out.append(runs)
    return out


def _delayed(t_s: FloatArray, f: FloatArray, delay_s: float) -> FloatArray:
    """``f(t − delay)`` on a window's times, held at its first and last values past its ends:
    the force the load cell reads ``delay_s`` after the contact makes it."""
    return np.asarray(np.interp(t_s - delay_s, t_s, f, left=f[0], right=f[-1]), dtype=float)


def _finite(a: FloatArray) -> FloatArray:
    """``np.nan_to_num(a)``, without its cost when every value is finite (nearly always)."""
    return a if np.isfinite(a).all() else np.nan_to_num(a)


# ---------------------------------------------------------------- the evaluator


class _Started:
    """Runs sent to the executor in shards: each job's per-window outputs, once its tasks are
    done (collected once)."""

    def __init__(self, jobs: Sequence[tuple[int, Values]], tasks: Sequence[Sequence[Item]],
                 futures: Sequence[Future[list[list[FloatArray]]]]) -> None:
        self._jobs, self._tasks, self._futures = list(jobs), list(tasks), list(futures)
        self._result: list[list[FloatArray]] | None = None

    def result(self) -> list[list[FloatArray]]:
        if self._result is None:
            out: list[list[FloatArray]] = [[] for _ in self._jobs]
            # the tasks cut the jobs in order: job j's windows are the items naming it, in turn
            order = {(i, rv): j for j, (i, rv) in enumerate(self._jobs)}
            for task, future in zip(self._tasks, self._futures, strict=True):
                for (shard, rv), windows in zip(task, future.result(), strict=True):
                    out[order[(shard.log, rv)]].extend(windows)
            self._result = out
        return self._result

    def cancel(self) -> None:
        for future in self._futures:
            future.cancel()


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
    """Where the tasks run (``None``: in this process); a ``concurrent.futures`` executor such
    as the local pool (:func:`start_pool`) or a Dask client's."""
    workers: int = 1
    """How many tasks the executor runs at once: an evaluation is cut into that many shards."""
    shard_min_runs: int | None = BATCH_SHARD_MIN_RUNS
    """Window runs from which the numpy batch goes to the executor too (``None``: never)."""
    progress: tqdm[Any] | None = None
    """Counts the twin replays (and shows the cost) when given."""
    cache: OrderedDict[tuple[Any, ...], list[FloatArray]] = field(default_factory=OrderedDict)
    """Per ``(log index, robot values)``: each window's ``(3, n)`` θr, θ̇r, F."""
    plate: OrderedDict[tuple[Any, ...], FloatArray] = field(default_factory=OrderedDict)
    """Per ``(log index, delay, gain, offset, cie)``: the plate's θe over the log, for the last
    few such values; evaluators of one problem's loop variants may share it (the loop is on the
    robot side)."""
    plate_inputs: OrderedDict[tuple[Any, ...], PlateInput] = field(default_factory=OrderedDict)
    """Per ``(log index, delay, gain, offset)``: the plate's input torque over the log (a
    ``cie`` column of a Jacobian changes only the filter)."""
    trace: list[TracePoint] = field(default_factory=list)
    twin_runs: int = 0
    batch_runs: int = 0
    """Log evaluations done by the batched robot side (:mod:`rigtwin.pipeline.fit.batch`)."""
    tasks: int = 0
    """Tasks sent to the executor."""
    pending: dict[tuple[Any, ...], tuple[_Started, int]] = field(default_factory=dict)
    """Runs sent by :meth:`start` and not yet collected: their batch and place in it."""
    which: str = "train"
    inner: str = "batch"
    """``"batch"``: the robot side of the twin model by the numpy batch of every window
    (:mod:`rigtwin.pipeline.fit.batch`); ``"replay"``: a PyBullet (or ODE) replay of each
    window."""

    def __post_init__(self) -> None:
        self.scales = np.array([self._scale(s) for s in self.problem.fitted])
        self._logs = {log.index: log for log in self.problem.logs}
        self._plate_residual: OrderedDict[tuple[Any, ...], FloatArray] = OrderedDict()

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
    def _robot_values(self, vals: Mapping[str, float]) -> Values:
        # held parameters too (a refit holds what the data cannot determine): the Stribeck
        # hump needs its velocity whether that is fitted or held
        out = tuple((k, float(vals[k])) for k in ROBOT_KEYS if k in vals
                    and k in self.problem.initial)
        if EPS_SHIFT in vals:
            out += ((EPS_SHIFT, float(vals[EPS_SHIFT])),)
        return out

    def _missing(self, all_vals: Sequence[Mapping[str, float]], only: int | None
                 ) -> list[tuple[int, Values]]:
        """The ``(log index, robot values)`` runs of ``all_vals`` not in the cache, in order."""
        jobs: list[tuple[int, Values]] = []
        for vals in all_vals:
            rv = self._robot_values(vals)
            for log in self.problem.logs:
                if only is not None and log.index != only:
                    continue
                job = (log.index, rv)
                if job not in self.cache and job not in jobs:
                    jobs.append(job)
        return jobs

    def start(self, all_vals: Sequence[Mapping[str, float]]) -> None:
        """Send the runs of ``all_vals`` missing from the cache to the executor's workers now,
        without waiting for them: the next :meth:`prefetch` that needs them collects them. What
        would run in this process (no executor, one worker, a small numpy batch) waits for that
        prefetch instead."""
        jobs = [job for job in self._missing(all_vals, None) if job not in self.pending]
        if not jobs or self._local(jobs):
            return
        started = self._submit(jobs)
        for position, job in enumerate(jobs):
            self.pending[job] = (started, position)

    def prefetch(self, all_vals: Sequence[Mapping[str, float]], *,
                 only: int | None = None) -> None:
        """Run (all at once, in shards across the executor's workers) the robot-side runs
        missing from the cache; runs already sent by :meth:`start` are waited for."""
        jobs = self._missing(all_vals, only)
        if not jobs:
            return
        started = [job for job in jobs if job in self.pending]
        rest = [job for job in jobs if job not in self.pending]
        results = dict(zip(rest, self._run(rest), strict=True)) if rest else {}
        for job in started:
            batch, position = self.pending.pop(job)
            results[job] = batch.result()[position]
        for job in jobs:
            self.cache[job] = results[job]
        if self.batched:
            self.batch_runs += len(jobs)
        else:
            self.twin_runs += len(jobs)
        limit = 2 * len(self.problem.logs) * (len(self.problem.fitted) + 2)
        pinned = self._robot_values(self.problem.initial)  # the "before" of the fit page
        for key in list(self.cache):
            if len(self.cache) <= limit:
                break
            if key[1] != pinned:
                del self.cache[key]
        if self.progress is not None:
            self.progress.update(len(jobs))

    def _local(self, jobs: Sequence[tuple[int, Values]]) -> bool:
        """Whether ``jobs`` run in this process rather than on the executor."""
        if self.executor is None or self.workers <= 1:
            return True
        if not self.batched:
            return False
        runs = sum(len(self._logs[i].windows) for i, _ in jobs)
        return self.shard_min_runs is None or runs < self.shard_min_runs

    def _run(self, jobs: Sequence[tuple[int, Values]]) -> list[list[FloatArray]]:
        """Each job's per-window outputs, in shards on the executor or here."""
        if self._local(jobs):
            inner = "batch" if self.batched else "replay"
            return run_shards(inner, self.problem.model,
                              [(shard_of(self._logs[i]), rv) for i, rv in jobs])
        return self._submit(jobs).result()

    def _submit(self, jobs: Sequence[tuple[int, Values]]) -> _Started:
        """Send ``jobs`` to the executor in shards, without waiting for them."""
        assert self.executor is not None
        inner = "batch" if self.batched else "replay"
        work: list[tuple[LogData, Values]] = [(self._logs[i], rv) for i, rv in jobs]
        # replays: several tasks a worker, so that the queue evens out what else they run
        tasks = split(work, self.workers * (1 if self.batched else REPLAY_TASKS_PER_WORKER))
        futures = [self.executor.submit(run_shards, inner, self.problem.model, task)
                   for task in tasks]
        self.tasks += len(futures)
        pause_point(TASKS_SUBMITTED)
        return _Started(jobs, tasks, futures)

    def cancel_started(self) -> None:
        """Drop the runs sent by :meth:`start` and not collected; those no worker has begun are
        cancelled."""
        for started in {id(s): s for s, _ in self.pending.values()}.values():
            started.cancel()
        self.pending.clear()

    def robot_outputs(self, log: LogData, vals: Mapping[str, float], *,
                      held_out: bool = False) -> list[FloatArray]:
        """The twin's ``(θr, θ̇r, F)`` of the log's training (or held-out) windows."""
        key = (log.index, self._robot_values(vals))
        if key not in self.cache:
            self.prefetch([vals], only=log.index)
        self.cache.move_to_end(key)
        return [out for out, tr in zip(self.cache[key], log.train, strict=True)
                if tr != held_out]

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
        return np.asarray(gain * _delayed(w.t_s, f_true, delay) + offset, dtype=float)

    def environment(self, log: LogData, vals: Mapping[str, float]) -> FloatArray:
        """The plate's θe [rad] over the whole log (module docstring), kept for the last few
        environment and sensor values: a Jacobian's robot-side columns leave them unchanged."""
        key = self._plate_key(log, vals)
        if key not in self.plate:
            theta_e = self._environment(log, *key[1:])
            theta_e.flags.writeable = False  # shared by every caller
            self.plate[key] = theta_e
            while len(self.plate) > 8 * len(self.problem.logs):
                self.plate.popitem(last=False)
        self.plate.move_to_end(key)
        return self.plate[key]

    def _plate_key(self, log: LogData, vals: Mapping[str, float]
                   ) -> tuple[int, float, float, float, float, float]:
        """What the plate's θe depends on: the log, the sensor, ``cie`` and the drive's Coulomb
        level (a robot-side column leaves it as it was)."""
        delay, gain, offset = self.sensor(log, vals)
        return (log.index, delay, gain, offset,
                vals.get("cie_nms_per_rad", log.params.cie_nms_per_rad),
                vals.get("environment_coulomb_nm", log.params.environment_coulomb_nm))

    def _environment(self, log: LogData, delay: float, gain: float, offset: float,
                     cie: float, coulomb: float) -> FloatArray:
        """:func:`~rigtwin.twin.environment.environment_response` to the recorded force read
        back through the load-cell model, its input kept for the sensor's values."""
        sig = log.signals
        plate_input = self._plate_input(log, delay, gain, offset)
        friction = None
        drive = MotorFriction.of(log.params, "environment")
        if coulomb != drive.coulomb_nm:
            drive = replace(drive, coulomb_nm=coulomb, static_nm=max(drive.static_nm, coulomb))
        if drive.is_on:  # on the recorded plate velocity (docs/actuator.md, "Identification")
            friction = plate_friction(sig.omega_e_rad_s, drive)
        return plate_input.response(cie, (float(sig.theta_e_rad[0]),
                                          float(sig.omega_e_rad_s[0])), friction)

    def _plate_residuals(self, log: LogData, vals: Mapping[str, float], held_out: bool
                         ) -> FloatArray:
        """The log's θe residuals in the training (or held-out) cycles, kept as the plate's
        θe is: a Jacobian's robot-side columns leave them unchanged."""
        key = (*self._plate_key(log, vals), held_out)
        r_e = self._plate_residual.get(key)
        if r_e is None:
            theta_e = self.environment(log, vals)
            r_e = np.nan_to_num((theta_e - log.signals.theta_e_rad) / log.noise.theta_e_rad)
            r_e = np.asarray(r_e[log.cycle_mask(held_out=held_out)], dtype=float)
            r_e.flags.writeable = False
            self._plate_residual[key] = r_e
            while len(self._plate_residual) > 4 * len(self.problem.logs):
                self._plate_residual.popitem(last=False)
        self._plate_residual.move_to_end(key)
        return r_e

    def plate_profile(self, vals: Mapping[str, float]
                      ) -> Callable[[float], tuple[float, float]]:
        """The plate's training cost profiled over its drive's Coulomb level: a function of
        ``cie`` returning ``(½·Σr², Fc)``, ``Fc ≥ 0`` the level that minimises the θe
        residuals at that ``cie``, in closed form (θe is linear in the friction's level: its
        torque is ``Fc·g1 + g0`` on the recorded plate velocity, :func:`plate_friction`).
        The sensor's values and the campaign's law for the plate are those of ``vals``."""
        parts = []
        for log in self.problem.logs:
            delay, gain, offset = self.sensor(log, vals)
            sig = log.signals
            plate_input = self._plate_input(log, delay, gain, offset)
            drive = MotorFriction.of(log.params, "environment")
            hump = max(drive.static_nm - drive.coulomb_nm, 0.0)
            g1 = plate_friction(sig.omega_e_rad_s, replace(drive, coulomb_nm=1.0,
                                                            static_nm=1.0))
            g0 = (plate_friction(sig.omega_e_rad_s, replace(drive, coulomb_nm=0.0,
                                                             static_nm=hump))
                  if hump > 0 else None)
            mask = log.cycle_mask(held_out=False)
            parts.append((log, plate_input, g0, g1, mask))

        def profile(cie: float) -> tuple[float, float]:
            bases, cols = [], []
            for log, plate_input, g0, g1, mask in parts:
                sig = log.signals
                theta = plate_input.response(cie, (float(sig.theta_e_rad[0]),
                                                   float(sig.omega_e_rad_s[0])), g0)
                sigma = log.noise.theta_e_rad
                bases.append(np.nan_to_num((theta - sig.theta_e_rad) / sigma)[mask])
                cols.append(np.nan_to_num(-plate_input.forced(cie, g1) / sigma)[mask])
            base, col = np.concatenate(bases), np.concatenate(cols)
            level = max(-float(col @ base) / max(float(col @ col), 1e-300), 0.0)
            r = base + level * col
            return 0.5 * float(r @ r), level

        return profile

    def _plate_input(self, log: LogData, delay: float, gain: float, offset: float
                     ) -> PlateInput:
        """The plate's input torque for the sensor's values (kept for the last few)."""
        sig = log.signals
        key = (log.index, delay, gain, offset)
        plate_input = self.plate_inputs.get(key)
        if plate_input is None:
            f = np.nan_to_num(sig.force_n - offset) / gain
            f = np.interp(sig.t_s + delay, sig.t_s, f)
            plate_input = self.plate_inputs[key] = PlateInput(sig.t_s, f, log.params)
            while len(self.plate_inputs) > 2 * len(self.problem.logs):
                self.plate_inputs.popitem(last=False)
        self.plate_inputs.move_to_end(key)
        return plate_input

    def plate_residuals(self, vals: Mapping[str, float]) -> FloatArray:
        """Every log's θe residuals in the training cycles (:meth:`residuals`' plate part): the
        environment's parameters and the sensor's alone, no robot-side run."""
        return np.concatenate([self._plate_residuals(log, vals, False)
                               for log in self.problem.logs])

    # residuals
    def residuals(self, vals: Mapping[str, float], *, held_out: bool = False,
                  groups: list[FloatArray] | None = None) -> FloatArray:
        """Per log, window by window its θr residuals then its F residuals, then the log's θe
        residuals; each divided by the log's noise level. ``groups`` gets each residual's
        cluster (its collision's number; θe outside every collision's cycle: the log's)."""
        return self.residuals_of([vals], held_out=held_out, groups=groups)[0]

    def residuals_of(self, all_vals: Sequence[Mapping[str, float]], *, held_out: bool = False,
                     groups: list[FloatArray] | None = None) -> list[FloatArray]:
        """:meth:`residuals` of each of ``all_vals``, their robot sides run at once (``groups``
        of the first)."""
        # every log's replay in one batch: robot_outputs alone would run them one at a time
        self.prefetch(all_vals)
        return [self._residuals(vals, held_out, groups if j == 0 else None)
                for j, vals in enumerate(all_vals)]

    def _residuals(self, vals: Mapping[str, float], held_out: bool,
                   groups: list[FloatArray] | None) -> FloatArray:
        parts: list[FloatArray] = []
        first_gid = 0
        for log in self.problem.logs:
            nz = log.noise
            sel = log.samples(held_out=held_out)
            outs = self.robot_outputs(log, vals, held_out=held_out)
            if outs:
                block = np.empty(2 * len(sel.t_s))
                block[sel.theta_slots] = (np.concatenate([o[0] for o in outs])
                                          - sel.theta_r_rad) / nz.theta_r_rad
                f_pred = self._predicted_forces(sel, np.concatenate([o[2] for o in outs]), log,
                                                vals)
                block[sel.force_slots] = _finite((f_pred - sel.force_n) / nz.force_n)
                parts.append(block)
                if groups is not None:
                    gids = first_gid + 1 + np.array(sel.positions, dtype=float)
                    sizes = np.array([2 * (b - a) for a, b in sel.bounds], dtype=np.intp)
                    groups.append(np.repeat(gids, sizes))
            parts.append(self._plate_residuals(log, vals, held_out))
            if groups is not None:
                groups.append(self._env_groups(log, log.cycle_mask(held_out=held_out),
                                               first_gid))
            first_gid += len(log.windows)
        return np.concatenate(parts) if parts else np.zeros(0)

    def _predicted_forces(self, sel: WindowSamples, f_true: FloatArray, log: LogData,
                          vals: Mapping[str, float]) -> FloatArray:
        """:meth:`predicted_force` of every window of ``sel`` (``f_true`` end to end; each
        window's times are its own, from its start, so each is interpolated on its own)."""
        delay, gain, offset = self.sensor(log, vals)
        shifted = np.concatenate([_delayed(sel.t_s[a:b], f_true[a:b], delay)
                                  for a, b in sel.bounds])
        return np.asarray(gain * shifted + offset, dtype=float)

    def _env_groups(self, log: LogData, mask: npt.NDArray[np.bool_], first: int) -> FloatArray:
        t = log.signals.t_s
        half = 0.5 / log.params.trajectory.frequency_hz
        g = np.full(len(t), -(log.index + 1.0))
        for j, (lo, hi) in enumerate(cycle_bounds(t, [w.t_on_s for w in log.windows], half)):
            g[lo:hi] = first + j + 1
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
        r0, *moved = self.residuals_of([self.values(x), *perturbed])
        J = np.zeros((len(r0), len(x)))
        for i, r, h in zip(cols_wanted, moved, steps, strict=True):
            J[:, i] = (r - r0) / h
        return J

    def jac(self, x: FloatArray, *_: Any) -> FloatArray:
        """The solver's Jacobian: forward differences (:meth:`jac_fd`). (Broyden updates of the
        robot columns were tried: they stall the trust region short of the optimum.)"""
        return self.jac_fd(x)


def start_pool(workers: int, problem: Problem | None = None, *,
               preload: Sequence[str] = ()) -> Executor | None:
    """The local pool the tasks of an evaluation run in (``None`` for one worker: in this
    process); the caller shuts it down. Workers need no set-up: every task carries its
    windows. ``preload``: further modules the workers import before their first task. With
    ``problem``, the workers are readied for its replays (:func:`warm_pool`)."""
    if workers <= 1:
        return None
    pool = process_pool(workers, preload=(__name__, *preload))
    if problem is not None:
        warm_pool(pool, workers, problem)
    return pool


def warm_pool(pool: Executor, workers: int, problem: Problem) -> None:
    """With the twin model, each of the ``workers`` starts connecting its PyBullet rig at once,
    while this process fits: the confirmation's replays find it ready. The logs' per-window
    load-cell delays, which only the intervals need, are found there meanwhile too."""
    if problem.model == "twin":
        log = problem.logs[0]
        for _ in range(workers):
            pool.submit(_warm_rig, log.params, twin_step(log.sample_rate_hz))
    for log in problem.logs:
        log.window_delays.start(pool)


def _warm_rig(params: RigParams, dt_s: float) -> None:
    shared_rig(params, dt_s=dt_s)
