"""The campaign manifest (``campaign.toml``, docs/logs.md), read strictly.

Every key not listed in docs/logs.md is an error, and so is a missing required key or a value of the
wrong type. ``tomllib`` gives no positions, so the line of each key is found by scanning the text
(:func:`_key_lines`); every :class:`~rigtwin.pipeline.errors.ManifestError` names the file, the
line, the key and what to do. All problems of a manifest are collected and reported at once.

rigtwin's one extension to docs/logs.md is an optional ``[segmentation]`` table with the collision
thresholds of docs/metrics.md (``onset_force_n``, ``release_force_n``, ``window_s``).

Every number has a range (:data:`RANGES`, docs/logs.md), checked here, so a value no rig can have
(a window of 1e300 s, a gear ratio of 0) is a manifest error, not a crash of a later command. The
manifest must be a regular file (a device or a FIFO is refused before anything is read from it);
a UTF-8 byte-order mark is accepted. Log paths and ``[types]`` definitions must resolve inside the
manifest's folder unless ``[campaign] allow_outside = true`` (the ingest confines the files a log
is read from the same way); ``[[log]] sha256`` pins a raw log (verified at ingest).

The channel mapping (docs/logs.md Form 4, explained in docs/channels.md) is read here too: the
``[channels.robot|environment|load_cell]`` tables, each ``[[log]]``'s own ``[log.channels.*]``
tables (replacing the campaign's table for that signal, whole) and ``[types] definitions``.
``[topics]`` stays valid as the short form (a topic per signal); a signal may be given in one of
the two only. Only the shape and vocabulary are checked here; whether a topic, joint or field
exists is the ingest's question (it has the log).
"""

from __future__ import annotations

import math
import os
import re
import stat
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from rigtwin.pipeline.errors import ManifestError, ThresholdError
from rigtwin.pipeline.storage.thresholds import SegmentThresholds
from rigtwin.twin.damping import PROFILE_KINDS
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import MANIFEST_RIG_KEYS, MotorParams, RigParams, Trajectory
from rigtwin.twin.variation import StrikeVariation

__all__ = [
    "EFFORT_UNITS",
    "FORCE_UNITS",
    "MAX_DEPTH",
    "MAX_MANIFEST_BYTES",
    "MAX_NAME_CHARS",
    "MAX_STRING_CHARS",
    "POSITION_UNITS",
    "RANGES",
    "SIGNALS",
    "TIME_UNITS",
    "VELOCITY_UNITS",
    "Channel",
    "LogEntry",
    "Manifest",
    "Topics",
    "load_manifest",
]

MAX_MANIFEST_BYTES = 4 * 1024 * 1024
"""The largest manifest read (bytes): thousands of logs fit many times over."""
MAX_DEPTH = 16
"""The deepest nesting of tables and arrays a manifest may have (the deepest real one is 4)."""
MAX_STRING_CHARS = 4096
"""The longest string or key a manifest may hold (characters)."""
MAX_NAME_CHARS = 200
"""The longest campaign name (characters); dataset folder names derived from it are shortened
with a hash where the file system needs it."""

_TOP_KEYS = ("campaign", "channels", "log", "rig", "segmentation", "topics", "types")
_CAMPAIGN_KEYS = {"name": True, "description": False}  # key -> required
_TOPIC_KEYS = ("environment", "load_cell", "robot")
_SEGMENTATION_KEYS = ("onset_force_n", "release_force_n", "window_s")
_LOG_KEYS = {"path": str, "profile": str, "eta": float, "damping_nms_per_rad": float,
             "channels": dict, "sha256": str}
_SHA256 = re.compile(r"[0-9a-fA-F]{64}")
_NESTED_RIG = {"trajectory": Trajectory, "robot_motor": MotorParams,
               "environment_motor": MotorParams}
_INT_KEYS = frozenset({"counts_per_turn", "environment_contact_qc"})

