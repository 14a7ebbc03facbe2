"""From a :class:`RawLog` to the canonical trial table: checks, clock, resampling, collisions.

Checks (a failure refuses the log, naming the stream, sample and time): sample times must be
finite and increase strictly (a time that goes backwards or repeats is reported with where it
happens); readings must be physically plausible (``plausible.py``: isolated implausible readings
are masked, flagged ``implausible:<stream>`` and counted per collision as
``implausible_readings``; more refuse the log); the resampled grid may not be longer than
:data:`GRID_FACTOR` × the encoder samples (a clock jump is refused, naming where it happens,
instead of filling memory with an empty grid). Flags (the log lands, the flag is recorded): gaps
longer than 1.5× a stream's nominal (median) period, with their count and the longest; NaN and
saturated load-cell readings (``|F| ≥ 98 %`` of ``load_cell_range_n``), per collision; missing
readings; a CSV row cut off at the end of a file, or the files of a log of separate files
ending at different times (``truncated``, with ``uneven_ends``). Per collision, a NaN reading
between onset and release is ``nan_at_peak`` (its peak is unknown: the analysis leaves it out of
the statistics, as it does a collision holding a masked implausible reading such as an inf).

Resampling onto a uniform grid (default 1 kHz) from the first instant both encoders have a
sample (``t_s = 0`` there) to the last:

- encoders (θ, θ̇, torque): linear interpolation;
- force: **peaks are preserved exactly**. Grid sample ``k`` owns the bin
  ``[t_k − T/2, t_k + T/2)``; its value is the *maximum* of the load-cell readings in the bin
  (NaN if one of them is NaN, null if all are missing). A bin without a reading takes the linear
  interpolation of its neighbours, or null where it lies in a gap or outside the recording. So
  every reading falls in exactly one bin, no output exceeds the readings around it, and the
  maximum over any run of whole bins equals the maximum of the readings in them: a collision's
  peak force survives resampling unchanged and is displaced by at most T/2.

What needs the whole log is computed first and kept small (the resampled force and its null
mask for the collision split, gaps, plausibility counts, the clock fit); the table's rows are then
made :data:`CHUNK_SAMPLES` at a time by :attr:`Processed.batches` (each column of a row depends
on that row alone, a derived θ̇ on its two neighbours), the same rows for any chunk size.
Per-collision counts are searches in sorted times, so the whole is linear in the log's length.

The damping column is the profile's damping at each sample (paper eq. 1 for the hyperbolic
profile, ``θ0`` latched at each collision's onset, 0 before the first one; docs/rig.md).
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from rigtwin.pipeline.analysis.segment import Collision, SegmentThresholds, split_collisions
from rigtwin.pipeline.ingest.base import (
    JointSamples,
    LogRefusedError,
    RawLog,
    WrenchSamples,
    number_of,
)
from rigtwin.pipeline.ingest.clock import contact_times, estimate_offset, force_onsets
from rigtwin.pipeline.ingest.plausible import (
    Masked,
    PlausibilityBounds,
    check_joint,
    check_load_cell,
    times_problem,
)
from rigtwin.pipeline.storage.schema import TRIAL_SCHEMA
from rigtwin.twin.damping import make_profile
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import SIGNAL_COLUMNS

__all__ = ["Processed", "process"]

FloatArray = npt.NDArray[np.float64]
SATURATION_FRACTION = 0.98
GAP_FACTOR = 1.5
CHUNK_SAMPLES = 262_144
"""Rows of the canonical table made and written at a time (one Parquet row group each)."""
_BIN_BLOCK = 1 << 18
"""Readings put into their force bins at a time (``_bin_max``)."""
GAP_SPANS_LISTED = 50
"""How many gap spans a stream's quality metadata lists (``spans_s``: the first ones; its
``count`` says how many there are). The per-collision ``gap`` flag looks at every gap."""
GRID_FACTOR = 4.0
"""The resampled table may hold at most this many times the samples of the longer encoder
stream (plus one second): beyond it a time jump, not a recording, sets the grid's length."""


@dataclass(frozen=True, kw_only=True, eq=False)
class Processed:
    """The canonical table of a log, made ``chunk`` rows at a time by ``batches(chunk)`` (the
    same rows for any chunk size), and what was found on the way."""

    batches: Callable[..., Iterator[pa.RecordBatch]]
    rows: int
    collisions: list[Collision]
    clock_offset_s: float | None
    quality: dict[str, Any]
    flags: list[str]

    @property
    def table(self) -> pa.Table:
        """The whole table at once (for small logs and tests)."""
        return pa.Table.from_batches(list(self.batches(max(self.rows, 1))), schema=TRIAL_SCHEMA)


