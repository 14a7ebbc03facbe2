"""``rigtwin identify``: fit the twin's ``kr``, ``cir``, ``cie`` (and more) to hardware logs.

Bounded nonlinear least squares (scipy's trust-region-reflective ``least_squares``) jointly over
every hardware collision of a dataset, from the campaign's nominal values (``meta.params``).

Nuisance parameters (``--nuisance``, default ``kc,dc``, the contact law's stiffness and
damping): fitted with the requested ``--params`` and reported apart, under ``"nuisance"`` in
identification.json (same entries: value, ci95, initial, identifiable). The robot's θr and F
around an impact depend on the contact as much as on ``kr`` and ``cir``; a contact held at
nominal values that the plant does not have biases the requested parameters and makes their
intervals confidently wrong (the shipped campaign: kr 6.9 [6.8, 6.9] against a true 8.64).
Fitted, they are columns of the same Jacobian, so the requested parameters' intervals include
their uncertainty. ``--nuisance none`` holds them at nominal.

What one evaluation simulates, and why (docs/rig.md, Model 2):

- **The robot side** (``kr``, ``cir``, contact ``kc``, ``dc``): per log, one PyBullet twin
  replay (``rigtwin.pipeline.fit.replay.replay_run``): the plate driven by the *recorded* plate
  motion (``prescribed=``, each strike's cycle shifted by its contact offset ε,
  ``rigtwin.pipeline.analysis.align``), the robot started from the recorded state. Its θr and F in
  every collision window (``rigtwin.pipeline.analysis.align.collision_windows``: 30 ms before the
  onset to the end of the metrics window) are compared with the log. Driving the plate with its
  recording takes everything on the environment side out of the robot's fit. (One run per log rather
  than one per window: a PyBullet client costs as much to set up as half a second of stepping.)
- **The environment side** (``cie``): the plate's motion under its PD controller and
  feed-forward (``ĉie`` nominal), pushed by the *recorded* contact force, over the whole log.
  Model 2's environment equation is linear,
  ``Je·θ̈e + (ce + cie)·θ̇e + ke·θe = ke·θe* + (ce + ĉie)·θ̇e* + r·F``;
  it is solved exactly (zero-order-hold discretisation, one IIR filter,
  :func:`environment_response`) rather than in PyBullet. This is the one place the twin is not
  used, for speed: it is the twin's own equation (a test checks this solution against a twin
  run), and it costs a millisecond per log where a twin run of a whole log costs a quarter of
  a second, for every evaluation.
- **The load cell** (optional ``delay``, ``gain``, ``offset``): ``F_log(t) = gain·F(t − delay) +
  offset``. By default each log keeps the delay and offset that alignment estimated from it;
  fitting one replaces them by one common value.

Residuals on θr, F (each collision window) and θe (the whole log) are divided by each log's
noise level (``rigtwin.pipeline.analysis.align.noise_levels``). Parameters are scaled by their
initial values. The Jacobian is by forward differences, computed by block: a robot-side parameter
needs one twin replay of every log, a load-cell or environment parameter none. Twin replays run in a
process pool across logs (``--workers``, 2 by default; a Jacobian's replays go to the pool in
one batch) and are cached by parameter values.

95 % intervals come from the Jacobian at the optimum: ``(JᵀJ)⁻¹`` scaled by the residual
variance, and — since the residuals of one strike are correlated (unseen strike-to-strike
variation) — the cluster-robust ("sandwich", one cluster per collision) estimate; the wider of
the two is reported, widened by the alignment's own uncertainty (each strike's ε is estimated,
not fitted: :func:`_alignment_covariance`). A parameter whose column is negligible, which lies
in a near-null direction of ``J``, or whose interval spans more than ±50 % of its value is
flagged ``"identifiable": false`` with no interval, held at its initial value, and the others
are refitted without it. Held-out collisions (``--holdout``, a seeded split per log) validate
the fit: NRMSE of θr, θ̇r, θe and F, and the peak-force error, before and after.

Speed: the default fit of the shipped campaign (12 logs, 132 collisions, kr, cir, cie and the
nuisance kc, dc) takes about 10 evaluations and 8 Jacobians, about 500 twin replays of a log
(four robot-side columns per Jacobian); the replays are the whole cost. Each worker replays on
one reused PyBullet rig (``PyBulletTwin(reuse=True)``: bitwise the same runs without a new
client and URDF load per replay).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import time
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import linalg, signal
from scipy.optimize import least_squares

from rigtwin.pipeline import __version__
from rigtwin.pipeline.analysis.align import (
    CollisionWindow,
    NoiseLevels,
    collision_windows,
    contact_offset,
    force_offset,
    load_cell_delay,
    noise_levels,
    nrmse,
    params_from_meta,
    profile_from_meta,
    xcorr_delay,
)
from rigtwin.pipeline.analysis.segment import SegmentThresholds
from rigtwin.pipeline.errors import PipelineError
from rigtwin.pipeline.storage.dataset import LogRecord, read_logs
from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import Signals

__all__ = [
    "DEFAULT_NUISANCE",
    "DEFAULT_PARAMS",
    "PARAMETERS",
    "FitResult",
    "IdentifyError",
    "LogData",
    "ParamSpec",
    "Problem",
    "build_problem",
    "configure",
    "environment_response",
    "fit",
    "identify",
    "parse_nuisance",
    "parse_params",
    "run",
    "write_outputs",
]

FloatArray = npt.NDArray[np.float64]


class IdentifyError(PipelineError):
    """Identification cannot start: no hardware log, no collision, unknown parameter."""


# ---------------------------------------------------------------- the parameters


@dataclass(frozen=True, kw_only=True)
class ParamSpec:
    """One identifiable parameter.

    ``key`` is its name in identification.json (the ``[rig]`` key of docs/logs.md for rig
    parameters); ``side`` says what an evaluation must redo when it changes: ``robot`` (the twin
    windows), ``environment`` (the plate's linear model) or ``sensor`` (neither).
    ``scale`` is the unit of the optimiser's variable when the initial value is 0.
    """

    short: str
    key: str
    side: str
    unit: str
    lower: float
    upper: float
    scale: float
    rig: bool = True


PARAMETERS: Mapping[str, ParamSpec] = {
    # sorted by short name
    "cie": ParamSpec(short="cie", key="cie_nms_per_rad", side="environment", unit="N·m·s/rad",
                     lower=0.0, upper=math.inf, scale=0.1),
    "cir": ParamSpec(short="cir", key="cir_nms_per_rad", side="robot", unit="N·m·s/rad",
                     lower=0.0, upper=math.inf, scale=0.1),
    "dc": ParamSpec(short="dc", key="contact_damping_ns_per_m", side="robot", unit="N·s/m",
                    lower=0.0, upper=math.inf, scale=1.0),
    "delay": ParamSpec(short="delay", key="load_cell_delay_s", side="robot", unit="s",
                       lower=-0.02, upper=0.02, scale=1e-3, rig=False),
    "gain": ParamSpec(short="gain", key="force_gain", side="sensor", unit="1",
                      lower=0.5, upper=2.0, scale=1.0, rig=False),
    "kc": ParamSpec(short="kc", key="contact_stiffness_n_per_m", side="robot", unit="N/m",
                    lower=1.0, upper=math.inf, scale=100.0),
    "kr": ParamSpec(short="kr", key="kr_nm_per_rad", side="robot", unit="N·m/rad",
                    lower=0.01, upper=math.inf, scale=1.0),
    "offset": ParamSpec(short="offset", key="force_offset_n", side="sensor", unit="N",
                        lower=-10.0, upper=10.0, scale=0.1, rig=False),
}
"""Every parameter ``--params`` accepts, by short name (the ``key`` is accepted too)."""

DEFAULT_PARAMS: tuple[str, ...] = ("kr", "cir", "cie")
DEFAULT_NUISANCE: tuple[str, ...] = ("kc", "dc")
"""Fitted alongside ``--params`` by default, reported apart (``"nuisance"``): the contact law's
stiffness and damping. A plant whose contact differs from the nominal one makes the twin's
peak forces wrong whatever ``kr``/``cir`` are; held at nominal, the fit bends ``kr`` and ``cir``
to make up for it and reports them with confident, wrong intervals (the shipped campaign's
contact is 25 % stiffer: kr 20 % low). Fitted, they take up that difference, and the
intervals of the requested parameters account for them (one Jacobian)."""


def parse_params(text: str | Sequence[str], *, flag: str = "--params") -> tuple[ParamSpec, ...]:
    """``"kr,cir,cie"`` (short names or keys) → the specs, in the order given, no duplicates."""
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text)]
    by_key = {spec.key: spec for spec in PARAMETERS.values()}
    out: list[ParamSpec] = []
    for name in names:
        if not name:
            continue
        spec = PARAMETERS.get(name) or by_key.get(name)
        if spec is None:
            known = ", ".join(f"{s.short} ({s.key})" for s in PARAMETERS.values())
            raise IdentifyError(f"{flag}: unknown parameter {name!r}; known: {known}")
        if spec not in out:
            out.append(spec)
    if not out:
        raise IdentifyError(f"{flag}: no parameter given; e.g. {flag} "
                            + ("kr,cir,cie" if flag == "--params" else "kc,dc (or none)"))
    return tuple(out)


def parse_nuisance(text: str | Sequence[str],
                   params: Sequence[ParamSpec] = ()) -> tuple[ParamSpec, ...]:
    """``--nuisance``: ``"kc,dc"`` → the specs, ``"none"`` (or empty) → none; a parameter
    already in ``params`` is left out (it is requested, so reported as such)."""
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text)]
    names = [n for n in names if n]
    if not names or [n.lower() for n in names] == ["none"]:
        return ()
    return tuple(s for s in parse_params(names, flag="--nuisance") if s not in params)


# ---------------------------------------------------------------- the environment's linear model


def environment_response(
    t_s: FloatArray,
    force_n: FloatArray,
    params: RigParams,
    *,
    cie_nms_per_rad: float,
    initial: tuple[float, float],
) -> FloatArray:
    """θe of Model 2's environment under its controller, pushed by the contact force ``force_n``.

    ``Je·θ̈e = ke·(θe* − θe) + ce·(θ̇e* − θ̇e) + ĉie·θ̇e* − cie·θ̇e + r·F`` (docs/rig.md) is linear with
    one input torque ``u = ke·θe* + (ce + ĉie)·θ̇e* + r·F``. It is discretised exactly for an
    input held over each sample period at its mid-period value (``θe*``, ``θ̇e*`` evaluated at
    ``t + dt/2``, ``F`` the mean of the period's two samples; holding the period's first value
    instead would delay ``u`` by half a period, 0.5 ms, which at the plate's 30 rad/s is 15 mrad
    of θe and biases ``cie``): one second-order IIR filter for the forced part plus the free
    response from ``initial = (θe, θ̇e)`` at ``t_s[0]``.
    """
    t = np.asarray(t_s, dtype=float)
    n = len(t)
    if n < 2:
        return np.full(n, initial[0])
    dt = float(t[1] - t[0])
    Je, ke, ce = params.Je_kgm2, params.ke_nm_per_rad, params.ce_nms_per_rad
    traj = params.trajectory
    w = 2.0 * math.pi * traj.frequency_hz
    tm = t + 0.5 * dt
    target = traj.l0_rad + traj.amplitude_rad * np.sin(w * tm)
    target_w = traj.amplitude_rad * w * np.cos(w * tm)
    f = np.nan_to_num(np.asarray(force_n, dtype=float))
    f_mid = np.empty(n)
    f_mid[:-1] = 0.5 * (f[:-1] + f[1:])
    f_mid[-1] = f[-1]
    u = ke * target + (ce + params.cie_ff_nms_per_rad) * target_w + params.pinion_radius_m * f_mid
    b, a, inv = _discretised(Je, ke, ce + cie_nms_per_rad, dt)
    forced = signal.lfilter(b, a, u)
    x0 = np.asarray(initial, dtype=float)
    past = [float((inv @ x0)[0]), float((inv @ inv @ x0)[0])]
    zi = signal.lfiltic([1.0], a, past)
    free, _ = signal.lfilter([1.0], a, np.zeros(n), zi=zi)
    return np.asarray(forced + free, dtype=float)


@functools.lru_cache(maxsize=256)
def _discretised(Je: float, ke: float, c: float, dt: float) -> tuple[FloatArray, FloatArray,
                                                                     FloatArray]:
    """``(b, a, Ad⁻¹)``: the transfer function θe/u of ``Je·θ̈ + c·θ̇ + ke·θ = u`` discretised
    exactly for a held input at period ``dt``, ``(b1·z + b2)/(z² + a1·z + a2)``."""
    M = np.zeros((3, 3))
    M[0, 1] = 1.0
    M[1, 0], M[1, 1], M[1, 2] = -ke / Je, -c / Je, 1.0 / Je
    E = linalg.expm(M * dt)
    Ad, Bd = E[:2, :2], E[:2, 2]
    a = np.array([1.0, -float(np.trace(Ad)), float(np.linalg.det(Ad))])
    b = np.array([0.0, float(Bd[0]), float(Ad[0, 1] * Bd[1] - Ad[1, 1] * Bd[0])])
    return b, a, np.linalg.inv(Ad)


# ---------------------------------------------------------------- the problem


@dataclass(frozen=True, kw_only=True, eq=False)
class LogData:
    """One hardware log, ready to be evaluated: windows, noise, alignment estimates."""

    index: int
    name: str
    key: str
    campaign: str
    condition: tuple[str, float, float | None]
    params: RigParams
    profile: Hyperbolic | Constant
    signals: Signals
    noise: NoiseLevels
    windows: tuple[CollisionWindow, ...]
    train: tuple[bool, ...]
    delay_s: float
    delays_s: tuple[float, ...]
    force_offset_n: float
    sample_rate_hz: float

    def cycle_mask(self, *, held_out: bool) -> npt.NDArray[np.bool_]:
        """Samples of the log in the cycles of held-out (or of training) collisions.

        A collision's cycle is one trajectory period centred on its onset; samples in no
        collision's cycle count as training.
        """
        t = self.signals.t_s
        half = 0.5 / self.params.trajectory.frequency_hz
        out = np.zeros(len(t), dtype=bool)
        for w, tr in zip(self.windows, self.train, strict=True):
            if not tr:
                out |= (t >= w.t_on_s - half) & (t < w.t_on_s + half)
        return out if held_out else ~out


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
        delay, delays = load_cell_delay(windows, params, profile)
        n = len(windows)
        k = min(round(holdout * n), n - 1)
        held = set(rng.permutation(n)[:k].tolist()) if k > 0 else set()
        out.append(LogData(
            index=len(out), name=meta.log, key=meta.key, campaign=meta.campaign,
            condition=(meta.profile, float(meta.eta), meta.damping_nms_per_rad),
            params=params, profile=profile, signals=sig, noise=noise_levels(sig, params),
            windows=windows, train=tuple(i not in held for i in range(n)),
            delay_s=delay, delays_s=tuple(delays), force_offset_n=force_offset(sig, th),
            sample_rate_hz=fs,
        ))
    if not out:
        raise IdentifyError(f"{dataset or 'dataset'}: no complete collision in any hardware log; "
                            "identification needs at least one collision window")
    base = out[0]
    initial: dict[str, float] = {}
    for spec in specs + nuisance:
        if spec.rig:
            initial[spec.key] = float(getattr(base.params, spec.key))
        elif spec.short == "delay":
            initial[spec.key] = float(np.median([log.delay_s for log in out]))
        elif spec.short == "offset":
            initial[spec.key] = float(np.median([log.force_offset_n for log in out]))
        else:
            initial[spec.key] = 1.0
    return Problem(logs=tuple(out), specs=specs, nuisance=nuisance, initial=initial,
                   model=model, dataset=dataset, holdout=holdout, seed=seed)


# ---------------------------------------------------------------- twin window evaluation

_EPS_SHIFT = "contact_offset_shift_rad"
"""Pseudo-parameter: every window's contact offset ε moved by this much (for the sensitivity of
the fit to the alignment, :func:`_alignment_covariance`)."""
_RIG_KEYS = frozenset(s.key for s in PARAMETERS.values() if s.rig)
_ROBOT_KEYS = ("kr_nm_per_rad", "cir_nms_per_rad", "contact_stiffness_n_per_m",
               "contact_damping_ns_per_m", "load_cell_delay_s")


@dataclass(frozen=True, kw_only=True, eq=False)
class _LogTask:
    params: RigParams
    profile: Hyperbolic | Constant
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
        from rigtwin.twin.pybullet_twin import PyBulletTwin

        _SIMULATOR[0] = PyBulletTwin(reuse=True)


def _simulate_log(job: tuple[int, tuple[tuple[str, float], ...]]) -> FloatArray:
    """Worker: one twin replay of a log (``rigtwin.pipeline.fit.replay.replay_run``) from its first
    window's start to its last one's end, with the robot-side values ``job[1]``: an array ``(3, n)``
    of θr, θ̇r and F on the log's samples up to the last window's end."""
    from rigtwin.pipeline.fit.replay import replay_run

    index, values = job
    task = _TASKS[index]
    given = dict(values)
    overrides = {k: v for k, v in values if k not in ("load_cell_delay_s", _EPS_SHIFT)}
    params = task.params.with_overrides(**overrides) if overrides else task.params
    start, last = task.windows[0].index, task.windows[-1]
    stop = last.index + len(last.t_s)
    sig, _ = replay_run(task.signals, task.windows, params, task.profile,
                        delay_s=given.get("load_cell_delay_s", task.delay_s),
                        offset_n=task.offset_n, shift_rad=given.get(_EPS_SHIFT, 0.0),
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
class _Evaluator:
    """Residuals of a parameter vector; caches the twin's window runs by robot-side values."""

    problem: Problem
    executor: Executor | None
    progress: Any = None
    cache: OrderedDict[tuple[Any, ...], FloatArray] = field(default_factory=OrderedDict)
    trace: list[TracePoint] = field(default_factory=list)
    twin_runs: int = 0
    which: str = "train"

    def __post_init__(self) -> None:
        self.scales = np.array([self._scale(s) for s in self.problem.fitted])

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
        out = tuple((k, float(vals[k])) for k in _ROBOT_KEYS if k in vals and any(
            s.key == k for s in self.problem.fitted))
        if _EPS_SHIFT in vals:
            out += ((_EPS_SHIFT, float(vals[_EPS_SHIFT])),)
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
        if self.executor is None:
            results = [_simulate_log(job) for job in jobs]
        else:
            results = list(self.executor.map(_simulate_log, jobs))
        for job, res in zip(jobs, results, strict=True):
            self.cache[job] = res
            self.twin_runs += 1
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
        sig = log.signals
        f = np.nan_to_num(sig.force_n - offset) / gain
        f = np.interp(sig.t_s + delay, sig.t_s, f)
        cie = vals.get("cie_nms_per_rad", log.params.cie_nms_per_rad)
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