_INF = math.inf
RANGES: Mapping[str, tuple[float, float, str]] = {
    # [rig] (docs/logs.md): wide enough for any bench-top rig, narrow enough that no product of
    # two of them overflows and no divisor is zero; lower bound > 0 where the value divides
    "pinion_radius_m": (1e-4, 1.0, "m"),
    "kr_nm_per_rad": (0.0, 1e4, "N*m/rad"),
    "cir_nms_per_rad": (0.0, 1e3, "N*m*s/rad"),
    "cie_nms_per_rad": (0.0, 1e3, "N*m*s/rad"),
    "ke_nm_per_rad": (0.0, 1e5, "N*m/rad"),
    "ce_nms_per_rad": (0.0, 1e4, "N*m*s/rad"),
    "c0_nms_per_rad": (0.0, 1e3, "N*m*s/rad"),
    "cmax_nms_per_rad": (0.0, 1e3, "N*m*s/rad"),
    "contact_stiffness_n_per_m": (0.0, 1e9, "N/m"),
    "contact_damping_ns_per_m": (0.0, 1e6, "N*s/m"),
    "robot_inertia_kgm2": (1e-9, 100.0, "kg*m^2"),
    "robot_rotor_inertia_kgm2": (0.0, 1.0, "kg*m^2"),
    "pinion_inertia_kgm2": (0.0, 10.0, "kg*m^2"),
    "robot_mass_kg": (0.0, 1e3, "kg"),
    "environment_inertia_kgm2": (1e-9, 100.0, "kg*m^2"),
    "load_cell_range_n": (1e-3, 1e6, "N"),
    "robot_coulomb_nm": (0.0, 1e3, "N*m"),
    "robot_stribeck_nm": (0.0, 1e3, "N*m"),
    "robot_stribeck_velocity_rad_s": (1e-6, 1e3, "rad/s"),
    "environment_coulomb_nm": (0.0, 1e3, "N*m"),
    "environment_stribeck_nm": (0.0, 1e3, "N*m"),
    "environment_stribeck_velocity_rad_s": (1e-6, 1e3, "rad/s"),
    "controller_period_s": (1e-5, 1.0, "s"),
    "controller_delay_periods": (0, 1000, "periods"),
    "velocity_average_samples": (1, 1000, "samples"),
    "robot_torque_limit_nm": (1e-6, 1e4, "N*m"),
    "trajectory.l0_rad": (-1e3, 1e3, "rad"),
    "trajectory.amplitude_rad": (0.0, 1e3, "rad"),
    "trajectory.frequency_hz": (1e-3, 100.0, "Hz"),
    "motor.counts_per_turn": (1, 1 << 24, "counts"),
    "motor.gear_ratio": (1e-3, 1e4, ""),
    "motor.torque_constant_nm_per_a": (0.0, 100.0, "N*m/A"),
    "motor.environment_contact_qc": (-(1 << 31), (1 << 31) - 1, "counts (int32)"),
    # [segmentation]
    "onset_force_n": (1e-6, 1e5, "N"),
    "release_force_n": (1e-6, 1e5, "N"),
    "window_s": (1e-3, 60.0, "s"),
    # [[log]]
    "eta": (0.0, 100.0, ""),
    "damping_nms_per_rad": (0.0, 1e3, "N*m*s/rad"),
    # [channels.*] (their magnitude; a scale may be negative, to flip a sign)
    "rated_torque_nm": (1e-6, 1e4, "N*m"),
    "position_scale": (1e-12, 1e12, ""),
    "velocity_scale": (1e-12, 1e12, ""),
    "effort_scale": (1e-12, 1e12, ""),
    "scale": (1e-12, 1e12, ""),
    "position_offset_rad": (0.0, 1e4, "rad"),
    "offset_n": (0.0, 1e6, "N"),
}
"""The allowed range ``(low, high, unit)`` of every number a manifest may hold, checked when it
is read (docs/logs.md lists them). ``trajectory.*`` and ``motor.*`` are the keys of
``[rig.trajectory]`` and of both motor tables; for the channel keys the range bounds the
magnitude (a scale may be negative)."""
_SIGNED = frozenset({"position_scale", "velocity_scale", "effort_scale", "scale",
                     "position_offset_rad", "offset_n"})


def _range_text(name: str) -> str:
    low, high, unit = RANGES[name]

    def shown(v: float) -> str:
        return str(v) if isinstance(v, int) else f"{v:g}"

    inner = f"{shown(low)} to {shown(high)}" + (f" {unit}" if unit else "")
    return f"|value| from {inner}" if name in _SIGNED else f"from {inner}"


def _outside_range(name: str, value: float) -> bool:
    """Whether ``value`` lies outside the range of ``name`` (:data:`RANGES`)."""
    low, high, _ = RANGES[name]
    if not math.isfinite(value):
        return True
    size = abs(value) if name in _SIGNED else value
    if name in _SIGNED and value == 0:
        return False  # an offset of 0; a zero scale has its own message
    return not low <= size <= high


@dataclass(frozen=True, kw_only=True)
class Topics:
    """Topic names of the three streams in a bag (docs/logs.md ``[topics]``, defaults of Form 1)."""

    robot: str = "/robot/joint_states"
    environment: str = "/environment/joint_states"
    load_cell: str = "/load_cell/wrench"


SIGNALS = ("robot", "environment", "load_cell")
POSITION_UNITS = ("rad", "deg", "qc", "motor_rad", "motor_deg")
VELOCITY_UNITS = ("rad/s", "deg/s", "rpm", "motor_rad/s")
EFFORT_UNITS = ("N*m", "motor_N*m", "A", "mA", "permille")
FORCE_UNITS = ("N", "kgf", "lbf", "V")
TIME_UNITS = ("s", "ms", "us", "ns")
"""The unit vocabulary of docs/logs.md Form 4 (time units: of a file channel's time column)."""

_STRING_KEYS = ("topic", "joint", "stamp", "file", "group", "channel", "time_column",
                "time_unit", "delimiter", "clock")
_JOINT_STRINGS = ("position_unit", "velocity_unit", "effort_unit", "position_field",
                  "velocity_field", "effort_field", "position_column", "velocity_column",
                  "effort_column")
_JOINT_NUMBERS = ("rated_torque_nm", "position_scale", "position_offset_rad", "velocity_scale",
                  "effort_scale")
_FORCE_STRINGS = ("field", "unit", "tare", "column")
_FORCE_NUMBERS = ("scale", "offset_n")
_CHANNEL_KEYS: Mapping[str, tuple[str, ...]] = {
    "joint": tuple(sorted((*_STRING_KEYS, *_JOINT_STRINGS, *_JOINT_NUMBERS))),
    "load_cell": tuple(sorted(k for k in (*_STRING_KEYS, *_FORCE_STRINGS, *_FORCE_NUMBERS)
                              if k != "joint")),
}
_CHOICES: Mapping[str, tuple[str, ...]] = {
    "stamp": ("header", "receive"), "clock": ("own", "shared"), "tare": ("none", "auto"),
    "position_unit": POSITION_UNITS, "velocity_unit": VELOCITY_UNITS,
    "effort_unit": EFFORT_UNITS, "unit": FORCE_UNITS, "time_unit": TIME_UNITS,
}
_FILE_ONLY = ("group", "channel", "time_column", "time_unit", "delimiter", "clock", "column",
              "position_column", "velocity_column", "effort_column")
_BAG_ONLY = ("topic", "joint", "stamp", "field", "position_field", "velocity_field",
             "effort_field")


