"""Per-collision metrics, per-condition statistics and the α/β comparison (``docs/metrics.md``).

The same definitions apply to a hardware log, a twin run and a run of the paper's model:

- :func:`log_trials` / :func:`trials_table` — one row per collision (``trials.csv``,
  :data:`TRIAL_COLUMNS`); a collision the ingest found holding implausible readings (masked,
  ``quality["collisions"]``) or a NaN force reading between onset and release (its peak
  unknown) is ``complete = False``, so the statistics leave it out;
- :func:`summary_table` — one row per ``source, profile, eta`` (``summary.csv``,
  :data:`SUMMARY_COLUMNS`; paper eqs. 7–8 for ``cvr``);
- :func:`comparison_table` — α and β per ``source, eta, quantity, statistic``
  (``comparison.csv``, :data:`COMPARISON_COLUMNS`; paper Tables II–IV);
- :func:`derive_constants` — the peak and medium constants ``cp(η)``, ``cm(η)`` from the
  hyperbolic trials (paper Table I procedure, :data:`CONSTANTS_COLUMNS`).

Every function that needs a log takes either a ``LogRecord`` (``rigtwin.pipeline.storage.dataset``)
or a bare ``(Signals, LogMeta)`` pair, so a test or a simulation can call it without files.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
import pandas as pd

from rigtwin.pipeline.analysis.segment import Collision, SegmentThresholds, split_collisions
from rigtwin.pipeline.errors import AnalysisError, DatasetError
from rigtwin.pipeline.storage.schema import LogMeta
from rigtwin.twin.damping import PROFILE_KINDS, Constant, DampingProfile, Hyperbolic, make_profile
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import Signals

__all__ = [
    "COMPARISON_COLUMNS",
    "CONSTANTS_COLUMNS",
    "CONSTANT_DECIMALS",
    "ID_COLUMNS",
    "METRIC_COLUMNS",
    "PAPER_TABLE_I",
    "QUANTITIES",
    "SUMMARY_COLUMNS",
    "TRIAL_COLUMNS",
    "collision_metrics",
    "comparison_table",
    "derive_constants",
    "log_trials",
    "profile_of",
    "summary_table",
    "thresholds_of",
    "trials_table",
]

FloatArray = npt.NDArray[np.float64]

ID_COLUMNS: tuple[str, ...] = (
    "source",
    "campaign",
    "log",
    "collision",
    "profile",
    "eta",
    "damping_nms_per_rad",
    "onset_s",
    "complete",
)
"""Identifying columns of a trial row (docs/metrics.md), in order."""

METRIC_COLUMNS: tuple[str, ...] = (
    "peak_force_n",
    "peak_displacement_rad",
    "peak_velocity_rad_s",
    "rms_power_w",
    "damping_at_peak_nms_per_rad",
)
"""Per-collision metrics (docs/metrics.md), in order."""

TRIAL_COLUMNS: tuple[str, ...] = ID_COLUMNS + METRIC_COLUMNS
"""Columns of ``trials.csv``, in order."""

QUANTITIES: dict[str, str] = {
    "peak_force": "peak_force_n",
    "peak_displacement": "peak_displacement_rad",
    "peak_velocity": "peak_velocity_rad_s",
    "rms_power": "rms_power_w",
}
"""Summary quantity → trial column, in the order of the summary table."""

SUMMARY_KEYS: tuple[str, ...] = ("source", "profile", "eta")
"""What one summary row is per (docs/metrics.md)."""

SUMMARY_COLUMNS: tuple[str, ...] = (
    "source",
    "campaign",
    "profile",
    "eta",
    "damping_nms_per_rad",
    "n",
    *(f"{q}_{s}" for q in QUANTITIES for s in ("mean", "std", "cv")),
    "cvr",
)
"""Columns of ``summary.csv``, in order. ``campaign`` joins the campaigns pooled in a row with
``;``; ``damping_nms_per_rad`` is the constant damping (empty for hyperbolic; the mean if logs
of one condition used different values)."""

COMPARISON_QUANTITIES: tuple[str, ...] = (*QUANTITIES, "cvr")
COMPARISON_COLUMNS: tuple[str, ...] = (
    "source",
    "eta",
    "quantity",
    "statistic",
    "hyperbolic",
    "medium_constant",
    "peak_constant",
    "alpha_pct",
    "beta_pct",
)
"""Columns of ``comparison.csv``, in order: the statistic of each profile, then α and β."""

CONSTANTS_COLUMNS: tuple[str, ...] = (
    "source",
    "eta",
    "n",
    "cp_nms_per_rad",
    "cm_nms_per_rad",
    "paper_cp_nms_per_rad",
    "paper_cm_nms_per_rad",
)
"""Columns of :func:`derive_constants`' table, in order."""

