"""The free parameters of a calibration: names, bounds, start, and how a vector becomes a rig.

A parameter is one of the names below or any numeric field of
:class:`~rigtwin.twin.params.RigParams` (``cir_nms_per_rad``, ``ke_nm_per_rad``, …; default bounds
a factor 10 either side of its value, log-scaled):

================  ==========================================================  =============  ===
name              what it sets                                                default bounds  log
================  ==========================================================  =============  ===
``amplitude``     trajectory amplitude ``A`` (paper eq. 2) [rad]               0.1 … 6        yes
``dc``            contact damping ``dc`` (docs/rig.md, Model 2) [N·s/m]          0.1 … 1000     yes
``frequency``     trajectory frequency ``f`` [Hz]                               0.2 … 5        no
``gain_scale``    common scale ``s`` of the robot controller's gains:           0.01 … 3       yes
                  ``kr = s·kr₀``, ``c0 = s·c0₀``, ``cmax = s·cmax₀`` [1]
``kc``            contact stiffness ``kc`` [N/m]                                100 … 3e5      yes
``l0``            trajectory offset ``l0`` (paper eq. 2) [rad]                  −1 … 6         no
``variation``     common scale of the strike-to-strike variation's standard     0.05 … 5       yes
                  deviations (``rigtwin.twin.variation.StrikeVariation``) [1]
================  ==========================================================  =============  ===

Default free set: :data:`DEFAULT_FREE`, each starting at the base rig's value (docs/rig.md's, or
the ``--campaign`` manifest's; ``gain_scale`` and ``variation`` at 1).

``gain_scale`` reads the paper's gains — "Kp = 8" and the damping 0.2 … 5 of eq. 1 — as the EPOS
controller's units rather than N·m/rad and N·m·s/rad: one unknown factor converts all three. Table
I's ``cp``, ``cm`` are in those same units, so a ``cp``/``cm`` target is compared with the twin's
derived constant divided by ``s`` (:attr:`Realisation.gain_scale`; 1 when the gains are not
scaled).

Where they are given: a targets file's ``[parameters]`` table (``name = VALUE`` fixes a parameter;
``name = {low = …, high = …, start = …, log = …}`` frees it) or ``--params`` (which replaces the
file's table): comma-separated ``NAME`` (default bounds), ``NAME=VALUE`` (fixed),
``NAME=LOW:HIGH`` (start: the base value) or ``NAME=LOW:START:HIGH``. A start outside its bounds,
an unknown name or a parameter given twice is an error naming the entry and the remedy.

The search runs in the unit cube: ``u = (x − low)/(high − low)``, or of ``log x`` for a
log-scaled parameter, so CMA-ES sees every parameter on the same scale.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.errors import CalibrationError
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams
from rigtwin.twin.variation import StrikeVariation

__all__ = [
    "DEFAULT_FREE",
    "KNOWN",
    "FreeParameter",
    "ParameterSpace",
    "Realisation",
    "parse_params",
    "space_from_table",
]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class _Known:
    what: str
    unit: str
    low: float
    high: float
    log: bool
    rig_field: str | None = None
    """The RigParams field it sets (``trajectory.*`` for the trajectory); None: a scale."""


KNOWN: dict[str, _Known] = {
    # sorted by name (a test keeps it so)
    "amplitude": _Known(what="trajectory amplitude A", unit="rad", low=0.1, high=6.0, log=True,
                        rig_field="trajectory.amplitude_rad"),
    "dc": _Known(what="contact damping dc", unit="N·s/m", low=0.1, high=1000.0, log=True,
                 rig_field="contact_damping_ns_per_m"),
    "frequency": _Known(what="trajectory frequency f", unit="Hz", low=0.2, high=5.0, log=False,
                        rig_field="trajectory.frequency_hz"),
    "gain_scale": _Known(what="scale of the robot gains kr, c0, cmax", unit="1", low=0.01,
                         high=3.0, log=True),
    "kc": _Known(what="contact stiffness kc", unit="N/m", low=100.0, high=3.0e5, log=True,
                 rig_field="contact_stiffness_n_per_m"),
    "l0": _Known(what="trajectory offset l0", unit="rad", low=-1.0, high=6.0, log=False,
                 rig_field="trajectory.l0_rad"),
    "variation": _Known(what="scale of the strike-to-strike variation", unit="1", low=0.05,
                        high=5.0, log=True),
}
"""The named parameters (module docstring) with their default bounds."""

DEFAULT_FREE: tuple[str, ...] = ("gain_scale", "kc", "dc", "l0", "amplitude", "variation")
"""Free when neither ``--params`` nor the targets file says otherwise."""

_GAINS = ("kr_nm_per_rad", "c0_nms_per_rad", "cmax_nms_per_rad")
_RIG_FIELDS = frozenset(f.name for f in fields(RigParams)
                        if f.name not in ("trajectory", "robot_motor", "environment_motor"))


def _rig_value(rig: RigParams, name: str) -> float | None:
    """The base value of a RigParams field (``trajectory.x`` nested), None if it has none."""
    if name.startswith("trajectory."):
        return float(getattr(rig.trajectory, name.removeprefix("trajectory.")))
    value = getattr(rig, name)
    if value is None and name == "robot_inertia_kgm2":
        return rig.Jr_kgm2
    if value is None and name == "environment_inertia_kgm2":
        return rig.Je_kgm2
    return None if value is None else float(value)


def _field_of(name: str) -> str:
    known = KNOWN.get(name)
    return known.rig_field if known is not None and known.rig_field else name


@dataclass(frozen=True, kw_only=True)
class FreeParameter:
    """A parameter the search varies, in ``[low, high]`` from ``start``."""

    name: str
    what: str
    unit: str
    low: float
    high: float
    start: float
    log: bool

    def to_unit(self, x: float) -> float:
        """``x`` in the search's unit interval (module docstring)."""
        if self.log:
            return math.log(x / self.low) / math.log(self.high / self.low)
        return (x - self.low) / (self.high - self.low)

    def from_unit(self, u: float) -> float:
        """The parameter value at ``u`` ∈ [0, 1] (clipped into it)."""
        u = min(max(float(u), 0.0), 1.0)
        if self.log:
            return float(self.low * (self.high / self.low) ** u)
        return float(self.low + u * (self.high - self.low))