@dataclass(frozen=True, kw_only=True)
class Channel:
    """Where one signal is in a log and how to read it (docs/logs.md Form 4).

    ``settings`` holds exactly the keys the manifest gave (validated: known, typed, in the
    vocabulary); what a key left out means depends on the log (the message type, the file kind)
    and is decided by the ingest, which reports every value it used. ``signal`` is ``robot``,
    ``environment`` or ``load_cell``; ``origin`` says where the table came from
    (``[channels.robot]``, ``[[log]] #2 [log.channels.robot]``, ``[topics]``).
    """

    signal: str
    settings: Mapping[str, Any]
    origin: str

    def get(self, key: str, default: Any = None) -> Any:
        return self.settings.get(key, default)

    @property
    def is_file(self) -> bool:
        """Whether the signal is read from a file (TDMS or CSV) instead of a bag topic."""
        return "file" in self.settings

    def as_dict(self) -> dict[str, Any]:
        return dict(sorted(self.settings.items()))


@dataclass(frozen=True, kw_only=True)
class LogEntry:
    """One ``[[log]]`` of the manifest; ``line`` is the line of its ``[[log]]`` header.
    ``channels``: its own ``[log.channels.*]`` tables, by signal."""

    path: str
    profile: str
    eta: float
    damping_nms_per_rad: float | None
    line: int
    channels: Mapping[str, Channel] = field(default_factory=dict)
    problems: tuple[str, ...] = ()
    """What is wrong with its own ``[log.channels.*]`` tables (file:line: message); ingest
    refuses the log with them while the others land."""
    sha256: str | None = None
    """The SHA-256 the manifest pins the raw log to (lower-case hex; docs/logs.md "Pinning a
    log"), verified at ingest; ``None``: not pinned."""

    def as_dict(self) -> dict[str, Any]:
        """The entry as the manifest states it (for the log's metadata and content key)."""
        out: dict[str, Any] = {"path": self.path, "profile": self.profile, "eta": self.eta}
        if self.damping_nms_per_rad is not None:
            out["damping_nms_per_rad"] = self.damping_nms_per_rad
        if self.channels:
            out["channels"] = {k: c.as_dict() for k, c in sorted(self.channels.items())}
        return out


@dataclass(frozen=True, kw_only=True)
class Manifest:
    """A validated campaign manifest. ``root`` is the folder log paths are relative to."""

    path: Path
    root: Path
    name: str
    description: str
    rig: RigParams
    topics: Topics
    thresholds: SegmentThresholds
    logs: tuple[LogEntry, ...]
    channels: Mapping[str, Channel] = field(default_factory=dict)
    """The campaign's ``[channels.*]`` tables, by signal (``[topics]`` entries included, as
    channels holding only a topic)."""
    types: tuple[Path, ...] = ()
    """``[types] definitions``: message definition files (absolute paths)."""
    allow_outside: bool = False
    """``[campaign] allow_outside``: files read may resolve outside :attr:`root`."""
    variation: StrikeVariation | None = None
    """``[rig.variation]``: the rig's strike-to-strike variation (``rigtwin identify`` writes it
    in ``identified.toml``); ``None`` when the manifest has none."""

    def channels_for(self, entry: LogEntry) -> dict[str, Channel]:
        """The channel of each signal for ``entry``: its own table, else the campaign's; a
        signal with neither is absent (the log form's default applies)."""
        out = dict(self.channels)
        out.update(entry.channels)
        return out

    def conditions(self) -> list[tuple[str, float, float | None]]:
        """Sorted unique ``(profile, eta, damping_nms_per_rad)`` of the logs."""
        unique = {(e.profile, e.eta, e.damping_nms_per_rad) for e in self.logs}
        return sorted(unique, key=lambda c: (c[0], c[1], -1.0 if c[2] is None else c[2]))

    def log_path(self, entry: LogEntry) -> Path:
        """The file or folder of ``entry`` on disk."""
        return self.root / entry.path


# ---------------------------------------------------------------------------- line finding

_ARRAY_HEADER = re.compile(r"^\s*\[\[\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]\]")
_TABLE_HEADER = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]")
# the dot only as a separator: a dot inside the repeated part too made a long dotted line
# without "=" backtrack over every way of splitting it (quadratic and worse)
_KEY_LINE = re.compile(r"^\s*([A-Za-z0-9_\-\"']+(?:\s*\.\s*[A-Za-z0-9_\-\"']+)*)\s*=")
_INLINE_KEY = re.compile(r"[{,]\s*([A-Za-z0-9_\-]+)\s*=")


def _split_dotted(text: str) -> tuple[str, ...]:
    return tuple(part.strip().strip("\"'") for part in text.split("."))


def _key_lines(text: str) -> dict[tuple[str | int, ...], int]:
    """Map each key path (``("log", 2, "eta")``, ``("rig", "trajectory")``) to its 1-based line.

    A light scan of table headers, ``key =`` lines and one-line inline tables; enough to point a
    person at the right line, not a TOML parser (``tomllib`` has already checked the syntax).
    """
    lines: dict[tuple[str | int, ...], int] = {}
    prefix: tuple[str | int, ...] = ()
    arrays: dict[tuple[str, ...], int] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        if m := _ARRAY_HEADER.match(raw):
            name = _split_dotted(m.group(1))
            index = arrays.get(name, -1) + 1
            arrays[name] = index
            prefix = (*name, index)
            lines.setdefault(prefix, number)
            lines.setdefault(name, number)
            continue
        if m := _TABLE_HEADER.match(raw):
            name = _split_dotted(m.group(1))
            prefix = name
            for array, index in arrays.items():  # [log.channels.robot] inside a [[log]]
                if name[:len(array)] == array and len(name) > len(array):
                    prefix = (*array, index, *name[len(array):])
            lines.setdefault(prefix, number)
            continue
        if m := _KEY_LINE.match(raw):
            key = (*prefix, *_split_dotted(m.group(1)))
            lines.setdefault(key, number)
            rest = raw[m.end():]
            if "{" in rest:
                for inner in _INLINE_KEY.finditer(rest):
                    lines.setdefault((*key, inner.group(1)), number)
    return lines