CONSTANT_DECIMALS = 4
"""Derived ``cp``/``cm`` are rounded to this many decimals [N·m·s/rad] before they are run
(``rigtwin simulate``'s protocol), so they read well in log names and keys do not hinge on the
last bits of a float."""

PAPER_TABLE_I: dict[float, tuple[float, float]] = {
    0.0: (0.2, 0.2),
    0.5: (1.0, 0.6),
    1.0: (1.6, 0.9),
    1.5: (2.18, 1.19),
}
"""The paper's Table I: η → (cp, cm) [N·m·s/rad]."""


class _HasLog(Protocol):
    @property
    def meta(self) -> LogMeta: ...

    def signals(self) -> Signals: ...


LogLike = _HasLog | tuple[Signals, LogMeta]


# ---------------------------------------------------------------- per log


def thresholds_of(meta: LogMeta) -> SegmentThresholds:
    """The log's segmentation thresholds (``meta.thresholds``; empty → the defaults)."""
    return SegmentThresholds.from_mapping(meta.thresholds)


def _param(params: Mapping[str, Any], name: str) -> float:
    value = params.get(name)
    if value is None:
        return float(getattr(RigParams(), name))
    return float(value)


def profile_of(meta: LogMeta) -> Hyperbolic | Constant:
    """The condition's damping profile, with the campaign's nominal ``c0``/``cmax``.

    Parameters missing from ``meta.params`` take docs/rig.md's defaults.
    """
    params = RigParams(
        c0_nms_per_rad=_param(meta.params, "c0_nms_per_rad"),
        cmax_nms_per_rad=_param(meta.params, "cmax_nms_per_rad"),
    )
    try:
        return make_profile(
            meta.profile, eta=meta.eta, params=params, damping_nms_per_rad=meta.damping_nms_per_rad
        )
    except ParameterError as err:
        raise DatasetError(f"log {meta.log!r} ({meta.campaign}): {err}") from err


def _velocity(t: FloatArray, theta: FloatArray, omega: FloatArray) -> FloatArray:
    """The logged velocity; where it is missing (NaN), the numerical derivative of θr."""
    missing = np.isnan(omega)
    if not missing.any():
        return omega
    derived = np.gradient(theta, t) if len(t) > 1 else np.zeros_like(theta)
    return np.where(missing, derived, omega)


def _nanmax(values: FloatArray) -> float:
    if values.size == 0 or np.all(np.isnan(values)):
        return math.nan
    return float(np.nanmax(values))


def _uniform_grid(t_on: float, t_end: float, dt: float) -> FloatArray:
    """``t_on + k·dt`` for every ``k`` with ``t_on + k·dt < t_end`` (at least ``t_on``)."""
    count = max(math.floor((t_end - t_on) / dt - 1e-9) + 1, 1)
    return np.asarray(t_on + dt * np.arange(count), dtype=np.float64)