# ---------------------------------------------------------------- fit, intervals, validation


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
    evaluator: Any = None
    nuisance: dict[str, dict[str, Any]] = field(default_factory=dict)
    """The nuisance parameters' entries (same shape as ``parameters``)."""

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
            "model_note": ("robot side: PyBullet twin window runs with the recorded plate motion; "
                           "environment side: Model 2's linear environment equation driven by "
                           "the recorded force (exact discretisation)") if p.model == "twin" else
                          f"robot side: {p.model} window runs; environment: linear model",
            "dataset": p.dataset,
            "holdout": p.holdout,
            "seed": p.seed,
            "workers": self.workers,
            "seconds": self.seconds,
            "twin_runs": self.twin_runs,
            "software_version": __version__,
        }


def _alignment_covariance(
    ev: _Evaluator, vals: Mapping[str, float], J: FloatArray, keep: Sequence[int],
) -> FloatArray:
    """Covariance (scaled variables, ``keep`` columns) the alignment's errors add to the fit.

    Each training window's contact offset ε is an estimate, not a fitted parameter. Its error
    has a timing part, ``v·σt`` (``v`` the closing speed at contact, ``σt`` from the force noise
    at the impact sample, ``σF/(r·v·kc)``, and the log's load-cell-delay uncertainty, at least
    a tenth of a sample), which may be the same for every strike of a log (the same sub-sample
    phase, the same delay) and is taken as fully correlated within a log; and an encoder part,
    ``√(σθe² + σθr²)``, independent per strike. One extra twin evaluation with every ε moved
    by ``h`` gives ``∂r/∂ε`` per window; the estimate moves by
    ``g = −(JᵀJ)⁻¹Jᵀ·∂r/∂ε`` per unit ε (linearised refit).
    """
    n = len(keep)
    if n == 0:
        return np.zeros((0, 0))
    h = 1e-3
    shifted = {**vals, _EPS_SHIFT: h}
    ev.prefetch([shifted])
    r0 = ev.residuals(vals)
    d = (ev.residuals(shifted) - r0) / h
    Jk = J[:, keep]
    bread = np.linalg.pinv(Jk.T @ Jk)
    cov = np.zeros((n, n))
    row = 0
    delay_fitted = any(spec.short == "delay" for spec in ev.problem.fitted)
    for log in ev.problem.logs:
        nz = log.noise
        dt = 1.0 / log.sample_rate_hz
        spread = float(np.std(log.delays_s) / math.sqrt(len(log.delays_s))) if (
            len(log.delays_s) > 1) else dt
        sigma_delay = 0.0 if delay_fitted else max(spread, 0.1 * dt)
        params = log.params.with_overrides(**{k: v for k, v in vals.items() if k in _RIG_KEYS})
        r_m, kc = params.pinion_radius_m, max(params.contact_stiffness_n_per_m, 1e-9)
        timing = np.zeros(n)
        for w in ev.selected(log, held_out=False):
            m = 2 * len(w.t_s)
            g = -bread @ (Jk[row:row + m].T @ d[row:row + m])
            row += m
            i = min(int(np.searchsorted(w.t_s, w.onset_s)), len(w.t_s) - 1)
            v = abs(float(w.omega_r_rad_s[i] - w.omega_e_rad_s[i]))
            sigma_t = math.hypot(nz.force_n / (r_m * max(v, 1e-6) * kc), sigma_delay)
            timing += g * v * sigma_t
            cov += np.outer(g, g) * (nz.theta_e_rad ** 2 + nz.theta_r_rad ** 2)
        cov += np.outer(timing, timing)
        row += int(np.count_nonzero(log.cycle_mask(held_out=False)))
    return np.asarray(cov, dtype=float)