@dataclass(frozen=True, kw_only=True)
class Realisation:
    """What a parameter vector means for the simulator."""

    rig: RigParams
    variation: StrikeVariation
    gain_scale: float
    """``s`` of ``gain_scale`` (1 when the gains are not scaled): Table I's constants are
    compared as the twin's derived ``cp``/``cm`` ÷ ``s`` (module docstring)."""


@dataclass(frozen=True, kw_only=True)
class ParameterSpace:
    """The free parameters, the fixed ones and the base they apply to."""

    free: tuple[FreeParameter, ...]
    fixed: Mapping[str, float] = field(default_factory=dict)
    base_rig: RigParams = field(default_factory=RigParams)
    base_variation: StrikeVariation = field(default_factory=StrikeVariation)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.free)

    def start_unit(self) -> FloatArray:
        return np.array([p.to_unit(p.start) for p in self.free], dtype=float)

    def values(self, u: Sequence[float] | FloatArray) -> dict[str, float]:
        """The free parameters' values at the unit-cube point ``u``."""
        return {p.name: p.from_unit(x) for p, x in zip(self.free, u, strict=True)}

    def unit(self, values: Mapping[str, float]) -> FloatArray:
        return np.array([p.to_unit(values[p.name]) for p in self.free], dtype=float)

    def realise(self, values: Mapping[str, float]) -> Realisation:
        """The rig and variation of ``values`` (free) on top of the fixed ones and the base.

        Raises :class:`~rigtwin.twin.params.ParameterError` for an impossible rig (e.g. ``c0``
        above ``cmax``); the objective treats that candidate as infeasible.
        """
        everything = {**self.fixed, **values}
        rig, variation, scale = self.base_rig, self.base_variation, 1.0
        nested: dict[str, float] = {}
        flat: dict[str, float] = {}
        for name, value in everything.items():
            if name == "gain_scale":
                scale = float(value)
            elif name == "variation":
                variation = replace(
                    variation,
                    contact_stiffness_rel_std=variation.contact_stiffness_rel_std * value,
                    friction_rel_std=variation.friction_rel_std * value,
                    contact_offset_std_rad=variation.contact_offset_std_rad * value,
                )
            else:
                target = _field_of(name)
                if target.startswith("trajectory."):
                    nested[target.removeprefix("trajectory.")] = float(value)
                else:
                    flat[target] = float(value)
        if scale != 1.0:
            for gain in _GAINS:
                flat.setdefault(gain, float(getattr(rig, gain)) * scale)
        overrides: dict[str, Any] = dict(flat)
        if nested:
            overrides["trajectory"] = nested
        if overrides:
            rig = rig.with_overrides(**overrides)
        return Realisation(rig=rig, variation=variation, gain_scale=scale)

    def describe(self) -> list[dict[str, Any]]:
        """Each free parameter as JSON-ready fields (for the page and calibration.json)."""
        return [{"name": p.name, "what": p.what, "unit": p.unit, "low": p.low, "high": p.high,
                 "start": p.start, "log": p.log} for p in self.free]


