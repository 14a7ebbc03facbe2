"""What a bag, TDMS or CSV file holds, and a proposed ``[channels]`` block (``rigtwin inspect``).

For a bag (rosbag2 folder, split or not, bare ``.mcap``, ROS 1 ``.bag``): every topic with its
type, message count, rate (from the receive times), joint names, the numbers it holds by dotted
path and their first values. For a TDMS file: groups, channels, their lengths and properties. For
a CSV: its columns and first values.

The proposal (docs/channels.md) guesses what a message definition does not say, and marks every
guess: which joint is the plate (the one that moves through most of the recording: it follows
its sinusoid) and which the robot (the other joint that moves: it rests between strikes), the
load cell's axis (the number with the widest range on a non-joint topic) and its sign (mostly
negative excursions: the cell reads tension positive, so ``scale = -1``), and ``tare = "auto"``
where the quiet level is off zero. Units cannot be read from a message: they are proposed from
the message type (JointState: radians; integer counters: quadrature counts, rpm, mA) and marked.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from nptdms import TdmsFile
from rosbags.highlevel import AnyReader

from rigtwin.pipeline.errors import LogFormatError
from rigtwin.pipeline.ingest.bags import _targets, typestore_for
from rigtwin.pipeline.ingest.decode import decode_fields, numeric_fields

__all__ = ["Candidate", "Inspection", "inspect_path"]

FloatArray = npt.NDArray[np.float64]
_JOINT_TYPES = ("sensor_msgs/msg/JointState",)


@dataclass(frozen=True, kw_only=True, eq=False)
class Candidate:
    """A joint (topic, joint name or ``None``) or a load-cell number (topic, field) found."""

    topic: str
    msgtype: str
    joint: str | None
    fields: dict[str, str]
    values: FloatArray
    integer: bool = False


@dataclass(kw_only=True)
class Inspection:
    """The report's lines and the proposed channel tables (signal → key → (value, guess))."""

    lines: list[str] = field(default_factory=list)
    proposal: dict[str, dict[str, tuple[Any, str]]] = field(default_factory=dict)
    comments: list[str] = field(default_factory=list)
    """Proposals that cannot be tables (a CSV's columns: which signal it is is the lab's call)."""

    def toml(self) -> str:
        """The proposed ``[channels.*]`` tables as TOML, each guess in a comment."""
        out = ["# rigtwin inspect: proposed channel mapping (docs/channels.md); check every "
               "line marked guessed"]
        for signal in ("robot", "environment", "load_cell"):
            keys = self.proposal.get(signal)
            if not keys:
                out.append(f"# [channels.{signal}]: nothing found to propose")
                continue
            out.append(f"[channels.{signal}]")
            for key, (value, note) in keys.items():
                text = f'"{value}"' if isinstance(value, str) else repr(value)
                out.append(f"{key} = {text}" + (f"  # {note}" if note else ""))
            out.append("")
        out += self.comments
        return "\n".join(out).rstrip("\n") + "\n"


def inspect_path(path: Path, *, definitions: tuple[Path, ...] = ()) -> Inspection:
    """Inspect ``path`` (module docstring); raise :class:`LogFormatError` if it is no form."""
    path = Path(path)
    if not path.exists():
        raise LogFormatError(f"{path}: no such file or folder")
    if path.suffix.lower() == ".tdms":
        return _inspect_tdms(path)
    if path.suffix.lower() in (".csv", ".txt"):
        return _inspect_csv(path)
    if path.suffix in (".mcap", ".bag") or path.is_dir():
        return _inspect_bag(path, definitions)
    raise LogFormatError(f"{path}: not a bag, TDMS or CSV file; give a rosbag2 folder, a .mcap "
                         "or .bag, a .tdms or a .csv")


def _rate(receive: npt.NDArray[np.int64]) -> float:
    d = np.diff(receive)
    return float(1e9 / np.median(d)) if len(d) and np.median(d) > 0 else float("nan")