def _intervals(
    ev: _Evaluator, x: FloatArray, J: FloatArray, r: FloatArray, groups: FloatArray,
    *, rel_limit: float = 0.5,
) -> dict[str, dict[str, Any]]:
    """95 % intervals from ``J`` (scaled variables) and identifiability flags (module doc),
    for every fitted parameter (requested and nuisance: one Jacobian, so each interval
    accounts for the others)."""
    specs = ev.problem.fitted
    m, n = J.shape
    norms = np.linalg.norm(J, axis=0)
    reasons: dict[int, str] = {}
    top = float(np.max(norms)) if n else 0.0
    for i in range(n):
        if not norms[i] > 1e-9 * max(top, 1e-300):
            reasons[i] = "the residuals do not depend on it (zero Jacobian column)"
    keep = [i for i in range(n) if i not in reasons]
    if keep:
        Jk = J[:, keep] / norms[keep]
        _, sv, vt = np.linalg.svd(Jk, full_matrices=False)
        for j, s in enumerate(sv):
            if s < 1e-6 * sv[0]:
                for i_local in np.flatnonzero(np.abs(vt[j]) > 0.3):
                    reasons.setdefault(keep[int(i_local)],
                                       f"rank-deficient: singular value {s / sv[0]:.2e} of the "
                                       "largest, in a direction the data cannot see")
    keep = [i for i in range(n) if i not in reasons]
    dof = max(m - len(keep), 1)
    s2 = float(r @ r) / dof
    se_classic = np.full(n, math.nan)
    se_cluster = np.full(n, math.nan)
    if keep:
        Jk = J[:, keep]
        bread = np.linalg.pinv(Jk.T @ Jk)
        se_classic[keep] = np.sqrt(np.maximum(np.diag(bread) * s2, 0.0))
        ids = np.unique(groups)
        if len(ids) > len(keep) + 1:
            meat = np.zeros((len(keep), len(keep)))
            order = np.argsort(groups, kind="stable")
            sorted_g = groups[order]
            bounds = np.flatnonzero(np.diff(sorted_g)) + 1
            for chunk in np.split(order, bounds):
                score = Jk[chunk].T @ r[chunk]
                meat += np.outer(score, score)
            g = len(ids)
            cov = bread @ meat @ bread * g / (g - 1)
            se_cluster[keep] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    vals = ev.values(x)
    se_align = np.full(n, math.nan)
    if keep and any(s.side == "robot" for s in specs):
        se_align[keep] = np.sqrt(np.maximum(np.diag(
            _alignment_covariance(ev, vals, J, keep)), 0.0))
    out: dict[str, dict[str, Any]] = {}
    for i, spec in enumerate(specs):
        scale = ev.scales[i]
        value = vals[spec.key]
        entry: dict[str, Any] = {"value": value, "initial": ev.problem.initial[spec.key],
                                 "unit": spec.unit}
        se = math.nan
        if i in keep:
            stat = float(np.nanmax([se_classic[i], se_cluster[i]]))
            align = 0.0 if math.isnan(se_align[i]) else float(se_align[i])
            se = math.hypot(stat, align) * scale
        if i in keep:
            half = 1.959964 * se
            ref = abs(value) if spec.rig or spec.short == "gain" else spec.scale
            if not half <= rel_limit * max(ref, 1e-300):
                reasons[i] = (f"95 % interval ±{half:.3g} {spec.unit} is wider than "
                              f"±{rel_limit:.0%} of {'its value' if spec.rig else 'its scale'}")
        if i in reasons:
            entry.update({"ci95": None, "identifiable": False, "reason": reasons[i]})
        else:
            entry.update({"ci95": [float(value - 1.959964 * se), float(value + 1.959964 * se)],
                          "identifiable": True})
        entry["std_error"] = None if math.isnan(se) else se
        entry["std_error_classic"] = (None if math.isnan(se_classic[i])
                                      else float(se_classic[i] * scale))
        entry["std_error_cluster"] = (None if math.isnan(se_cluster[i])
                                      else float(se_cluster[i] * scale))
        entry["std_error_alignment"] = (None if math.isnan(se_align[i])
                                        else float(se_align[i] * scale))
        out[spec.key] = entry
    return out