# ---------------------------------------------------------------- parsing


def _base_value(name: str, rig: RigParams) -> float | None:
    if name in ("gain_scale", "variation"):
        return 1.0
    return _rig_value(rig, _field_of(name))


def _default_bounds(name: str, base: float | None) -> tuple[float, float, bool] | None:
    known = KNOWN.get(name)
    if known is not None:
        return known.low, known.high, known.log
    if base is None or base <= 0:
        return None
    return base / 10.0, base * 10.0, True


class _Collector:
    """Gathers every problem of a parameter table, then raises them together."""

    def __init__(self) -> None:
        self.problems: list[str] = []

    def add(self, where: str, message: str) -> None:
        self.problems.append(f"{where}: {message}")

    def raise_if_any(self) -> None:
        if self.problems:
            raise CalibrationError(f"{len(self.problems)} problem(s) in the free parameters:\n  "
                                   + "\n  ".join(self.problems))


def _known_names() -> str:
    return ", ".join(KNOWN) + " or a [rig] field such as cir_nms_per_rad"


def _check_name(name: str, where: str, bag: _Collector) -> bool:
    if name in KNOWN or name in _RIG_FIELDS:
        return True
    bag.add(where, f"unknown parameter {name!r}; use one of {_known_names()}")
    return False


def _free(name: str, where: str, bag: _Collector, rig: RigParams, *, low: float | None,
          high: float | None, start: float | None, log: bool | None) -> FreeParameter | None:
    base = _base_value(name, rig)
    defaults = _default_bounds(name, base)
    if (low is None or high is None) and defaults is None:
        bag.add(where, f"{name} has no default bounds (its base value is {base!r}); give them "
                       "as low:high")
        return None
    lo = low if low is not None else defaults[0] if defaults else math.nan
    hi = high if high is not None else defaults[1] if defaults else math.nan
    use_log = log if log is not None else (defaults[2] if defaults else lo > 0)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        bag.add(where, f"bounds [{lo:g}, {hi:g}] are empty or not finite; need low < high")
        return None
    if use_log and lo <= 0:
        bag.add(where, f"a log-scaled parameter needs low > 0, got {lo:g}; raise low or set "
                       "log = false")
        return None
    first = start if start is not None else base
    if first is None or not math.isfinite(first):
        bag.add(where, f"{name} has no start; give one as low:start:high")
        return None
    if not lo <= first <= hi:
        what = "start" if start is not None else f"start (the base value {first:g})"
        bag.add(where, f"{what} lies outside the bounds [{lo:g}, {hi:g}]; give a start inside "
                       f"them ({name}={lo:g}:START:{hi:g}) or widen the bounds")
        return None
    known = KNOWN.get(name)
    return FreeParameter(name=name, what=known.what if known else name,
                         unit=known.unit if known else _unit_of(name), low=float(lo),
                         high=float(hi), start=float(first), log=bool(use_log))


def _unit_of(name: str) -> str:
    for suffix, unit in (("_nms_per_rad", "N·m·s/rad"), ("_nm_per_rad", "N·m/rad"),
                         ("_n_per_m", "N/m"), ("_ns_per_m", "N·s/m"), ("_kgm2", "kg·m²"),
                         ("_kg", "kg"), ("_m", "m"), ("_n", "N")):
        if name.endswith(suffix):
            return unit
    return "1"


def _check_conflicts(names: Sequence[str], bag: _Collector, where: str) -> None:
    fields_of = [_field_of(n) for n in names]
    for i, name in enumerate(names):
        if fields_of.index(fields_of[i]) != i:
            bag.add(where, f"{name} is given twice (also as {names[fields_of.index(fields_of[i])]}"
                           "); keep one")
    if "gain_scale" in names:
        for gain in _GAINS:
            if gain in names:
                bag.add(where, f"gain_scale and {gain} both set {gain}; free one or the other")


def _finish(free: list[FreeParameter], fixed: dict[str, float], bag: _Collector,
            where: str, rig: RigParams, variation: StrikeVariation) -> ParameterSpace:
    _check_conflicts([*(p.name for p in free), *fixed], bag, where)
    if not free and not bag.problems:
        bag.add(where, "no free parameter; free at least one (e.g. gain_scale)")
    bag.raise_if_any()
    space = ParameterSpace(free=tuple(free), fixed=fixed, base_rig=rig, base_variation=variation)
    try:
        space.realise({p.name: p.start for p in free})
    except ParameterError as err:
        raise CalibrationError(f"{where}: the start is not a valid rig ({err}); change the "
                               "start or the fixed values") from err
    return space


