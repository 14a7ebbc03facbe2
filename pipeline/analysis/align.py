"""Alignment: each hardware collision cut into a window, paired with the twin, and time-aligned.

A collision of a log (``rigtwin.pipeline.analysis.segment``) becomes a :class:`CollisionWindow`: the
samples from ``pre_s`` before the onset to the end of its metrics window, with the robot's and the
plate's recorded state at the window's start (the twin starts there, ``initial=``) and the recorded
plate motion that drives the twin's environment in a replay (``prescribed=``).

Three things are estimated from the log, and reported, so that the twin's window run and the
recording line up sample by sample at the collision onset:

- **noise levels** per signal (:func:`noise_levels`): the high-pass residual of each signal,
  ``σ = 1.4826·MAD(Δ²x)/√6`` (a second difference of white noise has variance 6σ²; a 1 kHz
  smooth signal contributes almost nothing to it), floored at the quantum's ``q/√12`` for
  quantised encoders that sit still. They weight the identification's residuals.
- **load-cell delay** (:func:`load_cell_delay`): the load cell's time lag behind the encoders.
  The encoders alone say when the contact force acts: the robot's equation of motion
  (docs/rig.md, Model 2), ``r·F(t + d) = −Jr·θ̈r − kr·θr − (c(θr) + cir)·θ̇r``, holds with the
  recorded θr, θ̇r only at the true lag ``d``. For each trial lag the equation is a linear
  least-squares problem in ``kr`` and ``cir`` (so their nominal values' errors do not bias the
  lag); the lag with the smallest residual is the delay. It is independent of the unseen
  contact offset below, which is why the encoders are the reference.
- **contact offset** ε (:func:`contact_offset`): the plate's contact surface sits a fraction of a
  millimetre differently on every strike (``δ = r·(θr − θe + ε)``, ``rigtwin.twin.variation``),
  which the operator does not see. At the contact instant ``t_c`` (:func:`contact_instant`: the
  recorded force's jump at impact, placed within its sample interval by Model 2's impact law, moved
  back by the load-cell delay) ``δ = 0``, so ``ε = θe(t_c) − θr(t_c)``. The twin's plate is
  then driven by ``θe − ε`` so that it touches when the rig did.

:func:`pair_runs` pairs hardware collisions with the collisions of free twin runs (same
condition, parameters and commanded trajectory; collision ``k`` with collision ``k`` of the
run of that condition) and estimates each pair's residual delay by cross-correlating their
forces around the onsets (:func:`xcorr_delay`).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.analysis.segment import SegmentThresholds, split_collisions
from rigtwin.pipeline.errors import DatasetError
from rigtwin.twin.damping import Constant, DampingProfile, Hyperbolic, make_profile
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import PrescribedMotion, Signals

__all__ = [
    "AlignedPair",
    "CollisionWindow",
    "NoiseLevels",
    "collision_windows",
    "contact_offset",
    "fill_gaps",
    "force_offset",
    "load_cell_delay",
    "noise_levels",
    "nrmse",
    "pair_runs",
    "params_from_meta",
    "profile_from_meta",
    "window_delays",
    "xcorr_delay",
]

FloatArray = npt.NDArray[np.float64]

PRE_ONSET_S = 0.03
"""Window start before the onset [s]: the contact begins a sample or two before ``F ≥ F_on``,
and the twin must start free of contact (docs/metrics.md guarantees 0.1 s quiet before an onset)."""
CONTACT_LEVEL_N = 0.25
"""The force level [N] whose first crossing marks the contact instant (above noise, below the
impact's ``dc·δ̇`` jump)."""


# ---------------------------------------------------------------- parameters of a log


def params_from_meta(params: Mapping[str, Any], *, where: str = "log") -> RigParams:
    """The :class:`RigParams` a log's ``meta.params`` records (the campaign's nominal values).

    Accepts the nested ``[rig]`` layout (``RigParams.to_manifest``) and the flat one with dotted
    nested keys (``RigParams.as_flat_dict``); derived entries (``Jr_kgm2``, ``Je_kgm2``) and
    ``None`` values are skipped.
    """
    table: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for key, value in params.items():
        if value is None or key in ("Jr_kgm2", "Je_kgm2"):
            continue
        head, dot, tail = key.partition(".")
        if dot:
            nested.setdefault(head, {})[tail] = value
        elif isinstance(value, Mapping):
            nested.setdefault(key, {}).update(value)
        else:
            table[key] = value
    table.update(nested)
    try:
        return RigParams.from_manifest(table, strict=False, where=f"{where}: params")
    except ParameterError as err:
        raise DatasetError(f"{where}: the recorded rig parameters are invalid ({err}); "
                            "re-ingest the log") from err


def profile_from_meta(meta: Any, params: RigParams) -> Hyperbolic | Constant:
    """The damping profile of a log's condition, with ``params``' ``c0``/``cmax``."""
    try:
        return make_profile(meta.profile, eta=float(meta.eta), params=params,
                            damping_nms_per_rad=meta.damping_nms_per_rad)
    except ParameterError as err:
        raise DatasetError(f"log {meta.log!r}: {err}") from err


def force_offset(signals: Signals, thresholds: SegmentThresholds) -> float:
    """The load cell's zero offset [N]: the median force over the samples below ``F_off``
    (out of contact); 0 when there are none."""
    f = signals.force_n
    quiet = np.isfinite(f) & (f < thresholds.release_force_n)
    return float(np.median(f[quiet])) if quiet.any() else 0.0


# ---------------------------------------------------------------- noise


@dataclass(frozen=True, kw_only=True)
class NoiseLevels:
    """Standard deviation of each recorded signal's measurement noise (see the module doc)."""

    theta_r_rad: float
    omega_r_rad_s: float
    theta_e_rad: float
    force_n: float

    def as_dict(self) -> dict[str, float]:
        return {"theta_r_rad": self.theta_r_rad, "omega_r_rad_s": self.omega_r_rad_s,
                "theta_e_rad": self.theta_e_rad, "force_n": self.force_n}


def _noise(x: FloatArray, floor: float) -> float:
    x = x[np.isfinite(x)]
    if len(x) < 5:
        return floor
    d2 = x[2:] - 2.0 * x[1:-1] + x[:-2]
    mad = 1.4826 * float(np.median(np.abs(d2 - np.median(d2)))) / math.sqrt(6.0)
    steps = np.abs(np.diff(x))
    scale = float(np.max(np.abs(x))) or 1.0
    steps = steps[steps > 1e-9 * scale]
    quantum = float(np.min(steps)) if len(steps) else 0.0
    return max(mad, quantum / math.sqrt(12.0), floor)


def noise_levels(signals: Signals, params: RigParams | None = None) -> NoiseLevels:
    """Noise levels of a log's θr, θ̇r, θe and F (high-pass residual, quantum floor).

    The floors, for signals that never change (a plate that never moves, quantised to one
    value): each encoder's resolution ``2π/(4·counts_per_turn·gear_ratio)``/√12 (the rig's
    encoders, ``params``), 1e-4 of the load cell's range for F, 1e-3 rad/s for θ̇r.
    """
    p = params or RigParams()

    def quantum(m: Any) -> float:
        return float(2.0 * math.pi / (4.0 * m.counts_per_turn * m.gear_ratio) / math.sqrt(12.0))

    return NoiseLevels(
        theta_r_rad=_noise(signals.theta_r_rad, quantum(p.robot_motor)),
        omega_r_rad_s=_noise(signals.omega_r_rad_s, 1e-3),
        theta_e_rad=_noise(signals.theta_e_rad, quantum(p.environment_motor)),
        force_n=_noise(signals.force_n, 1e-4 * p.load_cell_range_n),
    )


# ---------------------------------------------------------------- windows


@dataclass(frozen=True, kw_only=True, eq=False)
class CollisionWindow:
    """One hardware collision's samples, from ``pre_s`` before the onset to the window's end.

    Times ``t_s`` are relative to the window's start ``t0_s`` (a log time, s from the log's first
    encoder sample), which is where a twin window run starts. ``index`` is the log sample of the
    window's first sample.
    """

    log: str
    collision: int
    t0_s: float
    t_on_s: float
    index: int
    t_s: FloatArray
    theta_r_rad: FloatArray
    omega_r_rad_s: FloatArray
    theta_e_rad: FloatArray
    omega_e_rad_s: FloatArray
    force_n: FloatArray

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    @property
    def onset_s(self) -> float:
        """The onset relative to the window start [s]."""
        return self.t_on_s - self.t0_s

    def initial(self, offset_rad: float = 0.0) -> tuple[float, float, float, float]:
        """``(θr, θ̇r, θe − ε, θ̇e)`` at the window's start: the twin's ``initial``."""
        return (float(self.theta_r_rad[0]), float(self.omega_r_rad_s[0]),
                float(self.theta_e_rad[0]) - offset_rad, float(self.omega_e_rad_s[0]))

    def prescribed(self, offset_rad: float = 0.0) -> PrescribedMotion:
        """The recorded plate motion shifted by ``−ε``: the twin's ``prescribed``."""
        return PrescribedMotion(t_s=self.t_s, theta_e_rad=self.theta_e_rad - offset_rad,
                                omega_e_rad_s=self.omega_e_rad_s)


def nrmse(pred: FloatArray, meas: FloatArray) -> float:
    """RMSE of ``pred`` against ``meas`` divided by the range of ``meas`` (NaN samples left out;
    NaN when fewer than two remain)."""
    ok = np.isfinite(pred) & np.isfinite(meas)
    if ok.sum() < 2:
        return math.nan
    span = float(np.ptp(meas[ok])) or 1.0
    return float(np.sqrt(np.mean((pred[ok] - meas[ok]) ** 2)) / span)


def fill_gaps(x: FloatArray) -> FloatArray:
    """``x`` with NaN samples replaced by linear interpolation (for driving signals only)."""
    bad = ~np.isfinite(x)
    if not bad.any():
        return x
    if bad.all():
        return np.zeros_like(x)
    idx = np.arange(len(x))
    out = x.copy()
    out[bad] = np.interp(idx[bad], idx[~bad], x[~bad])
    return out


def collision_windows(
    log: str,
    signals: Signals,
    thresholds: SegmentThresholds | None = None,
    *,
    pre_s: float = PRE_ONSET_S,
    window_s: float | None = None,
    min_window_s: float = 0.1,
) -> list[CollisionWindow]:
    """The windows of a log's collisions that the log holds in full.

    A window runs from ``t_on − pre_s`` (not before the log's start) to the metrics window's end
    ``min(t_on + W, next onset)`` (``window_s`` overrides ``W``). Collisions cut short by the
    log's end (shorter than ``min_window_s`` after the onset, or not reaching ``t_on + W``
    before the log ends) are left out. A collision that never releases is kept: its window is
    recorded in full, which is all a twin window run needs.
    """
    th = thresholds or SegmentThresholds()
    width = th.window_s if window_s is None else window_s
    t = np.asarray(signals.t_s, dtype=float)
    if len(t) < 3:
        return []
    cols = {
        "theta_r_rad": fill_gaps(np.asarray(signals.theta_r_rad, dtype=float)),
        "omega_r_rad_s": fill_gaps(np.asarray(signals.omega_r_rad_s, dtype=float)),
        "theta_e_rad": fill_gaps(np.asarray(signals.theta_e_rad, dtype=float)),
        "omega_e_rad_s": fill_gaps(np.asarray(signals.omega_e_rad_s, dtype=float)),
        "force_n": np.asarray(signals.force_n, dtype=float),
    }
    out: list[CollisionWindow] = []
    onsets = split_collisions(t, cols["force_n"], th)
    for k, col in enumerate(onsets):
        t_next = onsets[k + 1].t_on_s if k + 1 < len(onsets) else math.inf
        t_end = min(col.t_on_s + width, t_next)
        if t_end > t[-1] + 1e-9 or t_end - col.t_on_s < min_window_s:
            continue
        lo = int(np.searchsorted(t, col.t_on_s - pre_s - 1e-9, side="left"))
        hi = int(np.searchsorted(t, t_end - 1e-9, side="left"))
        sl = slice(lo, hi)
        out.append(CollisionWindow(
            log=log, collision=col.number, t0_s=float(t[lo]), t_on_s=col.t_on_s, index=lo,
            t_s=t[sl] - t[lo], **{name: arr[sl] for name, arr in cols.items()},
        ))
    return out


# ---------------------------------------------------------------- delay and contact offset


def xcorr_delay(
    reference: FloatArray, other: FloatArray, dt_s: float, *, max_lag_s: float = 0.01
) -> float:
    """The lag [s] by which ``other`` trails ``reference`` (``other(t) ≈ reference(t − lag)``).

    Normalised cross-correlation over integer lags up to ``max_lag_s``, refined to a fraction of
    a sample by a parabola through the best lag and its neighbours. NaN samples are ignored.
    """
    a = np.nan_to_num(np.asarray(reference, dtype=float) - np.nanmean(reference))
    b = np.nan_to_num(np.asarray(other, dtype=float) - np.nanmean(other))
    n = len(a)
    max_lag = max(1, min(round(max_lag_s / dt_s), n // 3))
    lags = np.arange(-max_lag, max_lag + 1)
    score = np.empty(len(lags))
    for j, lag in enumerate(lags):
        if lag >= 0:
            x, y = a[: n - lag], b[lag:]
        else:
            x, y = a[-lag:], b[: n + lag]
        denom = math.sqrt(float(np.dot(x, x)) * float(np.dot(y, y))) or 1.0
        score[j] = float(np.dot(x, y)) / denom
    best = int(np.argmax(score))
    frac = 0.0
    if 0 < best < len(lags) - 1:
        y0, y1, y2 = score[best - 1], score[best], score[best + 1]
        curv = y0 - 2.0 * y1 + y2
        if curv < 0:
            frac = 0.5 * (y0 - y2) / curv
    return float((lags[best] + frac) * dt_s)


def _robot_motion(window: CollisionWindow) -> tuple[FloatArray, FloatArray]:
    """``(θ̇r, θ̈r)`` of a window: the recorded θ̇r (the derivative of θr where it is missing) and
    its derivative after a 5-sample moving average."""
    t = window.t_s
    omega = window.omega_r_rad_s
    if not np.all(np.isfinite(omega)):
        omega = np.gradient(window.theta_r_rad, t)
    smooth = np.convolve(np.pad(omega, 2, mode="edge"), np.ones(5) / 5.0, mode="valid")
    return omega, np.gradient(smooth, t)


def _onset_span(window: CollisionWindow, before_s: float, after_s: float) -> slice:
    t = window.t_s
    lo = int(np.searchsorted(t, window.onset_s - before_s))
    hi = int(np.searchsorted(t, window.onset_s + after_s))
    return slice(lo, max(hi, lo + 3))


def _robot_regression(
    windows: Sequence[CollisionWindow], params: RigParams, profile: DampingProfile,
) -> tuple[FloatArray, FloatArray, FloatArray,
           list[tuple[FloatArray, npt.NDArray[np.bool_]]]]:
    """The samples of the equation-error regression of :func:`load_cell_delay`."""
    y_parts, th_parts, om_parts = [], [], []
    forces = []
    for w in windows:
        t = w.t_s
        omega, acc = _robot_motion(w)
        theta0 = float(np.interp(w.onset_s, t, w.theta_r_rad))
        c = profile.damping_array(w.theta_r_rad, theta0)
        # the impact's jump is left out: sampled, it sits at the sample after the contact
        # whatever the contact's sub-sample phase, which would bias the lag by up to a sample
        dt = float(np.median(np.diff(t)))
        keep = np.abs(t - contact_instant(w)) > 3.5 * dt
        keep[:8] = False  # np.roll wraps the ends round: keep them out of every lag
        keep[-8:] = False
        y_parts.append((-params.Jr_kgm2 * acc - c * omega)[keep])
        th_parts.append(w.theta_r_rad[keep])
        om_parts.append(omega[keep])
        forces.append((np.nan_to_num(w.force_n), keep))
    return (np.concatenate(y_parts), np.concatenate(th_parts), np.concatenate(om_parts),
            forces)


def load_cell_delay(
    windows: Sequence[CollisionWindow],
    params: RigParams,
    profile: DampingProfile,
    *,
    max_lag_s: float = 0.006,
) -> float:
    """The load cell's lag behind the encoders [s] over ``windows`` (one log; windows that start
    in contact, with no impact to time, are left out).

    Equation error of the robot's equation of Model 2: for a trial lag ``d``,
    ``r·F(t + d) + Jr·θ̈r + c(θr)·θ̇r = −kr·θr − cir·θ̇r`` is linear in ``kr`` and ``cir``; the
    lag whose least-squares fit leaves the smallest residual is the delay. Fitting ``kr`` and
    ``cir`` along with it keeps the estimate free of their nominal values' errors. Lags are
    tried in whole samples (interpolating a noisy force between samples would lower its noise,
    and so the residual, at every fractional lag) and refined by a parabola through the best
    three. θ̈r is the derivative of the recorded θ̇r smoothed over 5 samples. No windows: 0.
    """
    timed = _timed(windows)
    return _best_lag(timed, params, profile, max_lag_s) if timed else 0.0


def window_delays(
    windows: Sequence[CollisionWindow],
    params: RigParams,
    profile: DampingProfile,
    *,
    max_lag_s: float = 0.006,
) -> list[float]:
    """:func:`load_cell_delay` of each window on its own (those that start in contact left out):
    their spread is how well one strike times the load cell."""
    return [_best_lag([w], params, profile, max_lag_s) for w in _timed(windows)]


def _timed(windows: Sequence[CollisionWindow]) -> list[CollisionWindow]:
    return [w for w in windows if not _starts_in_contact(w)]


def _best_lag(windows: Sequence[CollisionWindow], params: RigParams, profile: DampingProfile,
              max_lag_s: float) -> float:
    y, th, om, forces = _robot_regression(windows, params, profile)
    X = np.column_stack([th, om])
    dt = float(np.median(np.diff(windows[0].t_s)))
    lags = np.arange(-max(1, round(max_lag_s / dt)), max(1, round(max_lag_s / dt)) + 1)
    rss = np.empty(len(lags))
    r = params.pinion_radius_m
    for j, lag in enumerate(lags):
        f = np.concatenate([np.roll(fo, -lag)[keep] for fo, keep in forces])
        rhs = y - r * f
        coef, *_ = np.linalg.lstsq(X, rhs, rcond=None)
        res = rhs - X @ coef
        rss[j] = float(res @ res)
    k = int(np.argmin(rss))
    frac = 0.0
    if 0 < k < len(lags) - 1:
        y0, y1, y2 = rss[k - 1], rss[k], rss[k + 1]
        curv = y0 - 2.0 * y1 + y2
        if curv > 0:
            frac = 0.5 * (y0 - y2) / curv
    return float((lags[k] + frac) * dt)


def _starts_in_contact(window: CollisionWindow, *, level_n: float = CONTACT_LEVEL_N,
                       offset_n: float = 0.0) -> bool:
    f0 = float(window.force_n[0]) - offset_n
    return math.isfinite(f0) and f0 >= level_n


def contact_instant(
    window: CollisionWindow,
    *,
    level_n: float = CONTACT_LEVEL_N,
    offset_n: float = 0.0,
    params: RigParams | None = None,
) -> float:
    """When the contact began, by the load cell's clock [s, relative to the window start].

    The first sample ``i`` whose force (less ``offset_n``) reaches ``level_n`` before the onset:
    the contact began between samples ``i − 1`` and ``i``. With ``params``, the impact law of
    Model 2 places it within that interval: right after contact ``F ≈ r·v·(dc + kc·(t − t_c))``
    (``v`` the closing speed ``θ̇r − θ̇e``), so ``t_i − t_c = (F_i/(r·v) − dc)/kc``, clipped to
    the interval. Without ``params``, linear interpolation of the level crossing.
    """
    c = _crossing(window, level_n, offset_n)
    t = window.t_s
    i = c.index
    if c.at_sample:
        return float(t[i])
    dt = float(t[i] - t[i - 1])
    if params is not None:
        r = params.pinion_radius_m
        v = float(window.omega_r_rad_s[i] - window.omega_e_rad_s[i])
        if v > 0 and params.contact_stiffness_n_per_m > 0:
            back = (c.force_n / (r * v) - params.contact_damping_ns_per_m) / (
                params.contact_stiffness_n_per_m)
            return float(t[i] - min(max(back, 0.0), dt))
    frac = (level_n - c.force_before_n) / (c.force_n - c.force_before_n)
    return float(t[i - 1] + min(max(frac, 0.0), 1.0) * dt)


@dataclass(frozen=True)
class _Crossing:
    """Where a window's force (less the offset) reached the contact level before its onset: at
    sample ``index``, from ``force_before_n`` to ``force_n``; ``at_sample``: the contact is
    placed at that sample itself (the first one, or a force that did not rise)."""

    index: int
    at_sample: bool
    force_n: float
    force_before_n: float


_CROSSINGS: weakref.WeakKeyDictionary[CollisionWindow, dict[tuple[float, float], _Crossing]] = (
    weakref.WeakKeyDictionary())
"""Per window, its crossings by ``(level, offset)``: a fit asks for each strike's contact instant
at every value of the impact law's parameters, and the crossing does not depend on them."""


def _crossing(window: CollisionWindow, level_n: float, offset_n: float) -> _Crossing:
    known = _CROSSINGS.setdefault(window, {})
    got = known.get((level_n, offset_n))
    if got is not None:
        return got
    f = np.nan_to_num(window.force_n) - offset_n
    i_on = int(np.searchsorted(window.t_s, window.onset_s - 1e-9))
    i = min(i_on, len(window.t_s) - 1)
    while i > 0 and f[i - 1] >= level_n:
        i -= 1
    at_sample = bool(i == 0 or f[i] <= f[i - 1])
    got = _Crossing(index=i, at_sample=at_sample, force_n=float(f[i]),
                    force_before_n=float(f[i - 1]) if i > 0 else math.nan)
    if len(known) > 16:
        known.clear()
    known[(level_n, offset_n)] = got
    return got


def contact_offset(
    window: CollisionWindow,
    delay_s: float = 0.0,
    *,
    level_n: float = CONTACT_LEVEL_N,
    offset_n: float = 0.0,
    params: RigParams | None = None,
) -> float:
    """ε of this strike: ``θe(t_c) − θr(t_c)``, ``t_c`` the contact instant less the delay.

    A window that starts in contact (the plate already pressing at its first sample: no impact
    to align on) has ε = 0.
    """
    if _starts_in_contact(window, level_n=level_n, offset_n=offset_n):
        return 0.0
    t_c = contact_instant(window, level_n=level_n, offset_n=offset_n, params=params) - delay_s
    t_c = min(max(t_c, 0.0), window.duration_s)
    return float(np.interp(t_c, window.t_s, window.theta_e_rad)
                 - np.interp(t_c, window.t_s, window.theta_r_rad))


# ---------------------------------------------------------------- hardware against free runs


@dataclass(frozen=True, kw_only=True, eq=False)
class AlignedPair:
    """A hardware collision and the twin collision it is compared with, aligned at the onset.

    ``twin`` is cut from the twin run with the same window as ``hardware`` around the twin's own
    onset; ``delay_s`` is the residual lag of the hardware force behind the twin's after that
    (positive: the hardware's force comes later).
    """

    condition: tuple[str, float, float | None]
    hardware: CollisionWindow
    twin: CollisionWindow
    delay_s: float


def pair_runs(
    hardware: Iterable[tuple[Any, Signals]],
    runs: Iterable[tuple[Any, Signals]],
    thresholds: SegmentThresholds | None = None,
) -> list[AlignedPair]:
    """Pair every hardware collision with the twin run of its condition.

    ``hardware`` and ``runs`` are ``(meta, signals)`` pairs (``meta`` a ``LogMeta``); a run's
    condition is ``(profile, eta, damping)``. Collision ``k`` of a hardware log is paired with
    collision ``k`` of the run (the last one when the run has fewer). Hardware collisions
    whose condition has no run are skipped.
    """
    th = thresholds or SegmentThresholds()

    def condition(meta: Any) -> tuple[str, float, float | None]:
        damping = meta.damping_nms_per_rad
        return (str(meta.profile), float(meta.eta), None if damping is None else float(damping))

    twin_windows: dict[tuple[str, float, float | None], list[CollisionWindow]] = {}
    for meta, sig in runs:
        twin_windows.setdefault(condition(meta), []).extend(
            collision_windows(str(meta.log), sig, th))
    pairs: list[AlignedPair] = []
    for meta, sig in hardware:
        cond = condition(meta)
        candidates = twin_windows.get(cond)
        if not candidates:
            continue
        for hw in collision_windows(str(meta.log), sig, th):
            tw = candidates[min(hw.collision, len(candidates)) - 1]
            n = min(len(hw.t_s), len(tw.t_s))
            hw_sl = _onset_span(hw, 0.02, 0.1)
            dt = float(np.median(np.diff(hw.t_s)))
            shift = round((tw.onset_s - hw.onset_s) / dt)
            idx = np.clip(np.arange(hw_sl.start, hw_sl.stop) + shift, 0, n - 1)
            delay = xcorr_delay(tw.force_n[idx], hw.force_n[hw_sl], dt)
            pairs.append(AlignedPair(condition=cond, hardware=hw, twin=tw, delay_s=delay))
    return pairs
