"""The identification problem: the hardware logs of a dataset, cut into collision windows.

:func:`build_problem` turns the hardware logs of a dataset into :class:`LogData` (per log its
collision windows, noise levels, load-cell delay and offset, and which collisions are held out)
and the parameters to fit with their initial values (the campaign's nominal ones).
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor, Future
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.analysis.align import (
    CollisionWindow,
    NoiseLevels,
    collision_windows,
    force_offset,
    load_cell_delay,
    noise_levels,
    params_from_meta,
    profile_from_meta,
    window_delays,
)
from rigtwin.pipeline.analysis.segment import SegmentThresholds
from rigtwin.pipeline.errors import IdentifyError
from rigtwin.pipeline.fit.parameters import (
    DEFAULT_NUISANCE,
    DEFAULT_PARAMS,
    STRIBECK_EXCESS,
    ParamSpec,
    parse_nuisance,
    parse_params,
)
from rigtwin.pipeline.storage.dataset import LogRecord
from rigtwin.twin.damping import DampingProfile
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import Signals

__all__ = ["LogData", "Problem", "WindowDelays", "WindowSamples", "build_problem", "cycle_bounds",
           "initial_values", "with_specs"]

FloatArray = npt.NDArray[np.float64]

_UNSET_INITIAL = {"robot_stribeck_velocity_rad_s": 0.1, "robot_friction_width_rad_s": 0.02,
                  "robot_bristle_stiffness_nm_per_rad": 500.0}
"""Where a fit starts a rig parameter the campaign leaves unset (``None``: its term off)."""


class WindowDelays:
    """Per collision window of a log, the load cell's lag found from that window alone
    (:func:`rigtwin.pipeline.analysis.align.window_delays`): their spread is the uncertainty the
    intervals give the log's delay. One small fit per window (about 0.7 s for 600 windows),
    needed only once the solver has stopped: found when first asked for, unless :meth:`start`
    has sent them to a worker meanwhile."""

    def __init__(self, windows: Sequence[CollisionWindow], params: RigParams,
                 profile: DampingProfile) -> None:
        self._args = (tuple(windows), params, profile)
        self._lock = threading.Lock()
        self._future: Future[list[float]] | None = None
        self._values: tuple[float, ...] | None = None

    def start(self, executor: Executor) -> None:
        """Have ``executor`` find them now, without waiting (nothing to do once found)."""
        with self._lock:
            if self._values is None and self._future is None:
                self._future = executor.submit(window_delays, *self._args)

    @property
    def values(self) -> tuple[float, ...]:
        """The delays [s], in window order (windows that start in contact left out)."""
        with self._lock:
            if self._values is None:
                found = (self._future.result() if self._future is not None
                         else window_delays(*self._args))
                self._values, self._future = tuple(found), None
            return self._values

    def __getstate__(self) -> dict[str, Any]:
        # a copy elsewhere (a pickled problem) carries the values, not this process's worker
        return {"_args": self._args, "_values": self.values}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._args, self._values = state["_args"], state["_values"]
        self._lock, self._future = threading.Lock(), None


@dataclass(frozen=True, kw_only=True, eq=False)
class LogData:
    """One hardware log, ready to be evaluated: windows, noise, alignment estimates."""

    index: int
    name: str
    key: str
    campaign: str
    condition: tuple[str, float, float | None]
    params: RigParams
    profile: DampingProfile
    signals: Signals
    noise: NoiseLevels
    windows: tuple[CollisionWindow, ...]
    train: tuple[bool, ...]
    delay_s: float
    window_delays: WindowDelays
    force_offset_n: float
    sample_rate_hz: float

    @property
    def delays_s(self) -> tuple[float, ...]:
        """Per window, the load cell's lag on its own [s] (:class:`WindowDelays`)."""
        return self.window_delays.values

    def cycle_mask(self, *, held_out: bool) -> npt.NDArray[np.bool_]:
        """Samples of the log in the cycles of held-out (or of training) collisions.

        A collision's cycle is one trajectory period centred on its onset; samples in no
        collision's cycle count as training.
        """
        return self._held_out_cycles if held_out else ~self._held_out_cycles

    @functools.cached_property
    def _held_out_cycles(self) -> npt.NDArray[np.bool_]:
        # every fit evaluation asks for it: the cycles are found once, by search on the
        # (increasing) sample times rather than by a comparison over the log per collision
        t = self.signals.t_s
        half = 0.5 / self.params.trajectory.frequency_hz
        out = np.zeros(len(t), dtype=bool)
        for lo, hi in cycle_bounds(t, [w.t_on_s for w, tr in zip(self.windows, self.train,
                                                                   strict=True) if not tr],
                                   half):
            out[lo:hi] = True
        out.flags.writeable = False
        return out


    def samples(self, *, held_out: bool) -> WindowSamples:
        """The samples of the training (or held-out) windows end to end (:class:`WindowSamples`)."""
        return self._held_out_samples if held_out else self._training_samples

    @functools.cached_property
    def _training_samples(self) -> WindowSamples:
        return WindowSamples.of(self, held_out=False)

    @functools.cached_property
    def _held_out_samples(self) -> WindowSamples:
        return WindowSamples.of(self, held_out=True)