def _times_problems(name: str, s: JointSamples | WrenchSamples, reference: str) -> list[str]:
    d = np.diff(s.t_s)
    problems = []
    for mask, what in ((d < 0, "go backwards"), (d == 0, "repeat")):
        where = np.flatnonzero(mask)
        if len(where) == 0:
            continue
        i = int(where[0]) + 1
        places = ", ".join(f"{s.where} {number_of(s.index, int(k) + 1)}" for k in where[:5])
        more = f" (and {len(where) - 5} more)" if len(where) > 5 else ""
        problems.append(
            f"{s.source} ({name}): sample times {what} at {len(where)} place"
            f"{'s' if len(where) > 1 else ''}: {places}{more}; first at {s.where} "
            f"{number_of(s.index, i)}: t = {s.t_s[i]:.6f} s after t = {s.t_s[i - 1]:.6f} s (times "
            f"from {reference}); the recorder's clock stepped: fix or cut the log there and "
            "ingest it again")
    return problems


def _sign_problems(lc: WrenchSamples, onset_force_n: float) -> list[str]:
    """A load cell whose readings beyond ±F_on are mostly negative reads tension positive (or is
    wired the other way round): docs/logs.md wants compression positive."""
    f = lc.force_n[np.isfinite(lc.force_n)]
    strong = np.abs(f) > onset_force_n
    negative = int(np.count_nonzero(f[strong] < 0))
    if not strong.any() or negative <= 0.5 * int(strong.sum()):
        return []
    return [f"{lc.source} (load_cell): the force is mostly negative ({negative} of "
            f"{int(strong.sum())} readings beyond ±{onset_force_n:g} N are below "
            f"-{onset_force_n:g} N, down to {float(f.min()):.3g} N); docs/logs.md wants "
            "compression positive: set scale = -1 in [channels.load_cell] (or flip the sign "
            "of the scale it has)"]


def _gaps(s: JointSamples | WrenchSamples) -> tuple[dict[str, Any], FloatArray]:
    """One stream's gaps: their summary for the quality metadata (``count``, ``longest_s``, the
    first :data:`GAP_SPANS_LISTED` spans) and the span ``(a, b)`` [s, the stream's times] of
    every one of them (for the per-collision ``gap`` flag)."""
    d = np.diff(s.t_s)
    nominal = float(np.median(d)) if len(d) else 0.0
    big = np.flatnonzero(d > GAP_FACTOR * nominal) if nominal > 0 else np.zeros(0, int)
    out: dict[str, Any] = {"nominal_period_s": nominal, "count": len(big),
                           "longest_s": float(d[big].max()) if len(big) else 0.0}
    spans = np.column_stack((s.t_s[big], s.t_s[big + 1])).reshape(-1, 2)
    if len(big):
        out["first_at_s"] = float(s.t_s[big[0]])
        out["spans_s"] = spans[:GAP_SPANS_LISTED].tolist()
    return out, spans


def _jump_problem(name: str, s: JointSamples | WrenchSamples, gap: dict[str, Any], n: int,
                  rate_hz: float) -> str:
    d = np.diff(s.t_s)
    k = int(np.argmax(d)) + 1
    return (f"{s.source} ({name}): the sample times jump by {gap['longest_s']:.6g} s at "
            f"{s.where} {number_of(s.index, k)} (t = {s.t_s[k - 1]:.6f} s → {s.t_s[k]:.6f} s); "
            f"resampled at {rate_hz:g} Hz the log would hold {n} samples for {len(s.t_s)} "
            "recorded: the recorder's clock stepped: fix or cut the log there and ingest it "
            "again")