def _number(text: str, where: str, what: str, bag: _Collector) -> float | None:
    try:
        value = float(text)
    except ValueError:
        bag.add(where, f"{what} {text!r} is not a number")
        return None
    if not math.isfinite(value):
        bag.add(where, f"{what} {text!r} must be finite")
        return None
    return value


def parse_params(text: str, *, rig: RigParams | None = None,
                 variation: StrikeVariation | None = None) -> ParameterSpace:
    """The space of a ``--params`` text (module docstring); base values from ``rig``."""
    rig, variation = rig or RigParams(), variation or StrikeVariation()
    bag = _Collector()
    free: list[FreeParameter] = []
    fixed: dict[str, float] = {}
    tokens = [t.strip() for t in text.split(",")]
    if not text.strip():
        bag.add("--params", "is empty; name at least one parameter, e.g. --params gain_scale")
    for token in (t for t in tokens if text.strip()):
        where = f"--params token {token!r}"
        if not token:
            bag.add("--params", f"{text!r} has an empty token (two commas, or a trailing comma)")
            continue
        name, sep, rest = (s.strip() for s in token.partition("="))
        if not _check_name(name, where, bag):
            continue
        if not sep:
            low = high = start = None
        else:
            parts = rest.split(":")
            if len(parts) == 1:
                value = _number(parts[0], where, "value", bag)
                if value is not None:
                    fixed[name] = value
                continue
            if len(parts) not in (2, 3):
                bag.add(where, "expected NAME, NAME=VALUE, NAME=LOW:HIGH or NAME=LOW:START:HIGH")
                continue
            labels = ("low", "start", "high") if len(parts) == 3 else ("low", "high")
            numbers = [_number(p, where, w, bag) for p, w in zip(parts, labels, strict=True)]
            if any(n is None for n in numbers):
                continue
            low, high = numbers[0], numbers[-1]
            start = numbers[1] if len(numbers) == 3 else None
        made = _free(name, where, bag, rig, low=low, high=high, start=start, log=None)
        if made is not None:
            free.append(made)
    return _finish(free, fixed, bag, "--params", rig, variation)


def space_from_table(table: Mapping[str, Any], *, where: str,
                     lines: Mapping[str, int] | None = None, rig: RigParams | None = None,
                     variation: StrikeVariation | None = None) -> ParameterSpace:
    """The space of a targets file's ``[parameters]`` table; empty → :data:`DEFAULT_FREE`.

    ``where`` names the file in messages; ``lines`` gives each entry's line.
    """
    rig, variation = rig or RigParams(), variation or StrikeVariation()
    if not table:
        return parse_params(",".join(DEFAULT_FREE), rig=rig, variation=variation)
    bag = _Collector()
    free: list[FreeParameter] = []
    fixed: dict[str, float] = {}
    lines = lines or {}
    for name, spec in table.items():
        entry = f"{where}: [parameters] {name}"
        if name in lines:
            entry += f" (line {lines[name]})"
        if not _check_name(name, entry, bag):
            continue
        if isinstance(spec, bool) or not isinstance(spec, int | float | Mapping):
            bag.add(entry, "must be a number (fixed) or a table {low, high, start, log}")
            continue
        if not isinstance(spec, Mapping):
            if math.isfinite(spec):
                fixed[name] = float(spec)
            else:
                bag.add(entry, f"value {spec!r} must be finite")
            continue
        unknown = sorted(set(spec) - {"low", "high", "start", "log"})
        if unknown:
            bag.add(entry, f"unknown key(s) {', '.join(unknown)}; use low, high, start, log")
            continue
        numbers: dict[str, float | None] = {}
        for key in ("low", "high", "start"):
            value = spec.get(key)
            ok = value is None or (not isinstance(value, bool) and isinstance(value, int | float))
            if not ok:
                bag.add(entry, f"{key} = {value!r} must be a number")
            numbers[key] = float(value) if ok and value is not None else None
        log = spec.get("log")
        if log is not None and not isinstance(log, bool):
            bag.add(entry, f"log = {log!r} must be true or false")
            log = None
        made = _free(name, entry, bag, rig, low=numbers["low"], high=numbers["high"],
                     start=numbers["start"], log=log)
        if made is not None:
            free.append(made)
    return _finish(free, fixed, bag, f"{where}: [parameters]", rig, variation)
