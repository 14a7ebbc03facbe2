"""From a signal's recorded values to SI units at the pinion, as its channel says (docs/logs.md
Form 4, docs/channels.md), and the record of every mapping applied.

A reader (bag topic or file) delivers one signal as a :class:`SignalData`: sample times on its
recorder's clock [ns] and the recorded numbers of each role (``position``, ``velocity``,
``effort`` for a joint, ``force`` for the load cell) in the channel's units. This module
converts them:

- position [rad at the pinion] ``θ = position_scale·θ(unit) + position_offset_rad``, where
  ``θ(unit)`` is the angle in ``rad``/``deg`` as recorded, or, for the motor-shaft units
  (``qc``, ``motor_rad``, ``motor_deg``), ``(value − zero)`` through ``[rig.*_motor]``
  (``2π/(4·counts_per_turn·gear_ratio)`` per count, ``1/gear_ratio`` per motor radian) with the
  robot's zero at its first sample and the environment's at ``environment_contact_qc``; a
  counter of whole numbers in the int32 range is unwrapped exactly first (Form 3);
- velocity [rad/s] ``velocity_scale·θ̇(unit)`` (``rpm``: ``·2π/60/gear_ratio``);
- torque [N·m at the pinion] ``effort_scale·τ(unit)`` (``A``, ``mA``: ``·kt·gear_ratio``;
  ``permille``: of ``rated_torque_nm`` at the motor shaft, ``·gear_ratio``);
- force [N, compressive positive] ``F = scale·value(unit) + offset_n`` (``kgf`` 9.80665 N,
  ``lbf`` 4.4482216152605 N, ``V`` through ``scale`` in N/V), less the tare with
  ``tare = "auto"``: the median of the quiet samples that end 50 ms before the first collision.

NaN in a read field of a mapped signal is an error (count, first time); a field that is NaN in
every sample (an interface the joint lacks) counts as not recorded, unless the channel names it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.ingest.base import (
    Index,
    JointSamples,
    LogRefusedError,
    RawLog,
    WrenchSamples,
    number_of,
)
from rigtwin.pipeline.ingest.convert import INT32_MAX, INT32_MIN, unwrap_int32, wrap_difference
from rigtwin.pipeline.storage.manifest import Channel
from rigtwin.twin.params import MotorParams, RigParams

__all__ = [
    "FORCE_PER_UNIT_N",
    "SignalData",
    "assemble",
    "convert_force",
    "convert_joint",
    "describe",
    "is_strict",
]

FloatArray = npt.NDArray[np.float64]

FORCE_PER_UNIT_N: Mapping[str, float] = {"N": 1.0, "kgf": 9.80665, "lbf": 4.4482216152605,
                                         "V": 1.0}
"""Newtons per unit of the load cell's vocabulary (volts become newtons through ``scale``)."""
_QUIET_MARGIN_S = 0.05
_MIN_QUIET = 10


@dataclass(frozen=True, kw_only=True, eq=False)
class SignalData:
    """One signal as a reader found it: times [ns, on its recorder's clock], the numbers of
    each role in the channel's units, and how it was found (for the ingest report).

    ``absolute``: the times are on a clock shared with the other signals' (a bag's stamps, a
    CSV's times) rather than counted from the file's start (a TDMS without start time)."""

    signal: str
    source: str
    t_ns: npt.NDArray[np.int64]
    values: Mapping[str, FloatArray]
    index: Index
    where: str = "message"
    clock: str = "shared"
    absolute: bool = True
    integer_counter: bool = False
    """``position`` came from an integer field or column (a counter: unwrapped as int32)."""
    mapping: dict[str, Any] = field(default_factory=dict)


def is_strict(channel: Channel | None, role: str) -> bool:
    """Whether the channel names ``role``'s field (so all-NaN there is an error, not "not
    recorded")."""
    if channel is None:
        return False
    return any(f"{role}_{k}" in channel.settings for k in ("field", "column", "unit"))


def _topic_only(channel: Channel | None) -> bool:
    """No channel, or one that only names a topic (``[topics]``): Form 1's reading rules."""
    return channel is None or set(channel.settings) <= {"topic"}