def _inspect_bag(path: Path, definitions: tuple[Path, ...]) -> Inspection:
    ros1 = path.suffix == ".bag"
    report = Inspection()
    try:
        reader = AnyReader(_targets(path), default_typestore=typestore_for(ros1, definitions))
        reader.open()
    except Exception as err:
        raise LogFormatError(f"{path}: cannot open it as a bag ({type(err).__name__}: {err})"
                             ) from err
    joints: list[Candidate] = []
    numbers: list[Candidate] = []
    try:
        for conn in sorted(reader.connections, key=lambda c: c.topic):
            items = [(t, raw) for _, t, raw in reader.messages(connections=[conn])]
            if not items:
                continue
            receive = np.array([t for t, _ in items], dtype=np.int64)
            raws = [raw for _, raw in items]
            fielddefs = reader.typestore.fielddefs
            numeric = numeric_fields(conn.msgtype, fielddefs)

            def deserialize(raw: bytes, msgtype: str = conn.msgtype) -> Any:
                return reader.deserialize(raw, msgtype)

            first = deserialize(raws[0])
            report.lines.append(f"topic {conn.topic}  [{conn.msgtype}]  {len(raws)} messages, "
                                f"{_rate(receive):.1f} Hz")
            stamp = getattr(getattr(first, "header", None), "stamp", None)
            if stamp is not None and int(stamp.sec) == 0 and int(stamp.nanosec) == 0:
                report.lines.append("  header.stamp is not set: ingest uses the receive time")
            names = [str(n) for n in getattr(first, "name", [])] if "name" in dict(
                fielddefs[conn.msgtype][1]) else []
            if names:
                report.lines.append(f"  joints: {', '.join(names)}")
            shown = {k: v for k, v in numeric.items() if not k.startswith("header.")}
            for key, kind in shown.items():
                report.lines.append(f"  {key} ({kind}) first: {_first(first, key)}")
            roles = [r for r in ("position", "velocity", "effort") if r in numeric]
            if "position" in roles:
                choices: list[str | None] = [*names] if names else [None]
                for joint in choices:
                    got = decode_fields(raws, msgtype=conn.msgtype, fielddefs=fielddefs,
                                        ros1=ros1, paths=roles, deserialize=deserialize,
                                        joint=joint)
                    joints.append(Candidate(topic=conn.topic, msgtype=conn.msgtype, joint=joint,
                                            fields={r: r for r in roles},
                                            values=got.values["position"],
                                            integer=not numeric["position"].startswith("float")))
            elif shown:
                scalars = [k for k, v in shown.items() if not v.endswith("]")][:12]
                got = decode_fields(raws, msgtype=conn.msgtype, fielddefs=fielddefs, ros1=ros1,
                                    paths=scalars, deserialize=deserialize)
                numbers += [Candidate(topic=conn.topic, msgtype=conn.msgtype, joint=None,
                                      fields={"field": k}, values=got.values[k])
                            for k in scalars]
    finally:
        reader.close()
    _propose_joints(report, joints)
    _propose_cell(report, numbers)
    return report


def _first(msg: Any, key: str) -> str:
    obj = msg
    for part in key.split("."):
        obj = getattr(obj, part, None)
    if obj is None:
        return "-"
    if hasattr(obj, "__len__"):
        return "[" + ", ".join(f"{float(v):.6g}" for v in list(obj)[:8]) + "]"
    return f"{float(obj):.6g}"


def _spread(values: FloatArray) -> tuple[float, float]:
    """Range of ``values`` and the fraction of samples away from their resting level."""
    v = values[np.isfinite(values)]
    if len(v) < 2:
        return 0.0, 0.0
    span = float(v.max() - v.min())
    if span == 0:
        return 0.0, 0.0
    away = np.abs(v - np.median(v)) > 0.1 * span
    return span, float(away.mean())


def _propose_joints(report: Inspection, joints: list[Candidate]) -> None:
    moving = [(c, *_spread(c.values)) for c in joints]
    moving = [m for m in moving if m[1] > 0]
    if not moving:
        report.lines.append("no joint moves: nothing to propose for robot and environment")
        return
    env = max(moving, key=lambda m: m[2])
    rest = [m for m in moving if m[0] is not env[0]]
    robot = min(rest, key=lambda m: m[2]) if rest else None
    for signal, chosen, why in (
            ("environment", env, "moves through most of the recording (the plate's sinusoid)"),
            ("robot", robot, "moves only around the strikes (rests at its set-point)")):
        if chosen is None:
            continue
        c = chosen[0]
        keys: dict[str, tuple[Any, str]] = {"topic": (c.topic, "")}
        if c.joint is not None:
            keys["joint"] = (c.joint, f"guessed: {why}")
        elif signal == "environment" or len(joints) > 1:
            keys["topic"] = (c.topic, f"guessed: {why}")
        counter = _counter_scale(c.values)
        if c.msgtype in _JOINT_TYPES and not c.integer and counter is None:
            keys["position_unit"] = ("rad", "guessed: JointState in SI units (ros2_control); "
                                            "ros2_canopen's default is qc with scale 1000")
        elif counter == 1000.0:
            keys["position_unit"] = ("qc", "guessed: multiples of 1/1000, ros2_canopen's "
                                           "increments/1000")
            keys["position_scale"] = (1000.0, "guessed: ros2_canopen's default scale")
            keys["velocity_unit"] = ("rpm", "guessed: the EPOS's velocity unit, /1000")
            keys["velocity_scale"] = (1000.0, "guessed: ros2_canopen's default scale")
        else:
            keys["position_unit"] = ("qc", "guessed: an integer counter")
            keys["velocity_unit"] = ("rpm", "guessed: the EPOS's velocity unit")
            keys["effort_unit"] = ("mA", "guessed: the EPOS's current unit")
            if "effort" not in c.fields and c.msgtype not in _JOINT_TYPES:
                keys["effort_field"] = ("current", "guessed: the motor current field")
        report.proposal[signal] = keys