def _collision_scores(ev: _Evaluator, vals: Mapping[str, float], *, held_out: bool
                      ) -> list[dict[str, Any]]:
    rows = []
    for log in ev.problem.logs:
        outs = ev.robot_outputs(log, vals, held_out=held_out)
        theta_e = ev.environment(log, vals)
        for w, out in zip(ev.selected(log, held_out=held_out), outs, strict=True):
            f_pred = ev.predicted_force(w, out[2], log, vals)
            sl = slice(w.index, w.index + len(w.t_s))
            peak_log = float(np.nanmax(w.force_n))
            peak_twin = float(np.nanmax(f_pred))
            rows.append({
                "log": log.name, "collision": w.collision,
                "nrmse_theta_r": nrmse(out[0], w.theta_r_rad),
                "nrmse_omega_r": nrmse(out[1], w.omega_r_rad_s),
                "nrmse_theta_e": nrmse(theta_e[sl], log.signals.theta_e_rad[sl]),
                "nrmse_force": nrmse(f_pred, w.force_n),
                "peak_force_log_n": peak_log, "peak_force_twin_n": peak_twin,
                "peak_force_error_pct": 100.0 * (peak_twin - peak_log) / peak_log,
            })
    return rows


def _summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    if not rows:
        return {}
    out: dict[str, Any] = {}
    for name in ("theta_r", "omega_r", "theta_e", "force"):
        v = np.array([row[f"nrmse_{name}"] for row in rows], dtype=float)
        out[name] = {"mean": float(np.nanmean(v)), "max": float(np.nanmax(v))}
    e = np.array([row["peak_force_error_pct"] for row in rows], dtype=float)
    out["peak_force_error_pct"] = {"mean": float(np.mean(e)), "mean_abs": float(np.mean(np.abs(e))),
                                   "max_abs": float(np.max(np.abs(e)))}
    return out