def _uneven_ends(streams: dict[str, JointSamples | WrenchSamples], t_force: FloatArray,
                 gaps: dict[str, dict[str, Any]], residual_s: float) -> dict[str, Any] | None:
    """How the files of a log of separate files end, when one ends early: an encoder file
    before the other, or the load cell before both encoders (what a file cut at a line end
    looks like; the other files' tail is then lost without a trace). ``None`` when they end
    within one and a half sample periods of each other (plus the clock fit's largest residual
    for the load cell). Times on the encoders' axis [s]."""
    tolerance = GAP_FACTOR * max(float(g["nominal_period_s"]) for g in gaps.values())
    ends = {"robot": float(streams["robot"].t_s[-1]),
            "environment": float(streams["environment"].t_s[-1]),
            "load_cell": float(t_force[-1])}
    last = max(ends["robot"], ends["environment"])
    short = {name: last - ends[name] for name in ("robot", "environment")
             if last - ends[name] > tolerance}
    grid_end = min(ends["robot"], ends["environment"])
    if grid_end - ends["load_cell"] > tolerance + residual_s:
        short["load_cell"] = last - ends["load_cell"]
    if not short:
        return None
    return {"ends_s": ends, "short_by_s": short, "tolerance_s": tolerance,
            "files": {name: Path(streams[name].source).name for name in short}}


def _bin_max(grid: FloatArray, t: FloatArray, f: FloatArray, missing: npt.NDArray[np.bool_],
             nominal_s: float, rate_hz: float,
             block: int = _BIN_BLOCK) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Force on ``grid`` by bin maxima (module docstring); returns values (NaN where null) and
    the null mask.

    Written to hold few log-long arrays at once: a selection that keeps every reading is not
    copied, and what is done with is dropped."""
    n = len(grid)
    b = t - grid[0]
    b *= rate_hz
    b += 0.5
    np.floor(b, out=b)
    b = b.astype(np.int64)
    real = (b >= 0) & (b < n) & ~missing
    is_nan = np.isnan(f)
    finite = real & ~is_nan
    every = bool(finite.all())
    out = np.full(n, -np.inf)
    has = np.zeros(n, dtype=bool)
    nan_bin = np.zeros(n, dtype=bool)
    nan_bin[b[real & is_nan]] = True
    del real, is_nan
    if finite.any():
        bb = b if every else b[finite]
        ff = f if every else f[finite]
        del b
        # bins in order (times increase); a bin cut by a block's edge takes the larger part
        for lo in range(0, len(bb), block):
            part = bb[lo:lo + block]
            starts = np.flatnonzero(np.r_[True, part[1:] != part[:-1]])
            bins = part[starts]
            out[bins] = np.maximum(out[bins], np.maximum.reduceat(ff[lo:lo + block],
                                                                  starts))
        has[bb] = True
        del bb, ff
    else:
        del b
    value = out  # filled in place: NaN where no reading
    value[~has] = np.nan
    del out
    value[nan_bin] = np.nan
    null = ~(has | nan_bin)
    del has, nan_bin
    if finite.any():
        tv, fv = (t, f) if every else (t[finite], f[finite])
        empty = np.flatnonzero(null)
        k = np.searchsorted(tv, grid[empty])
        ok = (k > 0) & (k < len(tv))
        kk = np.clip(k, 1, len(tv) - 1)
        ok &= (tv[kk] - tv[kk - 1]) <= GAP_FACTOR * nominal_s
        fill = empty[ok]
        value[fill] = np.interp(grid[fill], tv, fv)
        null[fill] = False
    return value, null


def _at_least(f: FloatArray, limit: float) -> npt.NDArray[np.bool_]:
    """``|f| ≥ limit`` with NaN read as 0, without a log-long float temporary."""
    out = (f >= limit) | (f <= -limit)
    if limit <= 0:
        out |= np.isnan(f)
    return out


def _search_shifted(sorted_t: FloatArray, shift: float, x: float) -> int:
    """``np.searchsorted(sorted_t + shift, x)`` without making ``sorted_t + shift`` (each
    probed element is shifted as that array would hold it)."""
    return bisect.bisect_left(sorted_t, x, key=lambda v: v + shift)


def _count_in(sorted_t: FloatArray, lo: float, hi: float) -> int:
    """How many of the sorted times lie in ``[lo, hi)``."""
    return int(np.searchsorted(sorted_t, hi, side="left")
               - np.searchsorted(sorted_t, lo, side="left"))


def _overlaps(spans: FloatArray, lo: float, hi: float) -> bool:
    """Whether one of the time-ordered, disjoint spans ``(a, b)`` has ``a < hi`` and ``b > lo``."""
    k = int(np.searchsorted(spans[:, 1], lo, side="right"))
    return k < len(spans) and bool(spans[k, 0] < hi)


MOTION_FACTOR = 20.0
"""How far a joint's recorded span may exceed (or, for the plate, fall short of) what the
manifest's trajectory moves the plate peak to peak, before the conversion is called wrong."""


