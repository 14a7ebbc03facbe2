"""Physical plausibility of the recorded streams, before anything is resampled.

A reading is *implausible* when no working rig can have produced it (docs/rig.md):

- a sample time that is not finite (NaN, ±inf): the log is refused, since the sample cannot be
  placed on any time axis;
- an encoder angle θ [rad] that is not finite or whose magnitude exceeds
  :attr:`PlausibilityBounds.angle_limit_rad` (a flipped exponent bit, not motion);
- an encoder velocity θ̇ [rad/s] that is not finite or faster than the motor can turn: the
  motor-shaft limit :attr:`PlausibilityBounds.motor_speed_limit_rpm` taken to the pinion through
  the motor's gear ratio (``MotorParams.rpm_to_rad_s``);
- a torque that is not finite;
- a force [N] that is ±inf or whose magnitude exceeds
  ``force_range_factor × load_cell_range_n`` (a NaN the sensor reported keeps its own flag,
  ``nan_force``).

Isolated implausible readings (runs of at most ``max_isolated_run`` samples, at most
``max_isolated_fraction`` of the stream) are *masked*: an encoder sample is dropped (the
resampling interpolates across it), a force reading becomes a missing reading (null where no
other reading covers its bin). Their times are kept so that ``process`` counts them per
collision. Anything more is a damaged log and is refused, naming the stream, the sample, the
value and the bound.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.ingest.base import JointSamples, WrenchSamples, index_take, number_of
from rigtwin.twin.params import MotorParams

__all__ = ["Masked", "PlausibilityBounds", "check_joint", "check_load_cell", "times_problem"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, kw_only=True)
class PlausibilityBounds:
    """Bounds beyond which a reading is implausible (module docstring)."""

    motor_speed_limit_rpm: float = 15_000.0
    """Motor-shaft speed no motor of the rig reaches [rpm]: above the maximum permissible speed
    of the small DC motors an EPOS drives (about 12 000 rpm), so a real strike never trips it."""
    angle_limit_rad: float = 1_000.0
    """|θ| at the pinion [rad]: the rack travels a fraction of a turn; 1 000 rad is 160 turns."""
    force_range_factor: float = 10.0
    """|F| beyond this many ``load_cell_range_n`` is not a reading the cell can give [-]."""
    max_isolated_run: int = 3
    """Longest run of consecutive implausible samples that is masked rather than refused."""
    max_isolated_fraction: float = 0.01
    """Largest share of a stream's samples that may be masked [-]."""


@dataclass(frozen=True, kw_only=True, eq=False)
class Masked:
    """What one stream lost: the times [s, the stream's own axis] of the masked samples and
    the reasons counted by kind."""

    t_s: FloatArray
    reasons: dict[str, int]


def times_problem(name: str, s: JointSamples | WrenchSamples) -> str | None:
    """The refusal for a stream with non-finite sample times, or ``None``."""
    bad = ~np.isfinite(s.t_s)
    if not bad.any():
        return None
    k = int(np.argmax(bad))
    return (f"{s.source} ({name}): {int(bad.sum())} sample time(s) are not finite; first at "
            f"{s.where} {number_of(s.index, k)}: t = {float(s.t_s[k])!r}; the recorder wrote a "
            "damaged time stamp: fix or remove that sample and ingest the log again")


def _longest_run(bad: BoolArray) -> int:
    if not bad.any():
        return 0
    edges = np.diff(np.r_[0, bad.astype(np.int8), 0])
    return int((np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)).max())


def _verdict(name: str, s: JointSamples | WrenchSamples, bad: BoolArray, first_what: str,
             bounds: PlausibilityBounds) -> str | None:
    count = int(bad.sum())
    run = _longest_run(bad)
    if run <= bounds.max_isolated_run and count <= bounds.max_isolated_fraction * len(bad):
        return None
    k = int(np.argmax(bad))
    return (f"{s.source} ({name}): {count} implausible reading(s) (longest run {run}; at most "
            f"{bounds.max_isolated_run} in a row and {bounds.max_isolated_fraction:.0%} of the "
            f"stream are masked); first at {s.where} {number_of(s.index, k)}: {first_what}; the "
            "log is damaged there: cut it before that sample or re-export it")


def check_joint(name: str, s: JointSamples, motor: MotorParams,
                bounds: PlausibilityBounds) -> tuple[JointSamples, Masked, str | None]:
    """Mask (drop) isolated implausible encoder samples; a refusal message if too many."""
    speed_limit = float(motor.rpm_to_rad_s(bounds.motor_speed_limit_rpm))
    checks: list[tuple[str, BoolArray, FloatArray, str]] = [
        ("theta", ~(np.abs(s.theta_rad) <= bounds.angle_limit_rad), s.theta_rad,
         f"|θ| ≤ {bounds.angle_limit_rad:g} rad")]
    if s.omega_rad_s is not None:
        checks.append(("omega", ~(np.abs(s.omega_rad_s) <= speed_limit), s.omega_rad_s,
                       f"|θ̇| ≤ {speed_limit:.4g} rad/s ({bounds.motor_speed_limit_rpm:g} rpm "
                       f"at the motor through gear ratio {motor.gear_ratio:g})"))
    if s.effort_nm is not None:
        checks.append(("torque", ~np.isfinite(s.effort_nm), s.effort_nm, "a finite torque"))
    bad = np.zeros(len(s.t_s), dtype=bool)
    reasons: dict[str, int] = {}
    first = (len(bad), "")
    for kind, mask, values, bound in checks:
        if mask.any():
            reasons[kind] = int(mask.sum())
            k = int(np.argmax(mask))
            if k < first[0]:
                first = (k, f"{kind} = {float(values[k])!r} outside {bound}")
            bad |= mask
    if not bad.any():
        return s, Masked(t_s=np.zeros(0), reasons={}), None
    refusal = _verdict(name, s, bad, first[1], bounds)
    keep = ~bad
    kept = replace(s, t_s=s.t_s[keep], theta_rad=s.theta_rad[keep],
                   omega_rad_s=None if s.omega_rad_s is None else s.omega_rad_s[keep],
                   effort_nm=None if s.effort_nm is None else s.effort_nm[keep],
                   index=index_take(s.index, keep))
    return kept, Masked(t_s=s.t_s[bad], reasons=reasons), refusal


def check_load_cell(s: WrenchSamples, range_n: float,
                    bounds: PlausibilityBounds) -> tuple[WrenchSamples, Masked, str | None]:
    """Turn isolated implausible force readings into missing ones; a refusal if too many."""
    limit = bounds.force_range_factor * range_n
    f = s.force_n
    bad = ~s.missing & (np.isinf(f) | (np.abs(np.where(np.isnan(f), 0.0, f)) > limit))
    if not bad.any():
        return s, Masked(t_s=np.zeros(0), reasons={}), None
    k = int(np.argmax(bad))
    what = (f"force = {float(f[k])!r} outside |F| ≤ {limit:g} N "
            f"({bounds.force_range_factor:g} × load_cell_range_n)")
    refusal = _verdict("load_cell", s, bad, what, bounds)
    masked = replace(s, force_n=np.where(bad, np.nan, f), missing=s.missing | bad)
    return masked, Masked(t_s=s.t_s[bad], reasons={"force": int(bad.sum())}), refusal