def collision_metrics(
    t: FloatArray,
    theta: FloatArray,
    omega: FloatArray,
    force: FloatArray,
    collision: Collision,
    *,
    profile: DampingProfile,
    kr_nm_per_rad: float,
    cir_nms_per_rad: float,
    dt_s: float,
) -> dict[str, float]:
    """The metrics of one collision (docs/metrics.md, "Per collision").

    - ``peak_force_n``: max ``F`` over ``[t_on, t_off]``;
    - ``peak_displacement_rad``: max ``|θr − θr(t_on)|`` over the window;
    - ``peak_velocity_rad_s``: max ``|θ̇r|`` over the window (``omega`` is the logged velocity);
    - ``rms_power_w``: ``sqrt(mean(P²))`` over the window on a uniform grid of step ``dt_s``
      (θr and θ̇r linearly interpolated onto it), ``P = τr·θ̇r`` with the controller torque of
      paper eq. 5, ``τr = (c(t) + cir)·θ̇r + kr·θr``, ``c(t)`` the profile's damping at θr(t)
      (hyperbolic: ``θ0 = θr(t_on)``);
    - ``damping_at_peak_nms_per_rad``: the profile's damping at the angle of the peak
      displacement (Table I's ``cp`` is its mean over hyperbolic trials).
    """
    win = collision.window
    theta0 = float(theta[collision.i_on])
    disp = np.abs(theta[win] - theta0)
    peak_disp = _nanmax(disp)
    if math.isnan(peak_disp):
        damping_at_peak = math.nan
    else:
        theta_peak = float(theta[win][int(np.nanargmax(disp))])
        damping_at_peak = float(profile.damping(theta_peak, theta0))

    grid = _uniform_grid(collision.t_on_s, collision.t_end_s, dt_s)
    grid = grid[grid <= t[-1] + 1e-9]  # a window cut by the end of the log: only what was logged
    lo, hi = collision.i_on, max(collision.i_end, collision.i_on + 1)
    hi = min(hi + 1, len(t))  # one sample past the window so interpolation near its end is exact
    th_g = np.interp(grid, t[lo:hi], theta[lo:hi])
    om_g = np.interp(grid, t[lo:hi], omega[lo:hi])
    c_g = profile.damping_array(th_g, theta0)
    tau = (c_g + cir_nms_per_rad) * om_g + kr_nm_per_rad * th_g
    power = tau * om_g
    rms = float(np.sqrt(np.mean(power * power))) if power.size else math.nan

    return {
        "peak_force_n": _nanmax(force[collision.contact]),
        "peak_displacement_rad": peak_disp,
        "peak_velocity_rad_s": _nanmax(np.abs(omega[win])),
        "rms_power_w": rms,
        "damping_at_peak_nms_per_rad": damping_at_peak,
    }


def _sample_period(t: FloatArray) -> float:
    if len(t) < 2:
        return 1e-3
    return float(np.median(np.diff(t)))


def log_trials(
    signals: Signals,
    meta: LogMeta,
    *,
    thresholds: SegmentThresholds | None = None,
) -> pd.DataFrame:
    """One row per collision of one log (:data:`TRIAL_COLUMNS`), from bare signals and metadata.

    ``thresholds`` defaults to the log's own (``meta.thresholds``). ``kr`` and ``cir`` are the
    campaign's nominal values from ``meta.params``; the RMS power's grid step is the log's
    median sample period. ``onset_s`` is ``t_on`` on the log's time axis, which starts at the
    log's first encoder sample (pipeline/storage/schema.py).
    """
    th = thresholds or thresholds_of(meta)
    t = np.asarray(signals.t_s, dtype=np.float64)
    force = np.asarray(signals.force_n, dtype=np.float64)
    theta = np.asarray(signals.theta_r_rad, dtype=np.float64)
    omega = _velocity(t, theta, np.asarray(signals.omega_r_rad_s, dtype=np.float64))
    collisions = split_collisions(t, force, th)
    profile = profile_of(meta)
    kr = _param(meta.params, "kr_nm_per_rad")
    cir = _param(meta.params, "cir_nms_per_rad")
    dt = _sample_period(t)
    damping = math.nan if meta.damping_nms_per_rad is None else float(meta.damping_nms_per_rad)
    # a collision holding a masked implausible reading (an inf, say) or a NaN reading between
    # onset and release is left out of the statistics as an incomplete one is: its metrics
    # would rest on interpolated samples, its peak force is unknown
    implausible = _implausible_onsets(meta.quality)
    rows = []
    for c in collisions:
        row: dict[str, Any] = {
            "source": meta.source,
            "campaign": meta.campaign,
            "log": meta.log,
            "collision": c.number,
            "profile": meta.profile,
            "eta": float(meta.eta),
            "damping_nms_per_rad": damping,
            "onset_s": c.t_on_s,
            "complete": c.complete and not any(abs(c.t_on_s - t) <= dt for t in implausible),
        }
        row.update(
            collision_metrics(
                t, theta, omega, force, c,
                profile=profile, kr_nm_per_rad=kr, cir_nms_per_rad=cir, dt_s=dt,
            )
        )
        rows.append(row)
    return _typed_trials(pd.DataFrame(rows, columns=list(TRIAL_COLUMNS)))