def _motion_problem(name: str, s: JointSamples, rig: RigParams,
                    notes: Mapping[str, Any]) -> str | None:
    """A span of motion the trajectory cannot produce: radians read as counts (a span a
    million times too small) or as degrees, counts read as radians (far too large)."""
    theta = s.theta_rad[np.isfinite(s.theta_rad)]
    if len(theta) < 2 or len(s.t_s) < 2:
        return None
    lo, hi = np.percentile(theta, [1.0, 99.0])  # a spike is masked later, not a unit
    span = float(hi - lo)
    expected = 2.0 * rig.trajectory.amplitude_rad
    covers = float(s.t_s[-1] - s.t_s[0]) * rig.trajectory.frequency_hz >= 1.0
    too_big = span > MOTION_FACTOR * expected
    too_small = name == "environment" and covers and span < expected / MOTION_FACTOR
    if not (too_big or too_small):
        return None
    channels = notes.get("channels") or {}
    mapping = channels.get(name, {}) if isinstance(channels, Mapping) else {}
    unit = (mapping.get("units") or {}).get("position", "rad") if isinstance(
        mapping, Mapping) else "rad"
    scale = (mapping.get("scales") or {}).get("position", 1.0) if isinstance(
        mapping, Mapping) else 1.0
    what = "far more" if too_big else "far less"
    return (f"{s.source} ({name}): the joint's angle spans {span:.3g} rad (1st to 99th "
            f"percentile), {what} than the "
            f"manifest's trajectory allows (the plate moves {expected:.3g} rad peak to peak, "
            f"[rig] trajectory and gear ratio); the position is read in {unit!r} with scale "
            f"{scale:g}: check [channels.{name}] position_unit (rad, deg, qc, ...) and "
            "position_scale")