def _counter_scale(values: FloatArray) -> float | None:
    """1.0 for whole counts, 1000.0 for counts/1000 (ros2_canopen), ``None`` for neither."""
    v = values[np.isfinite(values)]
    if len(np.unique(v)) < 50:  # too few values to tell a counter from a quantised angle
        return None
    for scale in (1.0, 1000.0):
        if np.all(np.abs(v * scale - np.round(v * scale)) < 1e-6 * scale):
            return scale
    return None


def _propose_cell(report: Inspection, numbers: list[Candidate]) -> None:
    spans = [(c, *_spread(c.values)) for c in numbers]
    spans = [s for s in spans if s[1] > 0]
    if not spans:
        report.lines.append("no number outside the joints varies: nothing to propose for the "
                            "load cell")
        return
    c, span, _ = max(spans, key=lambda s: s[1])
    keys: dict[str, tuple[Any, str]] = {"topic": (c.topic, ""),
                                        "field": (c.fields["field"], "guessed: the number with "
                                                  "the widest range")}
    keys.update(_cell_sign_and_tare(c.values, span))
    report.proposal["load_cell"] = keys


def _cell_sign_and_tare(values: FloatArray, span: float) -> dict[str, tuple[Any, str]]:
    v = values[np.isfinite(values)]
    level = float(np.median(v))
    keys: dict[str, tuple[Any, str]] = {}
    if level - float(v.min()) > float(v.max()) - level:
        keys["scale"] = (-1.0, "guessed: its strikes read negative (tension positive)")
    if abs(level) > 0.02 * span:
        keys["tare"] = ("auto", f"guessed: the quiet level is {level:+.4g}, not zero")
    return keys


def _inspect_tdms(path: Path) -> Inspection:
    report = Inspection()
    with TdmsFile.open(path) as tdms:
        best: tuple[float, str, str, str] | None = None
        for group in tdms.groups():
            report.lines.append(f"group {group.name!r}  properties {dict(group.properties)}")
            for ch in group.channels():
                data = np.asarray(ch[:], dtype=np.float64)
                props = {k: str(v) for k, v in ch.properties.items()}
                report.lines.append(f"  channel {ch.name!r}: {len(data)} samples, first "
                                    f"{data[:3].tolist()}, properties {props}")
                span = float(np.ptp(data)) if len(data) else 0.0
                if "wf_increment" in ch.properties and (best is None or span > best[0]):
                    best = (span, group.name, ch.name, props.get("unit_string", ""))
    if best is not None:
        keys: dict[str, tuple[Any, str]] = {
            "file": (path.name, ""), "group": (best[1], ""),
            "channel": (best[2], "guessed: the waveform with the widest range")}
        if best[3] == "V":
            keys["unit"] = ("V", "its unit_string")
            keys["scale"] = (1.0, "REQUIRED: newtons per volt, from the cell's calibration")
        report.proposal["load_cell"] = keys
    return report


def _inspect_csv(path: Path) -> Inspection:
    report = Inspection()
    lines = [line for line in path.read_text(encoding="utf-8", errors="replace").splitlines()
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise LogFormatError(f"{path}: empty CSV")
    delimiter = max(",;\t", key=lines[0].count)
    header = [h.strip() for h in lines[0].split(delimiter)]
    first = lines[1].split(delimiter) if len(lines) > 1 else []
    report.lines.append(f"CSV {path.name}: delimiter {delimiter!r}, {len(lines) - 1} rows")
    for k, name in enumerate(header):
        value = first[k].strip() if k < len(first) else "-"
        report.lines.append(f"  column {name!r} first: {value}")
    report.comments = _csv_template(path.name, header, delimiter)
    return report


_CSV_ROLES = (("time_column", ("time", "t_", "stamp")), ("position_column", ("pos",)),
              ("velocity_column", ("vel", "speed", "rpm")),
              ("effort_column", ("current", "curr", "torque", "effort")),
              ("column", ("force", "load", "cell", "volt")))


def _csv_template(name: str, header: list[str], delimiter: str) -> list[str]:
    """Commented keys of a file channel for this CSV (which signal it is, rigtwin cannot tell)."""
    found: dict[str, str] = {}
    for key, words in _CSV_ROLES:
        for column in header:
            if any(w in column.lower() for w in words) and column not in found.values():
                found[key] = column
                break
    if "time_column" not in found:
        return []
    lines = [f"# {name}: as [channels.robot], [channels.environment] or (with column) "
             "[channels.load_cell], guessed from its column names:",
             f'# file = "{name}"', f'# delimiter = "{delimiter}"']
    time_name = found["time_column"].lower()
    unit = "ms" if "ms" in time_name else "us" if "us" in time_name else "s"
    lines += [f'# {key} = "{column}"' for key, column in found.items()]
    lines.append(f'# time_unit = "{unit}"')
    return lines