def _first_time(data: SignalData, i: int) -> float:
    return float(data.t_ns[i] - data.t_ns[0]) / 1e9


def _nan_problems(data: SignalData, role: str, values: FloatArray, label: str,
                  strict: bool) -> tuple[list[str], bool]:
    """Problems for NaN in a read field; returns (problems, recorded)."""
    bad = np.isnan(values)
    if not bad.any():
        return [], True
    if bad.all() and not strict:
        return [], False
    i = int(np.argmax(bad))
    what = "every sample" if bad.all() else f"{int(bad.sum())} of {len(bad)} samples"
    return [f"{data.source} ({data.signal}): {label} is NaN in {what}, first at {data.where} "
            f"{number_of(data.index, i)} (t = {_first_time(data, i):.6f} s from its first sample); "
            f"the driver did not fill it: map a field that it fills, or cut the log where "
            "it is NaN"], True


def _position(data: SignalData, values: FloatArray, unit: str, motor: MotorParams,
              environment: bool, scale: float, reuse: bool) -> tuple[FloatArray, str]:
    """θ(unit) [rad at the pinion], a new array (``values`` itself where ``reuse``), and how
    its zero was set. ``environment_contact_qc`` counts true counter steps, so on a scaled value
    (ros2_canopen's increments/1000) it is divided by the scale: ``scale·θ(unit)`` is then zero
    where the counter reads it."""
    if unit == "rad":
        return values.astype(np.float64, copy=not reuse), "as recorded"
    if unit == "deg":
        return np.radians(values), "as recorded"
    counts_per_rev = 4.0 * motor.counts_per_turn
    contact_qc = motor.environment_contact_qc
    if unit == "qc":
        integral = data.integer_counter or bool(np.all(values == np.round(values)))
        if integral and scale == 1.0 and values.min() >= INT32_MIN and values.max() <= INT32_MAX:
            qc = values.astype(np.int64)
            unwrapped = unwrap_int32(qc)
            if environment:
                counts = (int(wrap_difference(qc[0] - contact_qc))
                          + (unwrapped - unwrapped[0])).astype(np.float64)
                return (np.asarray(motor.qc_to_rad(counts), dtype=np.float64),
                        f"environment_contact_qc = {contact_qc} (int32 counter unwrapped)")
            return (np.asarray(motor.qc_to_rad((unwrapped - unwrapped[0]).astype(np.float64)),
                               dtype=np.float64), "first sample (int32 counter unwrapped)")
        zero = contact_qc / scale if environment else float(values[0])
        return (np.asarray(motor.qc_to_rad(values - zero), dtype=np.float64),
                f"environment_contact_qc = {contact_qc}" if environment else "first sample")
    motor_rad = values if unit == "motor_rad" else np.radians(values)
    if environment:
        zero = contact_qc * 2.0 * math.pi / counts_per_rev / scale
        how = f"environment_contact_qc = {contact_qc}"
    else:
        zero, how = float(motor_rad[0]), "first sample"
    return np.asarray((motor_rad - zero) / motor.gear_ratio, dtype=np.float64), how


def _velocity(values: FloatArray, unit: str, motor: MotorParams, scale: float,
              reuse: bool) -> FloatArray:
    """``scale·θ̇(unit)`` [rad/s], a new array (``values`` itself where ``reuse``)."""
    if unit == "rad/s":
        out = values if reuse else values.copy()
    elif unit == "deg/s":
        out = np.radians(values)
    elif unit == "rpm":
        out = np.asarray(motor.rpm_to_rad_s(values), dtype=np.float64)
    else:
        out = values / motor.gear_ratio  # motor_rad/s
    out *= scale
    return out


def _effort(values: FloatArray, unit: str, motor: MotorParams, rated_nm: float, scale: float,
            reuse: bool) -> FloatArray:
    """``scale·τ(unit)`` [N·m], a new array (``values`` itself where ``reuse``)."""
    gear, kt = motor.gear_ratio, motor.torque_constant_nm_per_a
    factor = {"N*m": 1.0, "motor_N*m": gear, "A": kt * gear, "mA": kt * gear / 1000.0,
              "permille": rated_nm * gear / 1000.0}[unit]
    out = np.multiply(values, factor, out=values if reuse else None)
    out *= scale
    return out