def _implausible_onsets(quality: Mapping[str, Any]) -> list[float]:
    """Onsets [s] of the collisions the ingest found holding implausible readings (masked;
    ``quality["collisions"][*]["implausible"]``) or a NaN force reading between onset and
    release (``nan_at_peak``)."""
    items = quality.get("collisions", []) if isinstance(quality, Mapping) else []
    return [float(item["t_on_s"]) for item in items
            if isinstance(item, Mapping) and (item.get("implausible") or item.get("nan_at_peak"))]


def _typed_trials(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.astype(
        {
            "collision": "int64",
            "eta": "float64",
            "damping_nms_per_rad": "float64",
            "onset_s": "float64",
            "complete": "bool",
            **dict.fromkeys(METRIC_COLUMNS, "float64"),
        }
    )


def trials_table(
    records: Iterable[LogLike],
    *,
    thresholds: SegmentThresholds | None = None,
) -> pd.DataFrame:
    """Every collision of every log (``trials.csv``; :data:`TRIAL_COLUMNS`).

    ``records`` are ``LogRecord``\\ s (anything with ``.meta`` and ``.signals()``) or
    ``(Signals, LogMeta)`` pairs. ``thresholds`` overrides each log's own.
    """
    frames = []
    for record in records:
        if isinstance(record, tuple):
            signals, meta = record
        else:
            signals, meta = record.signals(), record.meta
        frames.append(log_trials(signals, meta, thresholds=thresholds))
    frames = [f for f in frames if len(f)]
    if not frames:
        return _typed_trials(pd.DataFrame(columns=list(TRIAL_COLUMNS)))
    return pd.concat(frames, ignore_index=True)


# ---------------------------------------------------------------- per condition


def _join_unique(values: pd.Series) -> str:
    return ";".join(sorted({str(v) for v in values}))


def summary_table(trials: pd.DataFrame) -> pd.DataFrame:
    """Per-condition statistics (``summary.csv``; :data:`SUMMARY_COLUMNS`), paper eqs. 7–8.

    One row per ``source, profile, eta`` over the *complete* collisions: for each quantity
    ``<q>_mean``, ``<q>_std`` (ddof = 1), ``<q>_cv = std / mean``; ``n`` complete collisions;
    ``cvr = peak_force_cv + peak_velocity_cv + peak_displacement_cv``. A condition whose
    collisions are all incomplete keeps its row with ``n = 0`` and empty statistics.
    """
    missing = [c for c in TRIAL_COLUMNS if c not in trials.columns]
    if missing:
        raise AnalysisError(f"summary_table: the trials table lacks column(s) {missing}")
    rows = []
    for key, group in trials.groupby(list(SUMMARY_KEYS), sort=True):
        source, profile, eta = key
        done = group[group["complete"].astype(bool)]
        damping = group["damping_nms_per_rad"].astype(float)
        row: dict[str, Any] = {
            "source": source,
            "campaign": _join_unique(group["campaign"]),
            "profile": profile,
            "eta": float(eta),
            "damping_nms_per_rad": float(damping.mean()) if damping.notna().any() else math.nan,
            "n": len(done),
        }
        for q, column in QUANTITIES.items():
            values = done[column].astype(float)
            mean = float(values.mean()) if len(values) else math.nan
            std = float(values.std(ddof=1)) if len(values) > 1 else math.nan
            row[f"{q}_mean"] = mean
            row[f"{q}_std"] = std
            row[f"{q}_cv"] = std / mean if mean else math.nan
        row["cvr"] = row["peak_force_cv"] + row["peak_velocity_cv"] + row["peak_displacement_cv"]
        rows.append(row)
    frame = pd.DataFrame(rows, columns=list(SUMMARY_COLUMNS))
    return frame.astype({"n": "int64", "eta": "float64", "damping_nms_per_rad": "float64"})


def _pct(h: float, ref: float) -> float:
    if not (math.isfinite(h) and math.isfinite(ref)) or ref == 0:
        return math.nan
    return 100.0 * (h - ref) / ref


def comparison_table(summary: pd.DataFrame) -> pd.DataFrame:
    """α and β per ``source, eta, quantity, statistic`` (``comparison.csv``), paper Tables II–IV.

    ``alpha_pct = 100·(h − cm)/cm``, ``beta_pct = 100·(h − cp)/cp`` with ``h``, ``cm``, ``cp``
    the statistic of the hyperbolic, medium- and peak-constant conditions at that η. Quantities
    in the order of :data:`COMPARISON_QUANTITIES`; statistics ``mean`` and ``std`` (``value``
    for ``cvr``). Rows exist for every (source, η) with a hyperbolic condition; a missing
    constant condition leaves its column and its α or β empty. Negative: the hyperbolic profile
    reduced it.
    """
    rows = []
    for (source, eta), group in summary.groupby(["source", "eta"], sort=True):
        by_profile = {p: g.iloc[0] for p, g in group.groupby("profile")}
        if "hyperbolic" not in by_profile:
            continue
        stats: list[tuple[str, str, str]] = [
            (q, s, f"{q}_{s}") for q in QUANTITIES for s in ("mean", "std")
        ]
        stats.append(("cvr", "value", "cvr"))
        for quantity, statistic, column in stats:
            values = {
                p.value: float(by_profile[p][column]) if p in by_profile else math.nan
                for p in PROFILE_KINDS
            }
            h = values["hyperbolic"]
            rows.append(
                {
                    "source": source,
                    "eta": float(eta),
                    "quantity": quantity,
                    "statistic": statistic,
                    **values,
                    "alpha_pct": _pct(h, values["medium_constant"]),
                    "beta_pct": _pct(h, values["peak_constant"]),
                }
            )
    return pd.DataFrame(rows, columns=list(COMPARISON_COLUMNS))


# ---------------------------------------------------------------- Table I


def derive_constants(
    trials: pd.DataFrame,
    *,
    c0_nms_per_rad: float = RigParams().c0_nms_per_rad,
    etas: Sequence[float] | None = None,
) -> pd.DataFrame:
    """The peak and medium constants from hyperbolic trials (paper Table I procedure, docs/rig.md).

    Per ``source, eta``: ``cp(η)`` = mean of ``damping_at_peak_nms_per_rad`` over the complete
    hyperbolic collisions at that η; ``cm(η) = (cp(η) + c0)/2``. ``c0`` is the campaign's
    nominal minimum damping. The paper's Table I values sit beside (empty for other η).
    ``etas`` restricts (and orders) the η values; an η without complete hyperbolic collisions
    raises, naming it.
    """
    hyper = trials[(trials["profile"] == "hyperbolic") & trials["complete"].astype(bool)]
    sources = sorted(set(hyper["source"]))
    if not sources and etas:
        raise AnalysisError(
            "derive_constants: no complete hyperbolic collision in the trials; the constants "
            "are derived from hyperbolic runs, so run or record those first"
        )
    rows = []
    for source in sources:
        mine = hyper[hyper["source"] == source]
        wanted = sorted(set(mine["eta"].astype(float))) if etas is None else list(etas)
        for eta in wanted:
            at = mine[np.isclose(mine["eta"].astype(float), eta)]
            if at.empty:
                raise AnalysisError(
                    f"derive_constants: no complete hyperbolic collision at eta = {eta:g} "
                    f"(source {source!r}); run or record more cycles of that condition"
                )
            cp = float(at["damping_at_peak_nms_per_rad"].mean())
            paper = _paper_row(eta)
            rows.append(
                {
                    "source": source,
                    "eta": float(eta),
                    "n": len(at),
                    "cp_nms_per_rad": cp,
                    "cm_nms_per_rad": (cp + c0_nms_per_rad) / 2.0,
                    "paper_cp_nms_per_rad": paper[0],
                    "paper_cm_nms_per_rad": paper[1],
                }
            )
    return pd.DataFrame(rows, columns=list(CONSTANTS_COLUMNS))


def _paper_row(eta: float) -> tuple[float, float]:
    for key, value in PAPER_TABLE_I.items():
        if math.isclose(key, eta, abs_tol=1e-9):
            return value
    return (math.nan, math.nan)