@dataclass(frozen=True, kw_only=True, eq=False)
class WindowSamples:
    """The samples of a log's training (or held-out) windows end to end, so that a fit's
    residuals are computed over all of them at once rather than window by window."""

    positions: tuple[int, ...]
    """The windows' positions in the log's windows."""
    t_s: FloatArray
    """Each window's sample times, from its own start."""
    theta_r_rad: FloatArray
    force_n: FloatArray
    bounds: tuple[tuple[int, int], ...]
    """Each window's slice of the arrays."""
    theta_slots: npt.NDArray[np.intp]
    force_slots: npt.NDArray[np.intp]
    """Where each sample's θr and F residual go in the log's residuals: window by window, its
    θr residuals, then its F residuals."""

    @classmethod
    def of(cls, log: LogData, *, held_out: bool) -> WindowSamples:
        positions = tuple(j for j, tr in enumerate(log.train) if tr != held_out)
        windows = [log.windows[j] for j in positions]
        lengths = np.array([len(w.t_s) for w in windows], dtype=np.intp)
        ends = np.cumsum(lengths)
        starts = ends - lengths
        first = np.repeat(starts, lengths)
        theta_slots = first + np.arange(int(ends[-1]) if len(ends) else 0)
        return cls(positions=positions, t_s=_joined([w.t_s for w in windows]),
                   theta_r_rad=_joined([w.theta_r_rad for w in windows]),
                   force_n=_joined([w.force_n for w in windows]),
                   bounds=tuple(zip(starts.tolist(), ends.tolist(), strict=True)),
                   theta_slots=theta_slots, force_slots=theta_slots + np.repeat(lengths, lengths))


def _joined(parts: Sequence[FloatArray]) -> FloatArray:
    return np.concatenate(parts).astype(float, copy=False) if parts else np.zeros(0)


def cycle_bounds(t: FloatArray, onsets: Sequence[float], half_s: float
                 ) -> list[tuple[int, int]]:
    """Per onset, the index range ``lo:hi`` of the samples with ``onset − half ≤ t < onset +
    half`` (``t`` increasing)."""
    on = np.asarray(onsets, dtype=float)
    lo = np.searchsorted(t, on - half_s, side="left")
    hi = np.searchsorted(t, on + half_s, side="left")
    return [(int(a), int(b)) for a, b in zip(lo, hi, strict=True)]


@dataclass(frozen=True, kw_only=True, eq=False)
class Problem:
    """Everything a fit needs: the logs, which parameters, from where."""

    logs: tuple[LogData, ...]
    specs: tuple[ParamSpec, ...]
    initial: Mapping[str, float]
    nuisance: tuple[ParamSpec, ...] = ()
    model: str = "twin"
    dataset: str = ""
    holdout: float = 0.0
    seed: int = 0

    @property
    def fitted(self) -> tuple[ParamSpec, ...]:
        """Every parameter the solver moves: the requested ones, then the nuisance ones."""
        return self.specs + self.nuisance

    @property
    def n_train(self) -> int:
        return sum(sum(log.train) for log in self.logs)

    @property
    def n_holdout(self) -> int:
        return sum(len(log.train) - sum(log.train) for log in self.logs)


def _sample_rate(t: FloatArray, where: str) -> float:
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        raise IdentifyError(f"{where}: sample times do not increase")
    if np.max(np.abs(np.diff(t) - dt)) > 0.01 * dt:
        raise IdentifyError(f"{where}: samples are not on a uniform grid; re-ingest the log "
                            "(rigtwin ingest resamples to a uniform grid)")
    return 1.0 / dt