def _reusable(data: SignalData, role: str, reuse: bool) -> bool:
    """Whether ``role``'s recorded array may hold its converted numbers: the caller hands the
    signal over (``reuse``) and no other role reads the same array."""
    values = data.values[role]
    return reuse and bool(values.flags.writeable) and values.dtype == np.float64 and sum(
        v is values for v in data.values.values()) == 1


def convert_joint(data: SignalData, channel: Channel | None, motor: MotorParams, *,
                  environment: bool, label: str,
                  reuse: bool = False) -> tuple[dict[str, FloatArray | None], list[str]]:
    """θ [rad], θ̇ [rad/s] (``None``: not recorded), torque [N·m] (``None``) of one joint, and
    the problems found; fills ``data.mapping`` with every unit, scale, zero and offset used.
    ``label`` names a field in messages (``"field 'position' of joint 'j1'"``-style prefix).
    ``reuse``: the caller is done with ``data``'s recorded numbers, so a conversion may be made
    in their arrays (a long log's signal is then not held twice; the numbers are the same)."""
    get = channel.get if channel is not None else (lambda key, default=None: default)
    problems: list[str] = []
    out: dict[str, FloatArray | None] = {"position": None, "velocity": None, "effort": None}
    mapping = data.mapping
    fields = mapping.setdefault("fields", {})
    recorded: dict[str, bool] = {}
    for role in ("position", "velocity", "effort"):
        values = data.values.get(role)
        if values is None:
            recorded[role] = False
            continue
        if _topic_only(channel) and role != "position" and np.isnan(values).any():
            recorded[role] = False  # Form 1: a gappy velocity is derived, a gappy effort dropped
            continue
        found, recorded[role] = _nan_problems(
            data, role, values, f"{label}{fields.get(role, role)}",
            strict=is_strict(channel, role) or role == "position")
        problems += found
    if problems:
        return out, problems
    units = {"position": str(get("position_unit", "rad")),
             "velocity": str(get("velocity_unit", "rad/s")),
             "effort": str(get("effort_unit", "N*m"))}
    if recorded["effort"] and get("effort_unit") is None:
        name = str(fields.get("effort") or "")
        stated = _stated_current(name)
        if stated is not None:
            return out, [f"{label}{name}: its name says it is a current ({stated}), but "
                         "effort_unit is not given, so it would be read as a torque in N*m; "
                         f"set effort_unit = \"{stated}\" in the channel's table "
                         "(docs/channels.md)"]
    scales = {"position": float(get("position_scale", 1.0)),
              "velocity": float(get("velocity_scale", 1.0)),
              "effort": float(get("effort_scale", 1.0))}
    offset = float(get("position_offset_rad", 0.0))
    theta, zero = _position(data, data.values["position"], units["position"], motor,
                            environment, scales["position"],
                            _reusable(data, "position", reuse))
    theta *= scales["position"]  # in place: the numbers of scale·θ + offset
    theta += offset
    out["position"] = theta
    if recorded["velocity"]:
        out["velocity"] = _velocity(data.values["velocity"], units["velocity"], motor,
                                    scales["velocity"], _reusable(data, "velocity", reuse))
    if recorded["effort"]:
        out["effort"] = _effort(data.values["effort"], units["effort"], motor,
                                float(get("rated_torque_nm", 0.0)), scales["effort"],
                                _reusable(data, "effort", reuse))
    for role in ("position", "velocity", "effort"):
        if not recorded[role]:
            fields[role] = None
    mapping.update({
        "units": {r: units[r] for r in units if recorded[r]},
        "scales": {r: scales[r] for r in scales if recorded[r]},
        "position_zero": zero, "position_offset_rad": offset,
        "velocity": "recorded" if recorded["velocity"] else "derived from position",
        "effort": "recorded" if recorded["effort"] else "not recorded",
    })
    return out, problems


def _stated_current(name: str) -> str | None:
    """``"mA"`` or ``"A"`` where a column or field name states a current (``Current [mA]``,
    ``current_ma``), else ``None``."""
    low = name.lower().replace(" ", "")
    if low.endswith(("[ma]", "(ma)", "_ma")):
        return "mA"
    if low.endswith(("[a]", "(a)")):
        return "A"
    if "current" in low:
        return "mA" if "ma" in low.replace("current", "") else "A"
    return None