def process(raw: RawLog, *, rig: RigParams, profile: str, eta: float,
            damping_nms_per_rad: float | None, thresholds: SegmentThresholds,
            rate_hz: float = 1000.0, where: str = "",
            bounds: PlausibilityBounds | None = None,
            chunk_samples: int = CHUNK_SAMPLES) -> Processed:
    """Check, align, resample and segment one log (module docstring); raise LogRefusedError."""
    bounds = bounds or PlausibilityBounds()
    streams: dict[str, JointSamples | WrenchSamples] = {
        "robot": raw.robot, "environment": raw.environment, "load_cell": raw.load_cell}
    problems = [p for name, s in streams.items() if (p := times_problem(name, s)) is not None]
    if problems:
        raise LogRefusedError(where, problems)
    problems = [p for name, s in (("robot", raw.robot), ("environment", raw.environment))
                if (p := _motion_problem(name, s, rig, raw.notes)) is not None]
    if problems:
        raise LogRefusedError(where, problems)
    robot_ok, robot_masked, robot_refusal = check_joint("robot", raw.robot, rig.robot_motor,
                                                        bounds)
    env_ok, env_masked, env_refusal = check_joint("environment", raw.environment,
                                                  rig.environment_motor, bounds)
    lc_ok, lc_masked, lc_refusal = check_load_cell(raw.load_cell, rig.load_cell_range_n, bounds)
    problems = [p for p in (robot_refusal, env_refusal, lc_refusal) if p is not None]
    if problems:
        raise LogRefusedError(where, problems)
    masked: dict[str, Masked] = {"robot": robot_masked, "environment": env_masked,
                                 "load_cell": lc_masked}
    streams = {"robot": robot_ok, "environment": env_ok, "load_cell": lc_ok}
    for name, s in streams.items():
        if len(s.t_s) < 2:
            problems.append(f"{s.source} ({name}): {len(s.t_s)} samples; too short to ingest")
            continue
        own = name == "load_cell" and raw.force_clock == "own"
        problems += _times_problems(name, s, "the load cell's first sample, on its own clock"
                                    if own else "the log's first robot sample")
    problems += _sign_problems(lc_ok, thresholds.onset_force_n)
    if problems:
        raise LogRefusedError(where, problems)
    notes = dict(raw.notes)
    channels = notes.pop("channels", None)
    quality: dict[str, Any] = {"form": raw.form, "notes": notes}
    if channels is not None:
        quality["channels"] = channels
    flags: list[str] = []
    found = {name: _gaps(s) for name, s in streams.items()}
    gaps = {name: summary for name, (summary, _) in found.items()}
    gap_spans = {name: spans for name, (_, spans) in found.items()}
    del found
    quality["gaps"] = gaps
    for name, g in gaps.items():
        if g["count"]:
            flags.append(f"gaps:{name}")
    if notes.get("truncated_last_row"):
        flags.append("truncated")
    if notes.get("recovered"):
        flags.append("recovered")

    robot, env, lc = robot_ok, env_ok, lc_ok
    t_force = lc.t_s
    force_shift_s = 0.0
    offset: float | None = None
    offset_residual_s = 0.0
    if raw.force_clock == "own":
        contacts = contact_times(robot.t_s, robot.theta_rad, env.t_s, env.theta_rad)
        onsets_daq = force_onsets(lc.t_s, lc.force_n, 0.5 * thresholds.onset_force_n)
        fit = estimate_offset(contacts, onsets_daq)
        if fit is None and not len(contacts) and len(onsets_daq):
            gap = float(np.nanmin(np.interp(robot.t_s, env.t_s, env.theta_rad) - robot.theta_rad))
            raise LogRefusedError(where, [
                f"{env.source} (environment): the encoders never meet (θr − θe never turns "
                f"positive; closest {gap:.4g} rad apart) while the load cell records "
                f"{len(onsets_daq)} strikes: the environment's zero is wrong. Set "
                "[rig.environment_motor] environment_contact_qc to the plate counter's reading "
                f"at contact (now {rig.environment_motor.environment_contact_qc}; docs/logs.md "
                "Form 3)"])
        if fit is None:
            raise LogRefusedError(where, [
                f"{lc.source}: the DAQ clock's offset cannot be estimated: no force onset "
                "pairs with an encoder contact (θr − θe turning positive); check that the "
                "three files are from the same recording"])
        t_force = lc.t_s + fit.offset_s
        force_shift_s = fit.offset_s
        offset_residual_s = fit.residual_max_s
        lc_gaps = gaps["load_cell"]
        gap_spans["load_cell"] = gap_spans["load_cell"] + fit.offset_s
        lc_gaps["spans_s"] = gap_spans["load_cell"][:GAP_SPANS_LISTED].tolist()
        if "first_at_s" in lc_gaps:
            lc_gaps["first_at_s"] += fit.offset_s
        ref_pc = float(raw.notes.get("pc_clock_reference_s", 0.0))
        ref_daq = float(raw.notes.get("daq_clock_reference_s", 0.0))
        offset = ref_pc - ref_daq + fit.offset_s
        quality["clock"] = {"method": "force onsets vs encoder contact (θr − θe > 0 begins)",
                            "offset_pc_minus_daq_s": offset, "relative_offset_s": fit.offset_s,
                            "pairs": fit.pairs, "contacts": fit.contacts, "onsets": fit.onsets,
                            "residual_std_s": fit.residual_std_s,
                            "residual_max_s": fit.residual_max_s}
        if fit.pairs < min(fit.contacts, fit.onsets):
            flags.append("clock:unpaired_strikes")
        if channels is not None:
            channels["load_cell"]["clock_offset_s"] = offset

    if raw.form in ("csv", "files"):
        uneven = _uneven_ends(streams, t_force, gaps, offset_residual_s)
        if uneven:
            quality["uneven_ends"] = uneven
            if "truncated" not in flags:
                flags.append("truncated")
    t0 = max(robot.t_s[0], env.t_s[0])
    t1 = min(robot.t_s[-1], env.t_s[-1])
    n = int(np.floor((t1 - t0) * rate_hz + 1e-6)) + 1
    allowed = GRID_FACTOR * max(len(robot.t_s), len(env.t_s)) + rate_hz
    if n > allowed:
        raise LogRefusedError(where, [_jump_problem(name, streams[name], gaps[name], n, rate_hz)
                                      for name in ("robot", "environment")
                                      if gaps[name]["longest_s"] * rate_hz > allowed / 2] or [
            f"the encoders span {t1 - t0:.6g} s, {n} samples at {rate_hz:g} Hz for "
            f"{max(len(robot.t_s), len(env.t_s))} recorded; a clock jump sets that length: "
            "cut the log where its times jump"])
    grid = t0 + np.arange(n, dtype=np.float64) / rate_hz
    force, null = _bin_max(grid, t_force, lc.force_n, lc.missing,
                           gaps["load_cell"]["nominal_period_s"], rate_hz)
    half = 0.5 / rate_hz
    outside = (grid < t_force[0] - half) | (grid > t_force[-1] + half)
    uncovered = int(outside.sum())
    covered_null = bool((null & ~outside).any())
    del grid, outside
    grid_rel = np.arange(n, dtype=np.float64) / rate_hz  # made again: not held beside grid
    collisions = split_collisions(grid_rel, force, thresholds)  # NaN where null
    steps = np.diff(grid_rel)
    uniform_dx = float(steps[0]) if len(steps) and bool((steps == steps[0]).all()) else None
    del grid_rel, steps
    prof = make_profile(profile, eta=eta, params=rig, damping_nms_per_rad=damping_nms_per_rad)
    onsets = np.asarray([c.i_on for c in collisions], dtype=np.int64)
    theta_at_onsets = np.interp(t0 + onsets.astype(np.float64) / rate_hz, robot.t_s,
                                robot.theta_rad)

    limit = SATURATION_FRACTION * rig.load_cell_range_n
    saturated = _at_least(lc.force_n, limit)
    nan_in = np.isnan(lc.force_n) & ~lc.missing
    shifts = {"load_cell": force_shift_s - t0}
    masked_at = {name: np.sort(m.t_s + shifts.get(name, -t0)) for name, m in masked.items()
                 if len(m.t_s)}
    spans = list(gap_spans.values())
    per: list[dict[str, Any]] = []
    for c in collisions:
        lo, hi = (_search_shifted(t_force, -t0, x) for x in (c.t_on_s, c.t_end_s))
        item: dict[str, Any] = {"number": c.number, "t_on_s": c.t_on_s, "complete": c.complete,
                "saturated_readings": int(saturated[lo:hi].sum()),
                "nan_readings": int(nan_in[lo:hi].sum()),
                "missing_readings": int(lc.missing[lo:hi].sum()),
                "null_samples": int(null[c.i_on:c.i_end].sum())}
        item["saturated"] = item["saturated_readings"] > 0
        # a NaN reading between onset and release may be the peak: the peak is unknown, and
        # the analysis leaves the collision out of the statistics as it does a masked one
        contact = slice(c.i_on, c.i_off + 1)
        item["nan_at_peak"] = bool((np.isnan(force[contact]) & ~null[contact]).any())
        implausible = {name: _count_in(at, c.t_on_s, c.t_end_s)
                       for name, at in masked_at.items()}
        item["implausible_readings"] = implausible
        item["implausible"] = sum(implausible.values()) > 0
        item["gap"] = any(_overlaps(ab, c.t_on_s + t0, c.t_end_s + t0) for ab in spans)
        per.append(item)
    quality["collisions"] = per
    quality["load_cell"] = {"saturation_limit_n": limit,
                            "saturated_readings": int(saturated.sum()),
                            "nan_readings": int(nan_in.sum()),
                            "missing_readings": int(lc.missing.sum()),
                            "null_samples": int(null.sum())}
    quality["plausibility"] = {
        "bounds": {"motor_speed_limit_rpm": bounds.motor_speed_limit_rpm,
                   "angle_limit_rad": bounds.angle_limit_rad,
                   "force_limit_n": bounds.force_range_factor * rig.load_cell_range_n},
        "masked": {name: m.reasons for name, m in masked.items() if m.reasons}}
    for name, m in masked.items():
        if m.reasons:
            flags.append(f"implausible:{name}")
    if any(c["saturated"] for c in per):
        flags.append("saturated")
    if nan_in.any():
        flags.append("nan_force")
    quality["load_cell"]["uncovered_samples"] = uncovered
    if lc.missing.any() or covered_null:
        flags.append("missing_force")
    quality["resampling"] = {"rate_hz": rate_hz, "encoders": "linear interpolation",
                             "force": "bin maximum (peaks preserved), gaps null",
                             "t0_source_s": float(t0)}
    quality["flags"] = flags
    # the rows need the encoders' times and numbers only, not the sample numbers (for messages)
    robot, env = (replace(s, index=np.zeros(0, np.int64)) for s in (robot, env))

    def batches(chunk: int = chunk_samples) -> Iterator[pa.RecordBatch]:
        for lo in range(0, n, chunk):
            yield _rows(lo, min(lo + chunk, n), n=n, t0=t0, rate_hz=rate_hz, robot=robot,
                        env=env, force=force, null=null, prof=prof, onsets=onsets,
                        theta_at_onsets=theta_at_onsets, uniform_dx=uniform_dx)

    return Processed(batches=batches, rows=n, collisions=collisions, clock_offset_s=offset,
                     quality=quality, flags=flags)


