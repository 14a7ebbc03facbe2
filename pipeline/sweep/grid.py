"""The design grid of a sweep: which profile and trajectory parameters vary, and how.

A grid spec is a comma-separated list of ``NAME=VALUES`` tokens::

    eta=0:2:21,cmax=2:8:7,c0=0.2,amplitude=4.97

``VALUES`` is either one number or ``start:stop:count`` (``count`` evenly spaced values from
``start`` to ``stop`` inclusive, as ``numpy.linspace``; at most :data:`MAX_AXIS_VALUES` per
parameter and :data:`MAX_DESIGNS` in all). The names, with the unit each takes:

==============  ======================================  ==========================  ==========
name            what                                    result column               unit
==============  ======================================  ==========================  ==========
``eta``         slope η of the hyperbolic profile       ``eta``                     1/rad
``c0``          minimum damping (paper eq. 1)           ``c0_nms_per_rad``          N·m·s/rad
``cmax``        maximum damping (paper eq. 1)           ``cmax_nms_per_rad``        N·m·s/rad
``amplitude``   plate trajectory amplitude ``A``        ``amplitude_rad``           rad
``frequency``   plate trajectory frequency ``f``        ``frequency_hz``            Hz
==============  ======================================  ==========================  ==========

Every name may also be written as its result column. ``eta`` must be given; the others default
to the campaign's (or docs/rig.md's) values. The grid is the Cartesian product, in the order of the
table above (η varies slowest); candidate ``i`` of a grid is always the same design.

Each candidate's strike-to-strike variation is seeded by :func:`candidate_seed` from the sweep's
seed and the candidate's own parameters, never from its position or from the scheduling, so a
candidate's result does not depend on the grid it is part of or on where it ran.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rigtwin.pipeline.errors import GridError
from rigtwin.pipeline.storage.schema import derive_seed
from rigtwin.twin.params import RigParams
from rigtwin.twin.variation import StrikeVariation

__all__ = [
    "AXES",
    "MAX_AXIS_VALUES",
    "MAX_DESIGNS",
    "Axis",
    "Candidate",
    "GridSpec",
    "candidate_seed",
    "parse_grid",
    "parse_variation",
]

MAX_AXIS_VALUES = 10_000
"""The most values one parameter of a grid may take (``start:stop:count``)."""
MAX_DESIGNS = 1_000_000
"""The most designs a grid may hold (the product of its parameters' counts)."""


@dataclass(frozen=True, kw_only=True)
class _AxisInfo:
    name: str
    column: str
    what: str
    unit: str


AXES: tuple[_AxisInfo, ...] = (
    _AxisInfo(name="eta", column="eta", what="hyperbolic slope η", unit="1/rad"),
    _AxisInfo(name="c0", column="c0_nms_per_rad", what="minimum damping c0", unit="N·m·s/rad"),
    _AxisInfo(name="cmax", column="cmax_nms_per_rad", what="maximum damping cmax",
              unit="N·m·s/rad"),
    _AxisInfo(name="amplitude", column="amplitude_rad", what="trajectory amplitude A",
              unit="rad"),
    _AxisInfo(name="frequency", column="frequency_hz", what="trajectory frequency f", unit="Hz"),
)
"""The parameters a grid may name, in grid order (the first varies slowest)."""

_BY_NAME = {a.name: a for a in AXES} | {a.column: a for a in AXES}
PARAM_COLUMNS: tuple[str, ...] = tuple(a.column for a in AXES)
"""The candidate's parameter columns in the results, in grid order."""


@dataclass(frozen=True, kw_only=True)
class Axis:
    """One named parameter of the grid and the values it takes."""

    name: str
    column: str
    values: tuple[float, ...]
    token: str
    """The spec token it came from (``"eta=0:2:21"``), or ``""`` for a default."""

    @property
    def swept(self) -> bool:
        return len(self.values) > 1


@dataclass(frozen=True, kw_only=True)
class Candidate:
    """One design: every parameter of :data:`AXES` (keyed by result column) and its grid index."""

    index: int
    eta: float
    c0_nms_per_rad: float
    cmax_nms_per_rad: float
    amplitude_rad: float
    frequency_hz: float

    def params(self) -> dict[str, float]:
        """The parameters by result column, in grid order."""
        return {c: getattr(self, c) for c in PARAM_COLUMNS}

    def rig(self, base: RigParams) -> RigParams:
        """``base`` with this candidate's ``c0``, ``cmax`` and trajectory."""
        return base.with_overrides(
            c0_nms_per_rad=self.c0_nms_per_rad,
            cmax_nms_per_rad=self.cmax_nms_per_rad,
            trajectory={"amplitude_rad": self.amplitude_rad, "frequency_hz": self.frequency_hz},
        )

    @property
    def key(self) -> str:
        """A stable 16-hex-digit name of the design (its parameters, exactly)."""
        blob = json.dumps([float(v).hex() for v in self.params().values()])
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def candidate_seed(seed: int, candidate: Candidate, *, common_strikes: bool = False) -> int:
    """The strike-variation seed of ``candidate`` in a sweep seeded ``seed`` (a 63-bit integer).

    It depends on the sweep seed and the candidate's parameters only (exact float bits), so the
    same design gets the same strikes whatever grid, chunk or worker it is evaluated in, and the
    hyperbolic profile and its derived constants see the same strikes (common random numbers).
    ``common_strikes`` (the default of ``rigtwin sweep``; ``--independent`` turns it off) drops
    the parameters: every design of the sweep sees the same strike draws, so differences between
    designs are not blurred by their draws.
    """
    params = [] if common_strikes else [float(v).hex() for v in candidate.params().values()]
    return derive_seed(int(seed), params, bits=63)


@dataclass(frozen=True, kw_only=True)
class GridSpec:
    """A parsed grid: one :class:`Axis` per parameter of :data:`AXES` (defaults filled in)."""

    text: str
    axes: tuple[Axis, ...]

    @property
    def swept(self) -> tuple[Axis, ...]:
        """The axes with more than one value (the dimensions of the heat maps)."""
        return tuple(a for a in self.axes if a.swept)

    @property
    def size(self) -> int:
        return math.prod(len(a.values) for a in self.axes)

    def axis(self, name: str) -> Axis:
        info = _BY_NAME[name]
        return next(a for a in self.axes if a.name == info.name)

    def candidates(self) -> list[Candidate]:
        """Every design of the grid, η varying slowest (see the module docstring)."""
        out = []
        for index, values in enumerate(itertools.product(*(a.values for a in self.axes))):
            out.append(Candidate(index=index, **dict(zip(PARAM_COLUMNS, values, strict=True))))
        return out


def _number(text: str, token: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise GridError(f"--grid token {token!r}: {what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise GridError(f"--grid token {token!r}: {what} {text!r} must be finite")
    return value


def _values(token: str, text: str) -> tuple[float, ...]:
    parts = text.split(":")
    if len(parts) == 1:
        return (_number(parts[0], token, "value"),)
    if len(parts) != 3:
        raise GridError(
            f"--grid token {token!r}: expected one number or start:stop:count "
            f"(e.g. eta=0:2:21), got {len(parts)} ':'-separated fields"
        )
    start = _number(parts[0], token, "start")
    stop = _number(parts[1], token, "stop")
    try:
        count = int(parts[2])
    except ValueError:
        raise GridError(
            f"--grid token {token!r}: count {parts[2]!r} must be a whole number >= 1"
        ) from None
    if count < 1:
        raise GridError(f"--grid token {token!r}: count {count} must be >= 1")
    if count > MAX_AXIS_VALUES:
        raise GridError(f"--grid token {token!r}: count {count} is over the limit of "
                        f"{MAX_AXIS_VALUES} values per parameter; use fewer values")
    if count == 1 and start != stop:
        raise GridError(
            f"--grid token {token!r}: count 1 needs start == stop; write {token.split('=')[0]}="
            f"{parts[0]} for a single value"
        )
    if stop < start:
        raise GridError(f"--grid token {token!r}: stop {stop:g} is below start {start:g}")
    return tuple(float(v) for v in np.linspace(start, stop, count))


def _check_range(axis: Axis) -> None:
    where = f"--grid token {axis.token!r}" if axis.token else f"default {axis.name}"
    low = min(axis.values)
    if axis.name in ("amplitude", "frequency"):
        if low <= 0:
            raise GridError(f"{where}: {axis.name} must be > 0, got {low:g}")
    elif low < 0:
        raise GridError(f"{where}: {axis.name} must be >= 0, got {low:g}")


def parse_grid(text: str, *, base: RigParams | None = None) -> GridSpec:
    """Parse a grid spec (module docstring); parameters it does not name come from ``base``.

    Raises :class:`GridError` naming the bad token: an unknown or repeated name, a malformed
    number or range, a value out of range, a missing ``eta``, or ``c0`` above ``cmax``.
    """
    base = base or RigParams()
    given: dict[str, Axis] = {}
    tokens = [t.strip() for t in text.split(",")]
    if not text.strip():
        raise GridError("--grid is empty; give at least eta, e.g. --grid eta=0:2:21")
    for token in tokens:
        if not token:
            raise GridError(f"--grid {text!r}: empty token (two commas, or a trailing comma)")
        name, sep, rest = token.partition("=")
        name = name.strip()
        if not sep:
            raise GridError(f"--grid token {token!r}: expected NAME=VALUES, e.g. eta=0:2:21")
        info = _BY_NAME.get(name)
        if info is None:
            known = ", ".join(a.name for a in AXES)
            raise GridError(f"--grid token {token!r}: unknown parameter {name!r}; known: {known}")
        if info.name in given:
            raise GridError(
                f"--grid token {token!r}: {info.name} is already given by "
                f"{given[info.name].token!r}"
            )
        given[info.name] = Axis(name=info.name, column=info.column,
                                values=_values(token, rest.strip()), token=token)
    if "eta" not in given:
        raise GridError(f"--grid {text!r}: eta is missing; add e.g. eta=0:2:21")
    defaults = {
        "c0": base.c0_nms_per_rad,
        "cmax": base.cmax_nms_per_rad,
        "amplitude": base.trajectory.amplitude_rad,
        "frequency": base.trajectory.frequency_hz,
    }
    axes = []
    for info in AXES:
        axis = given.get(info.name) or Axis(
            name=info.name, column=info.column, values=(float(defaults[info.name]),), token=""
        )
        _check_range(axis)
        axes.append(axis)
    spec = GridSpec(text=text, axes=tuple(axes))
    if spec.size > MAX_DESIGNS:
        raise GridError(f"--grid {text!r}: {spec.size} designs, over the limit of {MAX_DESIGNS}; "
                        "use fewer values per parameter (or sweep in parts)")
    c0, cmax = spec.axis("c0"), spec.axis("cmax")
    if min(cmax.values) < max(c0.values):
        bad = sum(1 for a in c0.values for b in cmax.values if a > b)
        if bad:
            raise GridError(
                f"--grid: c0 ({c0.token or 'default ' + format(c0.values[0], 'g')}) exceeds cmax "
                f"({cmax.token or 'default ' + format(cmax.values[0], 'g')}) in {bad} "
                "combination(s); the hyperbolic profile needs c0 <= cmax: narrow the ranges"
            )
    return spec


_VARIATION_NAMES = {
    "stiffness": "contact_stiffness_rel_std",
    "drag": "friction_rel_std",
    "offset": "contact_offset_std_rad",
}


def parse_variation(text: str) -> StrikeVariation:
    """The strike-to-strike variation of ``--variation stiffness=0.05,drag=0.1,offset=0.02``.

    ``stiffness``: relative std of the contact stiffness (and damping); ``drag``: relative std of
    the plate's friction ``cie``; ``offset``: std of the contact offset ε [rad], which changes the
    impact speed. Unnamed ones keep :class:`~rigtwin.twin.variation.StrikeVariation`'s defaults; an
    empty text gives the defaults. The seed is set per candidate (:func:`candidate_seed`).
    """
    changes: dict[str, Any] = {}
    for token in (t.strip() for t in text.split(",") if t.strip()):
        name, sep, value = token.partition("=")
        field_name = _VARIATION_NAMES.get(name.strip())
        if not sep or field_name is None:
            known = ", ".join(_VARIATION_NAMES)
            raise GridError(f"--variation token {token!r}: expected NAME=STD with NAME one of "
                            f"{known}")
        number = _number(value.strip(), token, "std")
        if number < 0:
            raise GridError(f"--variation token {token!r}: a standard deviation must be >= 0")
        changes[field_name] = number
    return replace(StrikeVariation(), **changes)