class _Problems:
    """Collects the problems of one manifest; raises them together."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.lines = _key_lines(text)
        self.items: list[tuple[int, str]] = []

    def line_of(self, key: tuple[str | int, ...]) -> int:
        while key:
            if key in self.lines:
                return self.lines[key]
            key = key[:-1]
        return 1

    def add(self, key: tuple[str | int, ...], message: str) -> None:
        self.items.append((self.line_of(key), message))

    def child(self) -> _Problems:
        """A collector with the same lines whose problems stay with one log."""
        other = _Problems.__new__(_Problems)
        other.path, other.lines, other.items = self.path, self.lines, []
        return other

    def texts(self) -> tuple[str, ...]:
        return tuple(f"{self.path}:{line}: {msg}" for line, msg in sorted(self.items))

    def raise_if_any(self) -> None:
        if not self.items:
            return
        body = "\n".join(f"  {self.path}:{line}: {msg}" for line, msg in sorted(self.items))
        count = len(self.items)
        raise ManifestError(
            f"{self.path}: {count} problem{'s' if count > 1 else ''} in the manifest "
            f"(docs/logs.md lists every key):\n{body}"
        )


def _name(key: tuple[str | int, ...]) -> str:
    """``("log", 2, "eta")`` → ``[[log]] #3 key 'eta'``; ``("rig", "kr")`` → ``[rig] key 'kr'``."""
    if len(key) >= 2 and key[0] == "log" and isinstance(key[1], int):
        where = f"[[log]] #{key[1] + 1}"
        rest = [str(k) for k in key[2:]]
    else:
        where = f"[{'.'.join(str(k) for k in key[:-1])}]" if len(key) > 1 else "top level"
        rest = [str(key[-1])]
    return f"{where} key {'.'.join(rest)!r}" if rest else where


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _type_name(value: Any) -> str:
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)


# ---------------------------------------------------------------------------- sections

def _check_unknown(p: _Problems, table: Mapping[str, Any], prefix: tuple[str | int, ...],
                   known: tuple[str, ...] | frozenset[str] | Mapping[str, Any]) -> None:
    for key in table:
        if key not in known:
            p.add((*prefix, key), f"{_name((*prefix, key))} is unknown; known keys here: "
                  f"{', '.join(sorted(known))} (remove it or fix its spelling)")


def _limits(path: Path, doc: Mapping[str, Any]) -> None:
    """Refuse nesting deeper than :data:`MAX_DEPTH` and strings or keys longer than
    :data:`MAX_STRING_CHARS` (walked without recursion, so any depth is safe to inspect)."""
    stack: list[tuple[Any, int]] = [(doc, 0)]
    while stack:
        value, depth = stack.pop()
        items: list[Any] = []
        if depth > MAX_DEPTH:
            raise ManifestError(f"{path}: tables or arrays nested deeper than the limit of "
                                f"{MAX_DEPTH} levels; a campaign manifest needs at most 4")
        if isinstance(value, str):
            if len(value) > MAX_STRING_CHARS:
                raise ManifestError(
                    f"{path}: a string of {len(value)} characters, over the limit of "
                    f"{MAX_STRING_CHARS}; shorten it")
        elif isinstance(value, Mapping):
            long_keys = [k for k in value if len(k) > MAX_STRING_CHARS]
            if long_keys:
                raise ManifestError(
                    f"{path}: a key of {len(long_keys[0])} characters, over the limit of "
                    f"{MAX_STRING_CHARS}; shorten it")
            items = list(value.values())
        elif isinstance(value, list):
            items = value
        stack.extend((item, depth + 1) for item in items)


def _allow_outside(p: _Problems, doc: Mapping[str, Any]) -> bool:
    table = doc.get("campaign")
    value = table.get("allow_outside", False) if isinstance(table, Mapping) else False
    if not isinstance(value, bool):
        p.add(("campaign", "allow_outside"), "[campaign] key 'allow_outside' must be true or "
              f"false, got {_type_name(value)}")
        return False
    return value


def _inside(root: Path, path: str) -> bool:
    """Whether ``root / path`` resolves (symlinks followed) inside ``root``."""
    return (root / path).resolve().is_relative_to(root)


def _campaign(p: _Problems, doc: Mapping[str, Any]) -> tuple[str, str]:
    table = doc.get("campaign")
    if not isinstance(table, Mapping):
        p.add(("campaign",), "table [campaign] is missing or not a table; add "
              "[campaign] with name = \"...\"")
        return "", ""
    _check_unknown(p, table, ("campaign",), {**_CAMPAIGN_KEYS, "allow_outside": False})
    out = []
    for key, required in _CAMPAIGN_KEYS.items():
        value = table.get(key)
        if value is None:
            if required:
                p.add(("campaign",), f"[campaign] key {key!r} is required and missing; "
                      f"add {key} = \"...\"")
            out.append("")
        elif not isinstance(value, str):
            p.add(("campaign", key), f"[campaign] key {key!r} must be a string, got "
                  f"{_type_name(value)} {value!r}; quote it")
            out.append("")
        else:
            out.append(value)
    if out[0] == "" and isinstance(table.get("name"), str):
        p.add(("campaign", "name"), "[campaign] key 'name' is empty; give the campaign a name")
    if len(out[0]) > MAX_NAME_CHARS:
        p.add(("campaign", "name"), f"[campaign] key 'name' has {len(out[0])} characters, over "
              f"the limit of {MAX_NAME_CHARS}; shorten it (the description holds the rest)")
    return out[0], out[1]