def _rows(lo: int, hi: int, *, n: int, t0: float, rate_hz: float, robot: JointSamples,
          env: JointSamples, force: FloatArray, null: npt.NDArray[np.bool_], prof: Any,
          onsets: npt.NDArray[np.int64], theta_at_onsets: FloatArray,
          uniform_dx: float | None) -> pa.RecordBatch:
    """Rows ``lo … hi − 1`` of the canonical table: every column depends on its own sample
    only (a derived θ̇ on its neighbours, so those are computed with one sample either side)."""
    a, b = max(lo - 1, 0), min(hi + 1, n)
    grid_rel = np.arange(a, b, dtype=np.float64) / rate_hz
    grid = t0 + grid_rel
    inner = slice(lo - a, lo - a + hi - lo)
    theta_r = np.interp(grid, robot.t_s, robot.theta_rad)
    theta_e = np.interp(grid, env.t_s, env.theta_rad)
    omega_r = (np.interp(grid[inner], robot.t_s, robot.omega_rad_s)
               if robot.omega_rad_s is not None else _derived(theta_r, grid_rel, inner, uniform_dx))
    omega_e = (np.interp(grid[inner], env.t_s, env.omega_rad_s)
               if env.omega_rad_s is not None else _derived(theta_e, grid_rel, inner, uniform_dx))
    tau = (np.interp(grid[inner], robot.t_s, robot.effort_nm) if robot.effort_nm is not None
           else None)
    k = np.searchsorted(onsets, np.arange(lo, hi), side="right") - 1
    theta0 = np.where(k >= 0, theta_at_onsets[np.maximum(k, 0)] if len(onsets) else 0.0, 0.0)
    theta_r, theta_e = theta_r[inner], theta_e[inner]
    columns = {"t_s": grid_rel[inner], "theta_r_rad": theta_r, "omega_r_rad_s": omega_r,
               "theta_e_rad": theta_e, "omega_e_rad_s": omega_e,
               "force_n": np.where(null[lo:hi], 0.0, force[lo:hi]),
               "tau_r_nm": tau, "damping_nms_per_rad": prof.damping_array(theta_r, theta0)}
    arrays = []
    for name in SIGNAL_COLUMNS:
        values = columns[name]
        if values is None:
            arrays.append(pa.nulls(hi - lo, type=pa.float64()))
        elif name == "force_n":
            arrays.append(pa.array(values, type=pa.float64(), mask=null[lo:hi],
                                   from_pandas=False))
        else:
            arrays.append(pa.array(np.asarray(values, dtype=np.float64), type=pa.float64(),
                                   from_pandas=False))
    return pa.RecordBatch.from_arrays(arrays, schema=TRIAL_SCHEMA)