def _validation(ev: _Evaluator, vals: Mapping[str, float]) -> dict[str, Any]:
    p = ev.problem
    if p.n_holdout == 0:
        return {"n_collisions": 0, "note": "no held-out collisions (--holdout 0, or one "
                "collision per log): nothing to validate on"}
    ev.prefetch([p.initial, vals])
    before = _collision_scores(ev, p.initial, held_out=True)
    after = _collision_scores(ev, vals, held_out=True)
    return {
        "n_collisions": len(after),
        "seed": p.seed,
        "fraction": p.holdout,
        "nrmse": {k: {"before": _summary(before)[k], "after": _summary(after)[k]}
                  for k in ("theta_r", "omega_r", "theta_e", "force")},
        "peak_force_error_pct": {"before": _summary(before)["peak_force_error_pct"],
                                 "after": _summary(after)["peak_force_error_pct"]},
        "nrmse_definition": "RMSE / range of the recorded signal over the collision window",
        "collisions": after,
    }


def _alignment(ev: _Evaluator, vals: Mapping[str, float]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for log in ev.problem.logs:
        delay, _, offset = ev.sensor(log, vals)
        eps = [contact_offset(w, delay, offset_n=offset, params=log.params.with_overrides(
            **{k: v for k, v in vals.items() if k in _RIG_KEYS})) for w in log.windows]
        residual = []
        outs = ev.robot_outputs(log, vals)
        for w, o in zip(ev.selected(log, held_out=False), outs, strict=True):
            f_pred = ev.predicted_force(w, o[2], log, vals)
            lo = int(np.searchsorted(w.t_s, w.onset_s - 0.02))
            hi = int(np.searchsorted(w.t_s, w.onset_s + 0.1))
            residual.append(1e3 * xcorr_delay(f_pred[lo:hi], w.force_n[lo:hi],
                                              1.0 / log.sample_rate_hz))
        out[log.name] = {
            "condition": list(log.condition),
            "n_collisions": len(log.windows),
            "load_cell_delay_s": log.delay_s,
            "load_cell_delay_applied_s": delay,
            "force_offset_n": log.force_offset_n,
            "force_offset_applied_n": offset,
            "contact_offset_rad": {"mean": float(np.mean(eps)), "std": float(np.std(eps)),
                                   "min": float(np.min(eps)), "max": float(np.max(eps))},
            "residual_delay_ms": {"median": float(np.median(residual)),
                                  "max_abs": float(np.max(np.abs(residual)))},
        }
    return out


def _executor(problem: Problem, workers: int) -> Executor | None:
    if workers <= 1:
        _init_worker(_tasks(problem), problem.model)
        return None
    return ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                               initargs=(_tasks(problem), problem.model))


