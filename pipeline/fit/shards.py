"""The identification's unit of work: shards of collision windows.

An evaluation of the robot side is independent per collision window: each window is run from
the recorded state at its first sample, driven by its own recorded plate motion
(:func:`rigtwin.pipeline.fit.driver.replay_window`; the numpy batch,
:mod:`rigtwin.pipeline.fit.batch`, does the same for many windows at once). So the work is split
by windows, not by logs: :func:`split` cuts the windows an evaluation needs (every log's, for
every parameter vector asked for) into contiguous shards of equal cost (samples to run), one
log's windows across several shards when that balances them, so one long log keeps every worker
busy. A :class:`Shard` carries only its windows' own samples and the log's constants, never the
whole log, so a worker's memory is bounded by its shard; it needs no state set up beforehand,
which lets the same task run in this process, in the local pool or on a Dask cluster.

:func:`rigtwin.pipeline.fit.evaluator.run_shards` is the task: the robot side of every
``(shard, values)`` item, by the numpy batch (``inner="batch"``) or by one replay per window
(``inner="replay"``, PyBullet or the ODE). A window's result does not depend on which shard it
is in or on what else that shard holds, so a sharded evaluation gives the same numbers, bit for
bit, as the unsharded one (``tests/pipeline/fit/test_shards.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.analysis.align import CollisionWindow
from rigtwin.pipeline.fit.problem import LogData
from rigtwin.twin.damping import DampingProfile
from rigtwin.twin.params import RigParams

__all__ = ["EPS_SHIFT", "Item", "Shard", "Values", "shard_of", "split"]

FloatArray = npt.NDArray[np.float64]
Values = tuple[tuple[str, float], ...]
"""The robot-side values of an evaluation, as ``(key, value)`` pairs."""

EPS_SHIFT = "contact_offset_shift_rad"
"""Pseudo-parameter: every window's contact offset ε moved by this much (for the sensitivity of
the fit to the alignment, :func:`rigtwin.pipeline.fit.intervals.alignment_covariance`)."""


@dataclass(frozen=True, kw_only=True, eq=False)
class Shard:
    """Consecutive collision windows of one log, with what their runs need and nothing more."""

    log: int
    """The log's index in the problem."""
    name: str
    """The log's name (``meta.log``), for messages."""
    first: int
    """The position of the shard's first window among the log's windows."""
    windows: tuple[CollisionWindow, ...]
    starts: tuple[tuple[float, float], ...]
    """The recorded robot state (θr [rad], θ̇r [rad/s]) at each window's first sample."""
    params: RigParams
    profile: DampingProfile
    delay_s: float
    offset_n: float
    sample_rate_hz: float

    @property
    def samples(self) -> int:
        """The samples its windows hold: the cost of running it."""
        return sum(len(w.t_s) for w in self.windows)


Item = tuple[Shard, Values]


def shard_of(log: LogData, begin: int = 0, end: int | None = None) -> Shard:
    """The shard of ``log``'s windows ``begin:end`` (all by default)."""
    windows = log.windows[begin:end]
    sig = log.signals
    at = np.array([w.index for w in windows], dtype=np.int64)
    starts = tuple(zip(np.nan_to_num(sig.theta_r_rad[at]).tolist(),
                       np.nan_to_num(sig.omega_r_rad_s[at]).tolist(), strict=True))
    return Shard(log=log.index, name=log.name, first=begin, windows=windows, starts=starts,
                 params=log.params, profile=log.profile, delay_s=log.delay_s,
                 offset_n=log.force_offset_n, sample_rate_hz=log.sample_rate_hz)


def split(jobs: Sequence[tuple[LogData, Values]], parts: int) -> list[list[Item]]:
    """The windows of every job cut into at most ``parts`` tasks of (nearly) equal samples.

    Windows stay in order and a task takes consecutive windows, so a log's windows fall into as
    few shards as the balance allows; a task may hold the end of one job and the start of the
    next. Each task is a list of ``(shard, values)`` items."""
    costs = [(j, k, len(w.t_s)) for j, (log, _) in enumerate(jobs)
             for k, w in enumerate(log.windows)]
    total = sum(c for _, _, c in costs)
    parts = max(1, min(parts, len(costs)))
    tasks: list[list[Item]] = []
    done = 0
    position = 0
    for part in range(parts):
        goal = total * (part + 1) / parts
        span: list[tuple[int, int]] = []
        while position < len(costs) and (done < goal or not span) and (
                len(costs) - position > parts - part - 1):
            j, k, c = costs[position]
            # stop before a window that takes the task further past its goal than short of it
            if span and done + c - goal > goal - done:
                break
            span.append((j, k))
            done += c
            position += 1
        if part == parts - 1:
            while position < len(costs):
                span.append(costs[position][:2])
                position += 1
        tasks.append(_items(jobs, span))
    return [t for t in tasks if t]


def _items(jobs: Sequence[tuple[LogData, Values]], span: list[tuple[int, int]]) -> list[Item]:
    items: list[Item] = []
    for j in dict.fromkeys(j for j, _ in span):
        ks = [k for jj, k in span if jj == j]
        log, values = jobs[j]
        items.append((shard_of(log, ks[0], ks[-1] + 1), values))
    return items