def _range_key(table: str, key: str) -> str:
    return f"{'trajectory' if table == 'trajectory' else 'motor'}.{key}"


def _check_range(p: _Problems, where: tuple[str | int, ...], name: str, value: float) -> bool:
    """Add a problem when ``value`` is outside the range of ``name``; whether it is inside."""
    if name not in RANGES or not _outside_range(name, float(value)):
        return True
    p.add(where, f"{_name(where)} = {value!r} is outside its allowed range, "
          f"{_range_text(name)} (docs/logs.md lists every key's range); fix the value")
    return False


VARIATION_KEYS = ("contact_stiffness_rel_std", "contact_offset_std_rad", "friction_rel_std")
"""The keys of ``[rig.variation]`` (:class:`StrikeVariation`'s fields)."""


def _variation(p: _Problems, doc: Mapping[str, Any]) -> StrikeVariation | None:
    rig = doc.get("rig", {})
    table = rig.get("variation") if isinstance(rig, Mapping) else None
    if table is None:
        return None
    if not isinstance(table, Mapping):
        p.add(("rig", "variation"), "[rig] key 'variation' must be a table ([rig.variation]), "
              f"got {_type_name(table)}")
        return None
    _check_unknown(p, table, ("rig", "variation"), VARIATION_KEYS)
    values: dict[str, float] = {}
    for key in VARIATION_KEYS:
        if key not in table:
            continue
        value = table[key]
        if not _is_number(value) or not (math.isfinite(float(value)) and float(value) >= 0):
            p.add(("rig", "variation", key), f"{_name(('rig', 'variation', key))} must be a "
                  f"finite number >= 0 (a standard deviation), got {value!r}")
            continue
        values[key] = float(value)
    if len(values) != len(table):
        return None
    return StrikeVariation(
        contact_stiffness_rel_std=values.get("contact_stiffness_rel_std", 0.0),
        friction_rel_std=values.get("friction_rel_std", 0.0),
        contact_offset_std_rad=values.get("contact_offset_std_rad", 0.0))


def _rig(p: _Problems, doc: Mapping[str, Any]) -> RigParams:
    table = doc.get("rig", {})
    if not isinstance(table, Mapping):
        p.add(("rig",), "[rig] must be a table")
        return RigParams()
    # [rig.variation] is the strikes' spread, not a parameter of the rig (_variation)
    table = {k: v for k, v in table.items() if k != "variation"}
    before = len(p.items)
    _check_unknown(p, table, ("rig",), MANIFEST_RIG_KEYS)
    for key, value in table.items():
        if key not in MANIFEST_RIG_KEYS:
            continue
        if key in _NESTED_RIG:
            if not isinstance(value, Mapping):
                p.add(("rig", key), f"{_name(('rig', key))} must be a table "
                      f"([rig.{key}]), got {_type_name(value)}")
                continue
            names = tuple(f.name for f in fields(_NESTED_RIG[key]))
            _check_unknown(p, value, ("rig", key), names)
            for sub, subvalue in value.items():
                if sub not in names:
                    continue
                where = ("rig", key, sub)
                if sub in _INT_KEYS:
                    if isinstance(subvalue, bool) or not isinstance(subvalue, int):
                        p.add(where, f"{_name(where)} must be an integer, got "
                              f"{_type_name(subvalue)} {subvalue!r}")
                elif not _is_number(subvalue):
                    p.add(where, f"{_name(where)} must be a number, got "
                          f"{_type_name(subvalue)} {subvalue!r}")
        elif not _is_number(value):
            p.add(("rig", key), f"{_name(('rig', key))} must be a number (SI unit in its "
                  f"name), got {_type_name(value)} {value!r}")
    if len(p.items) > before:
        return RigParams()
    try:
        rig = RigParams.from_manifest(table, strict=True)
    except ParameterError as err:
        first = err
    else:  # the physics' own rules hold: now the ranges of docs/logs.md
        for key, value in table.items():
            if key in _NESTED_RIG:
                for sub, subvalue in value.items():
                    _check_range(p, ("rig", key, sub), _range_key(key, sub), subvalue)
            else:
                _check_range(p, ("rig", key), key, value)
        return rig if len(p.items) == before else RigParams()
    # RigParams stops at its first bad value: try each value alone to name every one, on a
    # base where the rules across keys (c0 <= cmax; a loop delay or average needs a period, a
    # Stribeck hump its velocity: docs/actuator.md) cannot fire
    lenient = RigParams(c0_nms_per_rad=0.0, cmax_nms_per_rad=1e300, controller_period_s=1.0,
                        robot_stribeck_velocity_rad_s=1.0,
                        environment_stribeck_velocity_rad_s=1.0)
    for key, value in table.items():
        items = value.items() if key in _NESTED_RIG else [("", value)]
        for sub, subvalue in items:
            at: tuple[str, ...] = ("rig", key, sub) if sub else ("rig", key)
            try:
                # a bristle damping alone is checked beside a stiffness (it needs one)
                base = lenient if not key.endswith("_bristle_damping_nms_per_rad") else (
                    lenient.with_overrides(**{key.replace("damping_nms", "stiffness_nm"): 1.0}))
                RigParams.from_manifest({key: {sub: subvalue}} if sub else {key: value},
                                        base=base, strict=True)
            except ParameterError as err:
                p.add(at, f"{err}; fix the value in [rig]")
    if len(p.items) == before:  # only the rule across keys failed
        text = str(first)
        found = re.findall(r"\b([a-z][a-z0-9_]*_(?:m|rad|hz|n|kg|kgm2|qc|turn|ratio|a|"
                           r"per_rad|per_m))\b", text)
        at_key: tuple[str | int, ...] = ("rig",)
        for name in found:
            for nested in _NESTED_RIG:
                if name in table.get(nested, {}):
                    at_key = ("rig", nested, name)
            if name in table:
                at_key = ("rig", name)
        p.add(at_key, f"{text}; fix the value in [rig]")
    return RigParams()