def _tasks(problem: Problem) -> dict[int, _LogTask]:
    return {log.index: _LogTask(params=log.params, profile=log.profile, signals=log.signals,
                                windows=log.windows, delay_s=log.delay_s,
                                offset_n=log.force_offset_n,
                                sample_rate_hz=log.sample_rate_hz)
            for log in problem.logs}


def fit(
    problem: Problem,
    *,
    workers: int = 2,
    max_nfev: int | None = None,
    progress: bool = False,
    ftol: float = 1e-4,
    xtol: float = 1e-4,
) -> FitResult:
    """Fit ``problem`` (see the module docstring); never raises for a fit that fails to converge.

    ``ftol``/``xtol`` (relative change of the cost / of the parameters) stop the solver once it
    moves the parameters by less than a hundredth of a per cent, far inside their intervals.
    """
    started = time.perf_counter()
    executor = _executor(problem, workers)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(desc="identify: twin replays", unit="log", file=sys.stderr,
                   dynamic_ncols=True)
    try:
        ev = _Evaluator(problem=problem, executor=executor, progress=bar)
        sol, vals, parameters, r = _solve(ev, problem.initial, max_nfev, ftol, xtol)
        nfev, njev = int(sol.nfev), int(sol.njev or 0)
        fitted = problem.fitted
        flagged = [s for s in fitted if not parameters[s.key]["identifiable"]]
        if flagged and len(flagged) < len(fitted) and sol.status > 0:
            # hold what the data cannot determine at its initial value, refit the rest
            rest = tuple(s for s in fitted if s not in flagged)
            ev2 = _Evaluator(problem=replace(
                problem, specs=tuple(s for s in problem.specs if s not in flagged),
                nuisance=tuple(s for s in problem.nuisance if s not in flagged)),
                executor=executor, progress=bar, cache=ev.cache, trace=ev.trace,
                twin_runs=ev.twin_runs)
            start = {**problem.initial, **{s.key: vals[s.key] for s in rest}}
            sol, vals, second, r = _solve(ev2, start, max_nfev, ftol, xtol)
            nfev, njev = nfev + int(sol.nfev), njev + int(sol.njev or 0)
            for spec in flagged:
                entry = parameters[spec.key]
                entry["fitted_value"] = entry["value"]
                entry["value"] = problem.initial[spec.key]
                entry["reason"] += "; held at its initial value and the others refitted"
            parameters = {s.key: second.get(s.key, parameters[s.key]) for s in fitted}
            ev = ev2
        validation = _validation(ev, vals)
        validation["training"] = _summary(_collision_scores(ev, vals, held_out=False))
        alignment = _alignment(ev, vals)
    finally:
        if bar is not None:
            bar.close()
        if executor is not None:
            executor.shutdown()
    return FitResult(
        problem=problem, values=vals, initial=dict(problem.initial),
        converged=bool(sol.status > 0), status=int(sol.status), message=str(sol.message),
        cost=float(0.5 * r @ r), initial_cost=ev.trace[0].cost if ev.trace else math.nan,
        iterations=njev, nfev=nfev, n_residuals=len(r),
        parameters={s.key: parameters[s.key] for s in problem.specs},
        nuisance={s.key: parameters[s.key] for s in problem.nuisance},
        validation=validation, alignment=alignment, trace=ev.trace,
        seconds=time.perf_counter() - started, workers=workers, twin_runs=ev.twin_runs,
        evaluator=ev,
    )


