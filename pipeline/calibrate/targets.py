"""The targets file of ``rigtwin calibrate``: statistics of conditions, each with a value to meet.

A targets file is TOML, one ``[[target]]`` table per target::

    [[target]]
    group = "Table I"
    statistic = "cp"
    eta = 0.5
    value = 1.0
    tolerance = 0.15
    source = "Table I: cp at η = 0.5"

Keys of a target:

===============  ==========================================================================
``statistic``    ``mean``, ``std``, ``cv`` (of a ``quantity`` under a ``profile``), ``cvr`` (of a
                 ``profile``, paper eq. 8), ``alpha``/``beta`` (of a ``quantity``'s statistic
                 ``of``, in %, Tables II–IV: ``100·(h − cm)/cm``, ``100·(h − cp)/cp``),
                 ``cp``/``cm`` (Table I's derived constants, in the controller's units: see
                 :mod:`rigtwin.pipeline.calibrate.space`)
``quantity``     ``peak_force``, ``peak_displacement``, ``peak_velocity``, ``rms_power``
                 (docs/metrics.md); for ``alpha``/``beta`` also ``cvr``
``of``           ``alpha``/``beta`` only: ``mean`` or ``std`` (``value`` for ``cvr``, the default)
``profile``      ``hyperbolic``, ``medium_constant``, ``peak_constant``
``eta``          one η ≥ 0, or a list of them with ``reduce`` = ``mean``, ``min`` or ``max``
                 (e.g. "≈ 11 N at every η": the mean over η; "the lowest std": the min)
``value``        the number to meet, in the statistic's unit (:data:`UNITS`)
``tolerance``    half-width of the band the twin must fall in (met: ``|twin − value| ≤ tol``)
``uncertainty``  or a standard uncertainty (met: within ``2·uncertainty``); exactly one of the two
``source``       where the value comes from (table, section, figure), required
``group``        targets refitted together on the page (default: the ``source``)
``weight``       multiplies the target's term in the objective (default 1)
``required``     ``true``: the calibration stays inside the target's band where it can (outside,
                 :data:`~rigtwin.pipeline.calibrate.objective.REQUIRED_PENALTY` per squared band
                 beyond it is added to the objective; default ``false``)
``name``         a unique label (default: built from the statistic and condition)
``note``         free text shown beside the target
===============  ==========================================================================

Besides the targets a file may hold ``title = "..."`` and a ``[parameters]`` table (the free
parameters, :mod:`rigtwin.pipeline.calibrate.space`). :func:`load_targets` reads a file strictly:
every problem of every entry is collected and reported at once, each naming the file, the entry
(its number, name and line) and what to do.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rigtwin.pipeline.analysis.metrics import QUANTITIES
from rigtwin.pipeline.errors import CalibrationError
from rigtwin.twin.damping import PROFILE_KINDS

__all__ = [
    "REDUCTIONS",
    "STATISTICS",
    "UNITS",
    "CalibrationError",
    "Target",
    "TargetSet",
    "load_targets",
    "parse_targets",
]


STATISTICS: tuple[str, ...] = ("alpha", "beta", "cm", "cp", "cv", "cvr", "mean", "std")
"""Every ``statistic`` a target may name, sorted."""

REDUCTIONS: tuple[str, ...] = ("max", "mean", "min")
"""How a target over a list of η combines the per-η values."""

_QUANTITY_UNITS: dict[str, str] = {
    "peak_force": "N", "peak_displacement": "rad", "peak_velocity": "rad/s", "rms_power": "W",
}
UNITS: dict[str, str] = {"alpha": "%", "beta": "%", "cm": "N·m·s/rad", "cp": "N·m·s/rad",
                         "cv": "1", "cvr": "1"}
"""Unit of each statistic's value (``mean``/``std`` take their quantity's unit)."""

_KEYS = frozenset({"name", "group", "statistic", "quantity", "of", "profile", "eta", "reduce",
                   "value", "tolerance", "uncertainty", "source", "weight", "required", "note"})
_TOP_KEYS = ("parameters", "target", "title")
_LABELS = {"peak_force": "peak force", "peak_displacement": "peak displacement",
           "peak_velocity": "peak velocity", "rms_power": "RMS power", "cvr": "Cvr"}


@dataclass(frozen=True, kw_only=True)
class Target:
    """One validated target (module docstring); ``index`` is its 1-based place in the file."""

    index: int
    name: str
    group: str
    statistic: str
    quantity: str | None
    of: str | None
    profile: str | None
    etas: tuple[float, ...]
    reduce: str | None
    value: float
    tolerance: float | None
    uncertainty: float | None
    source: str
    weight: float = 1.0
    required: bool = False
    note: str = ""

    @property
    def scale(self) -> float:
        """What one unit of the standardised residual ``(twin − value)/scale`` is."""
        return float(self.tolerance if self.tolerance is not None else self.uncertainty or 1.0)

    @property
    def band(self) -> float:
        """Half-width of the band in which the target is met (tolerance, or 2 uncertainties)."""
        return self.tolerance if self.tolerance is not None else 2.0 * float(self.uncertainty or 0)

    @property
    def unit(self) -> str:
        if self.statistic in ("mean", "std"):
            return _QUANTITY_UNITS[str(self.quantity)]
        return UNITS[self.statistic]

    def met(self, twin: float) -> bool:
        return math.isfinite(twin) and abs(twin - self.value) <= self.band * (1 + 1e-12)

    def describe(self) -> str:
        """What the target measures, e.g. ``"β of the mean peak force, η = 0.5"``."""
        what = _LABELS.get(str(self.quantity), str(self.quantity))
        if self.statistic in ("alpha", "beta"):
            greek = "α" if self.statistic == "alpha" else "β"
            text = (f"{greek} of Cvr" if self.quantity == "cvr"
                    else f"{greek} of the {self.of} {what}")
        elif self.statistic in ("mean", "std", "cv"):
            text = f"{self.statistic} {what}, {self.profile}"
        elif self.statistic == "cvr":
            text = f"Cvr, {self.profile}"
        else:
            text = self.statistic
        return f"{text}, {_eta_text(self.etas, self.reduce)}"


def _eta_text(etas: Sequence[float], reduce: str | None) -> str:
    if len(etas) == 1:
        return f"η = {etas[0]:g}"
    return f"{reduce} over η ∈ {{{', '.join(f'{e:g}' for e in etas)}}}"


@dataclass(frozen=True, kw_only=True)
class TargetSet:
    """The targets of one file, with its ``[parameters]`` table (raw, checked by ``space``)."""

    path: Path
    title: str
    targets: tuple[Target, ...]
    parameters: Mapping[str, Any]
    parameter_lines: Mapping[str, int]

    @property
    def etas(self) -> tuple[float, ...]:
        """Every η a target needs, sorted: the conditions each candidate is simulated at."""
        return tuple(sorted({e for t in self.targets for e in t.etas}))

    @property
    def groups(self) -> tuple[str, ...]:
        """The groups in order of first appearance."""
        return tuple(dict.fromkeys(t.group for t in self.targets))

    def in_group(self, group: str) -> tuple[Target, ...]:
        return tuple(t for t in self.targets if t.group == group)


def _entry_lines(text: str) -> list[int]:
    """1-based line of every ``[[target]]`` header (tomllib gives no positions)."""
    pattern = re.compile(r"^\s*\[\[\s*target\s*\]\]")
    return [i + 1 for i, line in enumerate(text.splitlines()) if pattern.match(line)]


def _parameter_lines(text: str) -> dict[str, int]:
    """Line of each entry of ``[parameters]`` (``name = ...`` or ``[parameters.name]``)."""
    out: dict[str, int] = {}
    table = ""
    for i, line in enumerate(text.splitlines(), start=1):
        header = re.match(r"^\s*\[\s*([^\[\]]+?)\s*\]\s*(#.*)?$", line)
        if header:
            table = header.group(1)
            if table.startswith("parameters."):
                out.setdefault(table.removeprefix("parameters.").strip('"'), i)
            continue
        key = re.match(r"^\s*([A-Za-z0-9_.\"-]+)\s*=", line)
        if key and table == "parameters":
            out.setdefault(key.group(1).strip('"'), i)
    return out


def _choice(entry: Mapping[str, Any], key: str, choices: Sequence[str], problems: list[str],
            *, required: bool) -> str | None:
    value = entry.get(key)
    if value is None:
        if required:
            problems.append(f"{key} is missing; give one of {', '.join(choices)}")
        return None
    if not isinstance(value, str) or value not in choices:
        problems.append(f"unknown {key} {value!r}; use one of {', '.join(choices)}")
        return None
    return value


def _number(entry: Mapping[str, Any], key: str, problems: list[str], *,
            positive: bool = False) -> float | None:
    value = entry.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        problems.append(f"{key} = {value!r} must be a finite number")
        return None
    if positive and value <= 0:
        problems.append(f"{key} = {value!r} must be > 0")
        return None
    return float(value)


def _etas(entry: Mapping[str, Any], problems: list[str]) -> tuple[float, ...]:
    raw = entry.get("eta")
    if raw is None:
        problems.append("eta is missing; give the condition's η (a number, or a list with reduce)")
        return ()
    values = raw if isinstance(raw, list) else [raw]
    etas = []
    for value in values:
        if isinstance(value, bool) or not isinstance(value, int | float):
            problems.append(f"eta {value!r} is not a number")
        elif not (math.isfinite(value) and value >= 0):
            problems.append(f"eta = {value!r} is not a condition: η must be finite and >= 0 "
                            "(paper eq. 1)")
        else:
            etas.append(float(value))
    if isinstance(raw, list) and not raw:
        problems.append("eta = [] names no condition; give at least one η")
    if len(set(etas)) != len(etas):
        problems.append(f"eta = {raw!r} repeats a value")
    return tuple(etas)


def _fields(entry: Mapping[str, Any], statistic: str | None, problems: list[str]) -> tuple[
        str | None, str | None, str | None]:
    """``(quantity, of, profile)`` as ``statistic`` needs them."""
    quantities = tuple(QUANTITIES)
    quantity = of = profile = None
    if statistic in ("mean", "std", "cv"):
        quantity = _choice(entry, "quantity", quantities, problems, required=True)
        profile = _choice(entry, "profile", PROFILE_KINDS, problems, required=True)
        unwanted: tuple[str, ...] = ("of",)
    elif statistic == "cvr":
        profile = _choice(entry, "profile", PROFILE_KINDS, problems, required=True)
        unwanted = ("quantity", "of")
    elif statistic in ("alpha", "beta"):
        quantity = _choice(entry, "quantity", (*quantities, "cvr"), problems, required=True)
        if quantity == "cvr":
            of = _choice(entry, "of", ("value",), problems, required=False) or "value"
        elif quantity is not None:
            of = _choice(entry, "of", ("mean", "std"), problems, required=True)
        unwanted = ("profile",)
    elif statistic in ("cp", "cm"):
        unwanted = ("quantity", "of", "profile")
    else:
        return None, None, None
    for key in unwanted:
        if key in entry:
            problems.append(f"{key} does not apply to statistic {statistic!r}; remove it")
    return quantity, of, profile


def _target(index: int, entry: Any, problems: list[str]) -> Target | None:
    if not isinstance(entry, Mapping):
        problems.append("is not a table")
        return None
    for key in sorted(set(entry) - _KEYS):
        problems.append(f"unknown key {key!r}; known keys are {', '.join(sorted(_KEYS))}")
    statistic = _choice(entry, "statistic", STATISTICS, problems, required=True)
    quantity, of, profile = _fields(entry, statistic, problems)
    etas = _etas(entry, problems)
    reduce = None
    if len(etas) > 1 or (isinstance(entry.get("eta"), list) and len(entry["eta"]) > 1):
        reduce = _choice(entry, "reduce", REDUCTIONS, problems, required=True)
    elif "reduce" in entry:
        problems.append("reduce applies to a list of η only; remove it or give eta as a list")
    value = _number(entry, "value", problems)
    if value is None and "value" not in entry:
        problems.append("value is missing")
    tolerance = _number(entry, "tolerance", problems, positive=True)
    uncertainty = _number(entry, "uncertainty", problems, positive=True)
    if ("tolerance" in entry) == ("uncertainty" in entry):
        problems.append("give exactly one of tolerance (a band) and uncertainty (a standard "
                        "uncertainty)")
    weight = _number(entry, "weight", problems, positive=True)
    required = entry.get("required", False)
    if not isinstance(required, bool):
        problems.append(f"required = {required!r} must be true or false")
        required = False
    source = entry.get("source")
    if not isinstance(source, str) or not source.strip():
        problems.append("source is missing; say where the value comes from (table, section)")
        source = ""
    texts = {}
    for key in ("name", "group", "note"):
        if key in entry and not isinstance(entry[key], str):
            problems.append(f"{key} must be a string")
        texts[key] = entry.get(key) if isinstance(entry.get(key), str) else None
    if problems or statistic is None or value is None:
        return None
    target = Target(
        index=index, name="", group=texts["group"] or source, statistic=statistic,
        quantity=quantity, of=of, profile=profile, etas=etas, reduce=reduce, value=value,
        tolerance=tolerance, uncertainty=uncertainty, source=source,
        weight=1.0 if weight is None else weight, required=required, note=texts["note"] or "",
    )
    return replace(target, name=texts["name"] or target.describe())


def parse_targets(text: str, path: Path) -> TargetSet:
    """The validated targets of a file's ``text`` (``path`` names it in messages).

    Raises :class:`CalibrationError` listing every problem: unknown keys, an unknown statistic,
    quantity or profile, a condition that does not exist (η missing, negative or not a number),
    a missing value, tolerance/uncertainty or source, duplicate names.
    """
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise CalibrationError(f"{path}: not valid TOML ({err}); fix the syntax") from err
    problems: list[str] = []
    for key in sorted(set(document) - set(_TOP_KEYS)):
        problems.append(f"{path}: unknown top-level key {key!r}; a targets file holds "
                        f"{', '.join(_TOP_KEYS)}")
    entries = document.get("target", [])
    if not isinstance(entries, list) or not entries:
        problems.append(f"{path}: no [[target]] entries; add at least one "
                        "(see docs/calibration.md)")
        entries = entries if isinstance(entries, list) else []
    lines = _entry_lines(text)
    targets: list[Target] = []
    for i, entry in enumerate(entries, start=1):
        mine: list[str] = []
        target = _target(i, entry, mine)
        label = entry.get("name") if isinstance(entry, Mapping) else None
        where = f"{path}: [[target]] #{i}"
        if label:
            where += f" ({label!r})"
        if i <= len(lines):
            where += f", line {lines[i - 1]}"
        problems += [f"{where}: {p}" for p in mine]
        if target is not None:
            targets.append(target)
    seen: dict[str, int] = {}
    for t in targets:
        if t.name in seen:
            problems.append(f"{path}: [[target]] #{t.index}: name {t.name!r} repeats that of "
                            f"#{seen[t.name]}; give each target its own name")
        seen.setdefault(t.name, t.index)
    parameters = document.get("parameters", {})
    if not isinstance(parameters, Mapping):
        problems.append(f"{path}: parameters must be a table ([parameters])")
        parameters = {}
    title = document.get("title", "")
    if not isinstance(title, str):
        problems.append(f"{path}: title must be a string")
        title = ""
    if problems:
        raise CalibrationError(
            f"{len(problems)} problem(s) in the targets file:\n  " + "\n  ".join(problems))
    return TargetSet(path=path, title=title or path.stem, targets=tuple(targets),
                     parameters=dict(parameters), parameter_lines=_parameter_lines(text))


def load_targets(path: Path) -> TargetSet:
    """Read and validate a targets file (:func:`parse_targets`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise CalibrationError(f"{path}: cannot read the targets file ({err.strerror}); check "
                               "the path given to --targets") from err
    return parse_targets(text, path)