def _topics(p: _Problems, doc: Mapping[str, Any]) -> Topics:
    table = doc.get("topics", {})
    if not isinstance(table, Mapping):
        p.add(("topics",), "[topics] must be a table")
        return Topics()
    _check_unknown(p, table, ("topics",), _TOPIC_KEYS)
    values: dict[str, str] = {}
    for key in _TOPIC_KEYS:
        if key not in table:
            continue
        value = table[key]
        if not isinstance(value, str) or not value:
            p.add(("topics", key), f"{_name(('topics', key))} must be a topic name string, got "
                  f"{_type_name(value)} {value!r}")
        else:
            values[key] = value
    return Topics(**values)


def _channel(p: _Problems, table: Any, key: tuple[str | int, ...], signal: str,
             origin: str) -> Channel | None:
    """One ``[channels.<signal>]`` table checked against docs/logs.md Form 4."""
    if not isinstance(table, Mapping):
        p.add(key, f"{origin} must be a table of channel keys, got {_type_name(table)}")
        return None
    kind = "load_cell" if signal == "load_cell" else "joint"
    known = _CHANNEL_KEYS[kind]
    before = len(p.items)
    _check_unknown(p, table, key, known)
    numbers = _FORCE_NUMBERS if kind == "load_cell" else _JOINT_NUMBERS
    settings: dict[str, Any] = {}
    for name, value in table.items():
        if name not in known:
            continue
        where = (*key, name)
        if name in numbers:
            if not _is_number(value) or not math.isfinite(value):
                p.add(where, f"{origin} key {name!r} must be a finite number, got "
                      f"{_type_name(value)} {value!r}")
                continue
            if (name.endswith("_scale") or name == "scale") and value == 0:
                p.add(where, f"{origin} key {name!r} = 0 would erase the signal; use 1.0 "
                      "(or -1.0 to flip its sign)")
                continue
            if name == "rated_torque_nm" and value <= 0:
                p.add(where, f"{origin} key 'rated_torque_nm' must be > 0 (the motor's rated "
                      "torque at the motor shaft, N*m)")
                continue
            if _outside_range(name, float(value)):
                p.add(where, f"{origin} key {name!r} = {value!r} is outside its allowed range, "
                      f"{_range_text(name)} (docs/logs.md); fix the value")
                continue
            settings[name] = float(value)
            continue
        if not isinstance(value, str) or not value:
            p.add(where, f"{origin} key {name!r} must be a non-empty string, got "
                  f"{_type_name(value)} {value!r}")
            continue
        choices = _CHOICES.get(name)
        if choices is not None and value not in choices:
            p.add(where, f"{origin} key {name!r} = {value!r} is not in the vocabulary of "
                  f"docs/logs.md: one of {', '.join(choices)}")
            continue
        if name == "delimiter" and len(value) != 1:
            p.add(where, f"{origin} key 'delimiter' = {value!r} must be one character "
                  "(e.g. \",\", \";\", \"\\t\")")
            continue
        settings[name] = value
    if len(p.items) > before:
        return None
    is_file = "file" in settings
    for name in sorted(settings):
        if not is_file and name in _FILE_ONLY:
            p.add((*key, name), f"{origin} key {name!r} applies to a file channel only: add "
                  "file = \"...\" (the TDMS or CSV file) or remove it")
        elif is_file and name in _BAG_ONLY:
            p.add((*key, name), f"{origin} key {name!r} applies to a bag topic only; a file "
                  "channel names its columns (column, position_column, ...) or TDMS channel")
    if is_file:
        tdms = str(settings["file"]).lower().endswith(".tdms")
        needed: tuple[str, ...] = ("channel",) if kind == "load_cell" and tdms else (
            ("column",) if kind == "load_cell" else ("position_column",))
        if not tdms:
            needed = (*needed, "time_column")
        for name in needed:
            if name not in settings:
                p.add(key, f"{origin} key {name!r} is required for the file "
                      f"{settings['file']!r}; add {name} = \"...\" (rigtwin inspect FILE lists "
                      "what it holds)")
        if tdms and "delimiter" in settings:
            p.add((*key, "delimiter"), f"{origin} key 'delimiter' applies to CSV files, not "
                  "TDMS; remove it")
        if kind == "joint" and settings.get("clock") == "own":
            p.add((*key, "clock"), f"{origin} key 'clock' = \"own\": an encoder's clock cannot "
                  "be estimated from the signals; record the encoders on one clock and write "
                  "clock = \"shared\" (or leave it out)")
    if settings.get("unit") == "V" and "scale" not in settings:
        p.add((*key, "unit"), f"{origin} key 'unit' = \"V\" needs scale (newtons per volt, "
              "from the cell's calibration sheet)")
    if settings.get("effort_unit") == "permille" and "rated_torque_nm" not in settings:
        p.add((*key, "effort_unit"), f"{origin} key 'effort_unit' = \"permille\" needs "
              "rated_torque_nm (the motor's rated torque at the motor shaft, N*m)")
    if len(p.items) > before:
        return None
    return Channel(signal=signal, settings=settings, origin=origin)


def _channels(p: _Problems, doc: Mapping[str, Any], topics: Topics) -> dict[str, Channel]:
    out: dict[str, Channel] = {}
    given = doc.get("topics", {})
    for name in SIGNALS:
        if isinstance(given, Mapping) and name in given:
            out[name] = Channel(signal=name, settings={"topic": getattr(topics, name)},
                                origin=f"[topics] {name}")
    table = doc.get("channels", {})
    if not isinstance(table, Mapping):
        p.add(("channels",), "[channels] must hold the tables [channels.robot], "
              "[channels.environment], [channels.load_cell]")
        return out
    _check_unknown(p, table, ("channels",), SIGNALS)
    for name in SIGNALS:
        if name not in table:
            continue
        if name in out:
            p.add(("channels", name), f"[channels.{name}] and [topics] {name} both name the "
                  f"{name} signal; keep one (move the topic into [channels.{name}] topic)")
            continue
        channel = _channel(p, table[name], ("channels", name), name, f"[channels.{name}]")
        if channel is not None:
            out[name] = channel
    return out