def _solve(ev: _Evaluator, start: Mapping[str, float], max_nfev: int | None, ftol: float,
           xtol: float) -> tuple[Any, dict[str, float], dict[str, dict[str, Any]], FloatArray]:
    """One trust-region-reflective solve from ``start``: the solution, its values, the
    intervals and the residuals at the optimum."""
    lo, hi = ev.bounds()
    x0 = np.clip(ev.x_of(start), lo, hi)
    sol = least_squares(ev.fun, x0, jac=ev.jac, bounds=(lo, hi), method="trf",
                        x_scale=1.0, ftol=ftol, xtol=xtol, gtol=1e-10, max_nfev=max_nfev)
    vals = ev.values(sol.x)
    groups: list[FloatArray] = []
    r = ev.residuals(vals, groups=groups)
    J = np.asarray(sol.jac, dtype=float)  # trf's last Jacobian is the one at sol.x
    return sol, vals, _intervals(ev, sol.x, J, r, np.concatenate(groups)), r


# ---------------------------------------------------------------- outputs


def identified_params(result: FitResult) -> RigParams:
    """The campaign's nominal parameters with the identified rig values put in (only those
    flagged identifiable), the nuisance ones too: they are part of the fitted twin."""
    base = result.problem.logs[0].params
    entries = result.entries()
    changes = {s.key: result.values[s.key] for s in result.problem.fitted
               if s.rig and entries[s.key]["identifiable"]}
    return base.with_overrides(**changes)


def _toml(result: FitResult) -> str:
    import tomli_w

    lines = ["# rigtwin identify: the twin's parameters fitted to the hardware logs of",
             f"# {result.problem.dataset or 'the dataset'} ({result.problem.n_train} collisions,"
             f" converged = {str(result.converged).lower()}).",
             "# A [rig] table to reuse as a manifest override (docs/logs.md keys).", "#"]
    for key, entry in result.entries().items():
        ci = entry["ci95"]
        interval = (f"95 % CI [{ci[0]:.6g}, {ci[1]:.6g}]" if ci else
                    f"NOT identifiable ({entry.get('reason', '')}); nominal kept")
        role = " (nuisance)" if key in result.nuisance else ""
        lines.append(f"# {key}{role} = {entry['value']:.6g} {entry['unit']}, initial "
                     f"{entry['initial']:.6g}, {interval}")
    body = tomli_w.dumps({"rig": identified_params(result).to_manifest()})
    return "\n".join(lines) + "\n\n" + body


def write_outputs(result: FitResult, out: Path, *, page: bool = True) -> dict[str, Path]:
    """``identification.json``, ``identified.toml`` and (``page``) the fit page in ``out``."""
    from rigtwin.pipeline.storage.atomic import atomic_output

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    doc = result.as_json()
    with atomic_output(out / "identification.json") as tmp:
        tmp.write_text(json.dumps(doc, indent=2, allow_nan=True, default=float) + "\n",
                       encoding="utf-8")
    paths["json"] = out / "identification.json"
    with atomic_output(out / "identified.toml") as tmp:
        tmp.write_text(_toml(result), encoding="utf-8")
    paths["toml"] = out / "identified.toml"
    if page:
        from rigtwin.pipeline.report.fitpage import write_fit_page

        paths["page"] = write_fit_page(result, out)
    return paths