def _derived(f: FloatArray, grid_rel: FloatArray, inner: slice,
             uniform_dx: float | None) -> FloatArray:
    """θ̇ on the rows ``inner`` of a window holding their neighbours: ``np.gradient(θ, t)`` of
    the whole table, term by term (second-order central differences inside, one-sided at the
    table's ends), with its choice of the uniform-spacing formula made for the whole table
    (``uniform_dx``), so every chunk gets the very numbers the whole table would."""
    out = np.empty_like(f)
    if len(f) < 2:
        out[:] = 0.0
        return out[inner]
    if uniform_dx is not None:
        out[1:-1] = (f[2:] - f[:-2]) / (2. * uniform_dx)
        out[0] = (f[1] - f[0]) / uniform_dx
        out[-1] = (f[-1] - f[-2]) / uniform_dx
    else:
        dx = np.diff(grid_rel)
        dx1, dx2 = dx[0:-1], dx[1:]
        a = -(dx2) / (dx1 * (dx1 + dx2))
        b = (dx2 - dx1) / (dx1 * dx2)
        c = dx1 / (dx2 * (dx1 + dx2))
        out[1:-1] = a * f[:-2] + b * f[1:-1] + c * f[2:]
        out[0] = (f[1] - f[0]) / dx[0]
        out[-1] = (f[-1] - f[-2]) / dx[-1]
    return out[inner]