def _types(p: _Problems, doc: Mapping[str, Any], root: Path,
           allow_outside: bool = False) -> tuple[Path, ...]:
    table = doc.get("types", {})
    if not isinstance(table, Mapping):
        p.add(("types",), "[types] must be a table: definitions = [\"path/to/Type.msg\", ...]")
        return ()
    _check_unknown(p, table, ("types",), ("definitions",))
    values = table.get("definitions", [])
    if not isinstance(values, list) or not all(isinstance(v, str) and v for v in values):
        p.add(("types", "definitions"), "[types] key 'definitions' must be an array of paths "
              "to .msg files (relative to the manifest's folder)")
        return ()
    out = []
    for value in values:
        path = root / value
        if not value.endswith(".msg") or "/msg/" not in f"/{Path(value).as_posix()}":
            p.add(("types", "definitions"), f"[types] definitions: {value!r} must be a .msg "
                  "file inside a <package>/msg/ folder (its path gives the type's name, e.g. "
                  "msgs/maxon_epos_msgs/msg/MotorState.msg)")
        elif not allow_outside and not _inside(root, value):
            p.add(("types", "definitions"), f"[types] definitions: {value!r} resolves outside "
                  f"the manifest's folder {root} (symlinks followed); copy the .msg file into "
                  "that folder, or set [campaign] allow_outside = true")
        elif not path.is_file():
            p.add(("types", "definitions"), f"[types] definitions: {path} does not exist "
                  "(paths are relative to the manifest's folder)")
        else:
            out.append(path)
    return tuple(out)


def _thresholds(p: _Problems, doc: Mapping[str, Any]) -> SegmentThresholds:
    table = doc.get("segmentation", {})
    if not isinstance(table, Mapping):
        p.add(("segmentation",), "[segmentation] must be a table")
        return SegmentThresholds()
    _check_unknown(p, table, ("segmentation",), _SEGMENTATION_KEYS)
    values: dict[str, float] = {}
    for key in _SEGMENTATION_KEYS:
        if key not in table:
            continue
        value = table[key]
        where = ("segmentation", key)
        if not _is_number(value) or not math.isfinite(value) or value <= 0:
            p.add(where, f"{_name(where)} must be a positive number, got {value!r}")
        elif _check_range(p, where, key, value):
            values[key] = float(value)
    if values.get("release_force_n", 0.5) > values.get("onset_force_n", 1.0):
        p.add(("segmentation", "release_force_n"), "[segmentation] release_force_n must not "
              "exceed onset_force_n (docs/metrics.md: F_off <= F_on)")
    try:
        return SegmentThresholds(**values)
    except ThresholdError as err:
        p.add(("segmentation",), f"[segmentation]: {err}")
        return SegmentThresholds()


def _logs(p: _Problems, doc: Mapping[str, Any], root: Path,
          require_paths: bool, allow_outside: bool = False) -> tuple[LogEntry, ...]:
    raw = doc.get("log")
    if raw is None:
        p.add((), "no [[log]] entries; add one [[log]] table per recording (path, profile, eta)")
        return ()
    if not isinstance(raw, list):
        p.add(("log",), "'log' must be an array of tables: write [[log]], not [log]")
        return ()
    entries: list[LogEntry] = []
    seen: dict[str, int] = {}
    for i, table in enumerate(raw):
        key = ("log", i)
        line = p.line_of(key)
        if not isinstance(table, Mapping):
            p.add(key, f"[[log]] #{i + 1} must be a table")
            continue
        _check_unknown(p, table, key, _LOG_KEYS)
        ok = True
        own: dict[str, Channel] = {}
        # a bad [log.channels.*] refuses that log alone (at ingest), not the campaign
        mine = p.child()
        sub = table.get("channels", {})
        if not isinstance(sub, Mapping):
            mine.add((*key, "channels"), f"[[log]] #{i + 1} key 'channels' must hold tables "
                     "[log.channels.robot], [log.channels.environment], "
                     "[log.channels.load_cell]")
        else:
            _check_unknown(mine, sub, (*key, "channels"), SIGNALS)
            for name in SIGNALS:
                if name in sub:
                    channel = _channel(mine, sub[name], (*key, "channels", name), name,
                                       f"[[log]] #{i + 1} [log.channels.{name}]")
                    if channel is not None:
                        own[name] = channel
        for name in ("path", "profile", "eta"):
            if name not in table:
                p.add(key, f"{_name((*key, name))} is required and missing")
                ok = False
        for name, kind in _LOG_KEYS.items():
            if name not in table or kind is dict:
                continue
            value = table[name]
            good = isinstance(value, str) if kind is str else _is_number(value)
            if not good:
                want = "a string" if kind is str else "a number"
                p.add((*key, name), f"{_name((*key, name))} must be {want}, got "
                      f"{_type_name(value)} {value!r}")
                ok = False
        if not ok:
            continue
        path, profile, eta = table["path"], table["profile"], float(table["eta"])
        damping = table.get("damping_nms_per_rad")
        if profile not in PROFILE_KINDS:
            p.add((*key, "profile"), f"{_name((*key, 'profile'))} = {profile!r} is not one of "
                  "hyperbolic, peak_constant, medium_constant")
            ok = False
        if not (math.isfinite(eta) and eta >= 0):
            p.add((*key, "eta"), f"{_name((*key, 'eta'))} = {eta!r} must be finite and >= 0")
            ok = False
        elif not _check_range(p, (*key, "eta"), "eta", eta):
            ok = False
        if profile == "hyperbolic" and damping is not None:
            p.add((*key, "damping_nms_per_rad"), f"{_name((*key, 'damping_nms_per_rad'))} is "
                  "not allowed for the hyperbolic profile (its damping follows eq. 1); remove it")
            ok = False
        if profile in ("peak_constant", "medium_constant"):
            if damping is None:
                p.add(key, f"{_name((*key, 'damping_nms_per_rad'))} is required for profile "
                      f"{profile!r}; add the constant's value (Table I: cp or cm at this eta)")
                ok = False
            elif not (math.isfinite(damping) and damping >= 0):
                p.add((*key, "damping_nms_per_rad"), f"{_name((*key, 'damping_nms_per_rad'))}"
                      f" = {damping!r} must be finite and >= 0")
                ok = False
            elif not _check_range(p, (*key, "damping_nms_per_rad"), "damping_nms_per_rad",
                                  damping):
                ok = False
        pin = table.get("sha256")
        if pin is not None and not _SHA256.fullmatch(pin):
            p.add((*key, "sha256"), f"{_name((*key, 'sha256'))} must be 64 hexadecimal digits "
                  "(what sha256sum prints for the file; docs/logs.md says what a folder's is)")
            ok = False
        if not path:
            p.add((*key, "path"), f"{_name((*key, 'path'))} is empty")
            ok = False
        elif path in seen:
            p.add((*key, "path"), f"{_name((*key, 'path'))} = {path!r} repeats the log of line "
                  f"{seen[path]}; list each recording once")
            ok = False
        elif not allow_outside and not _inside(root, path):
            p.add((*key, "path"), f"{_name((*key, 'path'))} = {path!r} resolves outside the "
                  f"manifest's folder {root} (symlinks followed); move or copy the log into "
                  "that folder, or set [campaign] allow_outside = true")
            ok = False
        elif require_paths and not (root / path).exists():
            p.add((*key, "path"), f"{_name((*key, 'path'))}: {root / path} does not exist "
                  "(paths are relative to the manifest's folder)")
            ok = False
        seen.setdefault(path, line)
        if ok:
            entries.append(LogEntry(path=path, profile=profile, eta=eta, line=line,
                                    damping_nms_per_rad=None if damping is None
                                    else float(damping), channels=own,
                                    problems=mine.texts(),
                                    sha256=None if pin is None else pin.lower()))
    return tuple(entries)