def build_problem(
    records: Sequence[LogRecord],
    *,
    specs: Sequence[ParamSpec] = (),
    nuisance: Sequence[ParamSpec] | None = None,
    holdout: float = 0.2,
    seed: int = 0,
    model: str = "twin",
    logs: Sequence[str] = (),
    dataset: str = "",
) -> Problem:
    """Windows, noise and alignment of every hardware log in ``records`` (``source = hardware``).

    ``logs`` keeps only those logs (manifest ``path`` or content key). ``holdout`` of each log's
    collisions (rounded, at least one training collision per log) is held out by a seeded
    shuffle. ``nuisance`` (default :data:`DEFAULT_NUISANCE`; ``()`` for none) are fitted too
    and reported apart; any of them in ``specs`` counts as requested.
    """
    specs = tuple(specs) or parse_params(",".join(DEFAULT_PARAMS))
    nuisance = tuple(s for s in (parse_nuisance(",".join(DEFAULT_NUISANCE)) if nuisance is None
                                 else nuisance) if s not in specs)
    if not 0.0 <= holdout < 1.0:
        raise IdentifyError(f"--holdout {holdout}: must be in [0, 1)")
    hardware = [r for r in records if r.meta.source == "hardware"]
    if not hardware:
        sources = sorted({r.meta.source for r in records}) or ["none"]
        raise IdentifyError(f"{dataset or 'dataset'}: no hardware log (sources: "
                            f"{', '.join(sources)}); ingest the rig's logs with rigtwin ingest")
    if logs:
        wanted = set(logs)
        hardware = [r for r in hardware if r.meta.log in wanted or r.meta.key in wanted]
        missing = wanted - {r.meta.log for r in hardware} - {r.meta.key for r in hardware}
        if missing:
            raise IdentifyError(f"--logs: no hardware log {', '.join(sorted(missing))} in "
                                f"{dataset or 'the dataset'}")
    rng = np.random.default_rng(seed)
    out: list[LogData] = []
    for rec in sorted(hardware, key=lambda r: (r.meta.log, r.meta.key)):
        meta = rec.meta
        where = f"{rec.path}" if rec.path else meta.log
        params = params_from_meta(meta.params, where=where)
        profile = profile_from_meta(meta, params)
        sig = rec.signals()
        fs = _sample_rate(sig.t_s, where)
        th = SegmentThresholds.from_mapping(meta.thresholds)
        windows = tuple(collision_windows(meta.log, sig, th))
        if not windows:
            continue
        delay = load_cell_delay(windows, params, profile)
        n = len(windows)
        k = min(round(holdout * n), n - 1)
        held = set(rng.permutation(n)[:k].tolist()) if k > 0 else set()
        out.append(LogData(
            index=len(out), name=meta.log, key=meta.key, campaign=meta.campaign,
            condition=(meta.profile, float(meta.eta), meta.damping_nms_per_rad),
            params=params, profile=profile, signals=sig, noise=noise_levels(sig, params),
            windows=windows, train=tuple(i not in held for i in range(n)),
            delay_s=delay, window_delays=WindowDelays(windows, params, profile),
            force_offset_n=force_offset(sig, th),
            sample_rate_hz=fs,
        ))
    if not out:
        raise IdentifyError(f"{dataset or 'dataset'}: no complete collision in any hardware log; "
                            "identification needs at least one collision window")
    initial = initial_values(out, specs + nuisance)
    return Problem(logs=tuple(out), specs=specs, nuisance=nuisance, initial=initial,
                   model=model, dataset=dataset, holdout=holdout, seed=seed)


def initial_values(logs: Sequence[LogData], specs: Sequence[ParamSpec]) -> dict[str, float]:
    """Where the fit of ``specs`` starts: the campaign's nominal values (the first log's), the
    median of the logs' load-cell delays and force offsets, gain 1, no Stribeck hump."""
    base = logs[0]
    initial: dict[str, float] = {}
    for spec in specs:
        if spec.rig and getattr(base.params, spec.key) is None:
            initial[spec.key] = _UNSET_INITIAL[spec.key]
        elif spec.rig:
            initial[spec.key] = float(getattr(base.params, spec.key))
        elif spec.key == STRIBECK_EXCESS:
            initial[spec.key] = 0.0
        elif spec.short == "delay":
            initial[spec.key] = float(np.median([log.delay_s for log in logs]))
        elif spec.short == "offset":
            initial[spec.key] = float(np.median([log.force_offset_n for log in logs]))
        else:
            initial[spec.key] = 1.0
    return initial


def with_specs(problem: Problem, extra: Sequence[ParamSpec]) -> Problem:
    """``problem`` with ``extra`` parameters requested too (from their initial values)."""
    add = tuple(s for s in extra if s not in problem.fitted)
    return replace(problem, specs=problem.specs + add,
                   initial={**problem.initial, **initial_values(problem.logs, add)})