def convert_force(data: SignalData, channel: Channel | None, *, onset_force_n: float,
                  label: str) -> tuple[FloatArray | None, list[str]]:
    """F [N, compressive positive] of the load cell and the problems found; fills
    ``data.mapping`` (unit, scale, offset, sign, tare subtracted)."""
    get = channel.get if channel is not None else (lambda key, default=None: default)
    values = data.values["force"]
    problems: list[str] = []
    if not _topic_only(channel):
        problems, _ = _nan_problems(data, "force", values, label, strict=True)
    if problems:
        return None, problems
    unit = str(get("unit", "N"))
    scale = float(get("scale", 1.0))
    offset = float(get("offset_n", 0.0))
    force = scale * FORCE_PER_UNIT_N[unit] * values + offset
    tare_mode = str(get("tare", "none"))
    tare = None
    if tare_mode == "auto":
        tare, problem = _tare(data, force, onset_force_n)
        if problem:
            return None, [problem]
        force = force - tare
    data.mapping.update({"unit": unit, "scale": scale, "offset_n": offset,
                         "sign": "-" if scale < 0 else "+", "tare": tare_mode,
                         "tare_subtracted_n": tare})
    return force, []


def _tare(data: SignalData, force: FloatArray, onset_force_n: float) -> tuple[float, str]:
    finite = np.isfinite(force)
    if not finite.any():
        return 0.0, f"{data.source} (load_cell): tare = \"auto\" has no finite reading to use"
    level = float(np.median(force[finite]))
    away = finite & (np.abs(force - level) > onset_force_n)
    t = (data.t_ns - data.t_ns[0]) / 1e9
    end = float(t[int(np.argmax(away))]) - _QUIET_MARGIN_S if away.any() else float(t[-1])
    quiet = finite & (t < end)
    if quiet.sum() < _MIN_QUIET:
        return 0.0, (f"{data.source} (load_cell): tare = \"auto\" finds no quiet samples before "
                     f"the first collision (it begins {end + _QUIET_MARGIN_S:.3f} s after the "
                     "first sample); record a quiet moment before the first strike, or give "
                     "offset_n and tare = \"none\" in [channels.load_cell]")
    return float(np.median(force[quiet])), ""


def describe(signal: str, mapping: Mapping[str, Any]) -> str:
    """One line of the ingest report for one signal's mapping."""
    parts = [f"{signal}: {mapping.get('source', '?')}"]
    if mapping.get("type"):
        parts.append(f"[{mapping['type']}]")
    if mapping.get("joint"):
        parts.append(f"joint {mapping['joint']!r}")
    fields = mapping.get("fields", {})
    if signal == "load_cell":
        tare = mapping.get("tare_subtracted_n")
        parts.append(f"field {mapping.get('field', '?')!r} {mapping.get('unit', 'N')} "
                     f"scale {mapping.get('scale', 1.0):g} (sign {mapping.get('sign', '+')}) "
                     f"offset {mapping.get('offset_n', 0.0):g} N"
                     + (f" tare {tare:+.4f} N" if tare is not None else " tare none"))
    else:
        units, scales = mapping.get("units", {}), mapping.get("scales", {})
        roles = []
        for role in ("position", "velocity", "effort"):
            if fields.get(role) is None:
                roles.append(f"{role} " + ("derived" if role == "velocity" else "none"))
            else:
                roles.append(f"{role} {fields[role]!r} {units.get(role, '?')} "
                             f"x{scales.get(role, 1.0):g}")
        parts.append(", ".join(roles))
        parts.append(f"zero {mapping.get('position_zero', '?')}, offset "
                     f"{mapping.get('position_offset_rad', 0.0):g} rad")
    if mapping.get("stamp"):
        parts.append(f"stamp {mapping['stamp']}")
    clock = mapping.get("clock", "shared")
    offset = mapping.get("clock_offset_s")
    parts.append(f"clock {clock}" + (f" offset {offset:+.4f} s" if offset is not None else ""))
    return " ".join(parts)