def _read_text(path: Path) -> str:
    """The manifest's text: a regular file (a device or a FIFO is refused, and opened without
    blocking, so nothing waits or fills memory) of at most :data:`MAX_MANIFEST_BYTES`, UTF-8
    with or without a byte-order mark."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as err:
        raise ManifestError(f"{path}: cannot read the manifest ({err.strerror}); give the "
                            "path of a campaign.toml") from err
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = ("a folder" if stat.S_ISDIR(mode) else "a FIFO (named pipe)"
                if stat.S_ISFIFO(mode) else "a device" if stat.S_ISCHR(mode)
                or stat.S_ISBLK(mode) else "a socket" if stat.S_ISSOCK(mode)
                else "not a regular file")
        raise ManifestError(f"{path}: {kind}, not a manifest file; give the path of a "
                            "campaign.toml (a regular file)")
    with os.fdopen(fd, "rb") as handle:
        try:
            data = handle.read(MAX_MANIFEST_BYTES + 1)
        except OSError as err:
            raise ManifestError(f"{path}: cannot read the manifest ({err.strerror}); give the "
                                "path of a campaign.toml") from err
    if len(data) > MAX_MANIFEST_BYTES:
        raise ManifestError(f"{path}: {path.stat().st_size} bytes, over the limit of "
                            f"{MAX_MANIFEST_BYTES} for a manifest; is this the campaign.toml?")
    try:
        # a byte-order mark (some Windows editors write one) is not part of the text; line
        # ends read as text files read them (universal newlines)
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise ManifestError(f"{path}: not UTF-8 text (byte {err.start} cannot be decoded); "
                            "save the manifest as UTF-8") from err
    return text.replace("\r\n", "\n").replace("\r", "\n")


def load_manifest(path: str | Path, *, require_paths: bool = True) -> Manifest:
    """Read and validate ``campaign.toml`` (docs/logs.md); raise :class:`ManifestError` listing
    every problem with its line.

    ``require_paths=False`` skips the check that each log's path exists (``rigtwin ingest``
    refuses such a log on its own instead, so the others still land).
    """
    path = Path(path)
    text = _read_text(path)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ManifestError(f"{path}: not valid TOML: {err}; fix the syntax there") from err
    except RecursionError as err:  # the parser recurses per level of nesting
        raise ManifestError(f"{path}: tables or arrays nested deeper than the limit of "
                            f"{MAX_DEPTH} levels; a campaign manifest needs at most 4") from err
    _limits(path, doc)
    p = _Problems(path, text)
    _check_unknown(p, doc, (), _TOP_KEYS)
    name, description = _campaign(p, doc)
    rig = _rig(p, doc)
    variation = _variation(p, doc)
    topics = _topics(p, doc)
    channels = _channels(p, doc, topics)
    thresholds = _thresholds(p, doc)
    root = path.resolve().parent
    allow_outside = _allow_outside(p, doc)
    types = _types(p, doc, root, allow_outside)
    logs = _logs(p, doc, root, require_paths, allow_outside)
    p.raise_if_any()
    return Manifest(path=path, root=root, name=name, description=description, rig=rig,
                    topics=topics, thresholds=thresholds, logs=logs, channels=channels,
                    types=types, allow_outside=allow_outside, variation=variation)