def identify(
    dataset: Path,
    out: Path,
    *,
    params: str | Sequence[str] = DEFAULT_PARAMS,
    nuisance: str | Sequence[str] = DEFAULT_NUISANCE,
    holdout: float = 0.2,
    logs: Sequence[str] = (),
    workers: int = 2,
    seed: int = 0,
    model: str = "twin",
    max_nfev: int | None = None,
    progress: bool = False,
    page: bool = True,
) -> FitResult:
    """Read ``dataset``, fit, write the outputs to ``out``; return the result."""
    specs = parse_params(params)
    records = read_logs(Path(dataset))
    problem = build_problem(records, specs=specs, nuisance=parse_nuisance(nuisance, specs),
                            holdout=holdout, seed=seed, model=model, logs=logs,
                            dataset=str(dataset))
    result = fit(problem, workers=workers, max_nfev=max_nfev, progress=progress)
    write_outputs(result, out, page=page)
    return result


# ---------------------------------------------------------------- command line


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", type=Path, help="Parquet dataset holding hardware logs")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--params", default=",".join(DEFAULT_PARAMS),
                        help="parameters to fit, comma-separated: "
                             + ", ".join(PARAMETERS) + " (default: kr,cir,cie)")
    parser.add_argument("--nuisance", default=",".join(DEFAULT_NUISANCE),
                        help="parameters fitted too but reported apart (identification.json's "
                             "\"nuisance\"), comma-separated, or none to hold them at the "
                             "nominal values (default: kc,dc, the contact law's stiffness and "
                             "damping)")
    parser.add_argument("--holdout", type=float, default=0.2,
                        help="fraction of each log's collisions held out for validation "
                             "(default 0.2)")
    parser.add_argument("--logs", nargs="+", default=[], metavar="LOG",
                        help="only these logs (manifest path or content key)")
    parser.add_argument("--workers", type=int, default=2,
                        help="processes for the twin evaluations (default 2)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the held-out split")
    parser.add_argument("--model", default="twin", choices=("twin", "physical"),
                        help="the model fitted on the robot side (default: the PyBullet twin)")
    parser.add_argument("--max-nfev", type=int, default=None,
                        help="stop after this many evaluations (reported as not converged)")
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def _print_summary(result: FitResult, out: Path) -> None:
    print(f"identify: {result.problem.n_train} collisions from {len(result.problem.logs)} logs, "
          f"{'converged' if result.converged else 'NOT converged'} after {result.nfev} "
          f"evaluations ({result.seconds:.1f} s): cost {result.initial_cost:.4g} → "
          f"{result.cost:.4g}")
    for key, e in result.entries().items():
        ci = e["ci95"]
        text = f"[{ci[0]:.4g}, {ci[1]:.4g}]" if ci else f"not identifiable: {e.get('reason')}"
        role = " (nuisance)" if key in result.nuisance else ""
        print(f"  {key + role:40s} {e['initial']:>10.4g} → {e['value']:<10.4g} 95 % CI {text}")
    v = result.validation
    if v.get("n_collisions"):
        f = v["nrmse"]["force"]
        pk = v["peak_force_error_pct"]
        print(f"  held out: {v['n_collisions']} collisions, NRMSE(F) {f['before']['mean']:.3f} → "
              f"{f['after']['mean']:.3f}, |peak-force error| {pk['before']['mean_abs']:.1f} % → "
              f"{pk['after']['mean_abs']:.1f} %")
    for warning in result.warnings:
        print(f"identify: note: {warning}", file=sys.stderr)
    print(f"identify: wrote {out / 'identification.json'}, {out / 'identified.toml'}, "
          f"{out / 'index.html'}")


def run(args: argparse.Namespace) -> int:
    if args.workers < 1:
        raise IdentifyError(f"--workers {args.workers}: must be >= 1")
    result = identify(args.dataset, args.out, params=args.params, nuisance=args.nuisance,
                      holdout=args.holdout, logs=args.logs, workers=args.workers, seed=args.seed,
                      model=args.model, max_nfev=args.max_nfev, progress=not args.quiet)
    _print_summary(result, args.out)
    return 0


def load_identified(path: Path) -> tuple[dict[str, Any], dict[str, float]]:
    """``([rig] table, load-cell values)`` of an ``identified.toml`` (and the
    ``identification.json`` beside it, for the load-cell delay, gain and offset if fitted)."""
    import tomllib

    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise PipelineError(f"{path}: cannot read the parameters ({err}); pass the "
                            "identified.toml that rigtwin identify wrote") from err
    rig = doc.get("rig")
    if not isinstance(rig, dict):
        raise PipelineError(f"{path}: no [rig] table; pass the identified.toml that rigtwin "
                            "identify wrote (or any TOML file with a [rig] table)")
    sensor: dict[str, float] = {}
    beside = path.parent / "identification.json"
    if beside.is_file():
        try:
            fitted = json.loads(beside.read_text(encoding="utf-8"))
            params = {**fitted.get("nuisance", {}), **fitted.get("parameters", {})}
        except (ValueError, AttributeError):
            params = {}
        for key in ("load_cell_delay_s", "force_gain", "force_offset_n"):
            if key in params and params[key].get("identifiable"):
                sensor[key] = float(params[key]["value"])
    return rig, sensor