def _seconds(t_ns: npt.NDArray[np.int64], ref_ns: int, *, reuse: bool = False,
             block: int = 1 << 20) -> npt.NDArray[np.float64]:
    """``(t_ns - ref_ns) / 1e9``, a block at a time (no log-long nanosecond temporary); where
    ``reuse``, written over ``t_ns``'s own memory (each block is read before it is written)."""
    own = reuse and bool(t_ns.flags.writeable and t_ns.flags.c_contiguous) \
        and t_ns.dtype == np.int64
    out = t_ns.view(np.float64) if own else np.empty(len(t_ns), dtype=np.float64)
    for a in range(0, len(t_ns), block):
        out[a:a + block] = (t_ns[a:a + block] - ref_ns) / 1e9
    return out


def assemble(signals: dict[str, SignalData], channels: Mapping[str, Channel], rig: RigParams,
             *, form: str, files: tuple[Any, ...], notes: dict[str, Any], where: str,
             onset_force_n: float, labels: Mapping[str, str] | None = None) -> RawLog:
    """The :class:`RawLog` of three converted signals; raise :class:`LogRefusedError` with every
    problem. Times count from the robot's first sample; a load cell on its own clock counts from
    its own first sample (its offset is estimated later, ``process.py``).

    The signals are taken out of ``signals`` as they are converted, and converted in their own
    arrays where they can be (the seconds over the nanoseconds, θ over the recorded angle, …),
    so a long log is not held twice: the caller hands ``signals`` over."""
    labels = labels or {}
    problems: list[str] = []
    names = ("robot", "environment", "load_cell")
    mappings = {name: signals[name].mapping for name in names}
    ref_ns = int(signals["robot"].t_ns[0])
    joints: dict[str, JointSamples] = {}
    for name, motor in (("robot", rig.robot_motor), ("environment", rig.environment_motor)):
        data = signals.pop(name)
        conv, found = convert_joint(data, channels.get(name), motor,
                                    environment=name == "environment",
                                    label=labels.get(name, "field "), reuse=True)
        if not data.absolute:
            found.append(f"{data.source} ({name}): its times count from the file's start (no "
                         "start time); the encoders must share one clock: export the file "
                         "with its start time or a time channel")
        problems += found
        if found or conv["position"] is None:
            continue
        joints[name] = JointSamples(source=data.source,
                                    t_s=_seconds(data.t_ns, ref_ns, reuse=True),
                                    theta_rad=conv["position"], omega_rad_s=conv["velocity"],
                                    effort_nm=conv["effort"], index=data.index, where=data.where)
        data.mapping["clock"] = "shared"
    del data
    lc = signals.pop("load_cell")
    force, found = convert_force(lc, channels.get("load_cell"), onset_force_n=onset_force_n,
                                 label=labels.get("load_cell", "field "))
    problems += found
    own = lc.clock == "own"
    if not own and not lc.absolute:
        problems.append(f"{lc.source} (load_cell): its times count from the file's start (the "
                        "TDMS wf_start_time is LabVIEW's 1904 epoch: no start time), so they "
                        "cannot be on the motors' clock: write clock = \"own\" (the offset is "
                        "then estimated from the signals)")
    if problems or force is None:
        raise LogRefusedError(where, problems)
    lc.mapping["clock"] = lc.clock
    if own:
        daq_ref_ns = int(lc.t_ns[0])
        notes["pc_clock_reference_s"] = ref_ns / 1e9
        notes["daq_clock_reference_s"] = float(lc.t_ns[0]) / 1e9
        t_force = _seconds(lc.t_ns, daq_ref_ns, reuse=True)
    else:
        t_force = _seconds(lc.t_ns, ref_ns, reuse=True)
    notes["stamp_reference_ns"] = ref_ns
    notes["channels"] = mappings
    load_cell = WrenchSamples(source=lc.source, t_s=t_force, force_n=force,
                              missing=np.zeros(len(force), dtype=bool), index=lc.index,
                              where=lc.where)
    return RawLog(form=form, robot=joints["robot"], environment=joints["environment"],
                  load_cell=load_cell, files=tuple(files), force_clock="own" if own else "shared",
                  notes=notes)
