"""What a bag, TDMS or CSV file (or a folder of them) holds, and a proposed ``[channels]`` block
(``rigtwin inspect``; docs/channels.md, "From a bag to a manifest").

For a bag (rosbag2 folder, split or not, bare ``.mcap``, ROS 1 ``.bag``), opened as ingest
opens it (``bags.open_bag``: a sqlite3 journal replayed, an MCAP cut off before its footer read
to its last intact record): every topic with its type, message count, rate (from the receive
times), joint names, the numbers it holds by dotted path and their first values; the topics
with no message and those whose definition cannot be used, with the reason. The bag is read in
one pass, a few thousand messages of a topic at a time, so memory does not grow with a camera
topic beside the rig's. For a TDMS file: groups, channels, their lengths and properties. For a
CSV: its columns and first values. A folder that is not a bag is read file by file.

The proposal guesses what a message definition does not say, and marks every guess: which joint
is the plate (the one that moves through most of the recording: it follows its sinusoid) and
which the robot (the other joint that moves: it rests between strikes); the load cell among the
force-like numbers (a wrench's ``force.*``, a ``Float64`` ``data``, a field named for a force;
never a stamp) with the widest range, its sign (mostly negative excursions: the cell reads
tension positive, so ``scale = -1``), and ``tare = "auto"`` where the quiet level is off zero;
units from the values (fractional: radians; whole numbers: a counter) and, for a CSV, from the
column names. What it cannot decide it says. A bag's proposal is then ingested on the bag
itself, and printed under a warning if that is refused or reads implausible numbers.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from nptdms import TdmsFile

from rigtwin.pipeline.errors import LogFormatError
from rigtwin.pipeline.ingest.bags import (
    Rosbag2Reader,
    _plain,
    _remedy,
    _replayed,
    _storage_form,
    open_bag,
    typestore_for,
)
from rigtwin.pipeline.ingest.bagsource import BagSource, BagSourceError, Topic
from rigtwin.pipeline.ingest.decode import decode_fields, numeric_fields
from rigtwin.pipeline.storage.atomic import scratch_dir, scratch_prefix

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
    warnings: list[str] = field(default_factory=list)
    """What makes the proposal doubtful (it was ingested and refused, or read implausibly)."""

    def toml(self) -> str:
        """The proposed ``[channels.*]`` tables as TOML, each guess in a comment."""
        out = ["# rigtwin inspect: proposed channel mapping (docs/channels.md); check every "
               "line marked guessed"]
        out += [f"# WARNING: {' '.join(w.split())}" for w in self.warnings]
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


def inspect_path(path: Path, *, definitions: tuple[Path, ...] = (),
                 check: bool = True) -> Inspection:
    """Inspect ``path`` (module docstring); raise :class:`LogFormatError` if it is no form.

    ``check``: ingest the proposal on the log before it is offered, and warn where it is refused
    or reads implausible numbers."""
    path = Path(path)
    if not path.exists():
        raise LogFormatError(f"{path}: no such file or folder")
    if path.suffix.lower() == ".tdms":
        return _inspect_tdms(path)
    if path.suffix.lower() in (".csv", ".txt"):
        return _inspect_csv(path)
    if path.is_dir() and not Rosbag2Reader().detect(path):
        return _inspect_folder(path)
    if path.suffix in (".mcap", ".bag") or path.is_dir():
        report = _inspect_bag(path, definitions)
        if check:
            _check_proposal(report, path, definitions)
        return report
    raise LogFormatError(f"{path}: not a bag, TDMS or CSV file; give a rosbag2 folder, a .mcap "
                         "or .bag, a .tdms or a .csv")


def _inspect_folder(path: Path) -> Inspection:
    """A folder of files (a CSV trio, an EPOS CSV beside a DAQ's TDMS): each file in turn."""
    report = Inspection()
    found = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in
                   (".csv", ".txt", ".tdms"))
    if not found:
        raise LogFormatError(f"{path}: a folder with no bag storage (.db3, .mcap, "
                             "metadata.yaml), CSV or TDMS file")
    report.lines.append(f"folder {path.name}: {len(found)} files, read one by one")
    for item in found:
        try:
            part = _inspect_tdms(item) if item.suffix.lower() == ".tdms" else _inspect_csv(item)
        except LogFormatError as err:
            report.lines.append(f"  {err}")
            continue
        report.lines += part.lines
        report.comments += part.comments
        for signal, keys in part.proposal.items():
            report.proposal.setdefault(signal, keys)
    return report


def _rate(receive: npt.NDArray[np.int64]) -> float:
    d = np.diff(receive)
    return float(1e9 / np.median(d)) if len(d) and np.median(d) > 0 else float("nan")


_INSPECT_CHUNK = 2000
_LARGE_MESSAGE_BYTES = 65536
"""A topic whose messages are larger than this (a camera) is listed, not decoded."""


@dataclass(kw_only=True, eq=False)
class _TopicScan:
    """What one pass over the bag keeps of a topic: receive times, the first message's bytes,
    the decoded numbers of interest, and a buffer of at most ``_INSPECT_CHUNK`` raw messages."""

    conn: Topic
    paths: list[str]
    joints: list[str | None]
    receive: list[int] = field(default_factory=list)
    first: bytes | None = None
    size: int = 0
    buffer: list[bytes] = field(default_factory=list)
    values: dict[tuple[str | None, str], list[FloatArray]] = field(default_factory=dict)
    error: str | None = None


def _name_list(msgtype: str, fielddefs: dict[str, Any]) -> bool:
    """Whether ``msgtype`` has a ``name`` sequence (a joint list), not a scalar string."""
    node = dict(fielddefs[msgtype][1]).get("name")
    return node is not None and node[0] in (3, 4)


def _inspect_bag(path: Path, definitions: tuple[Path, ...]) -> Inspection:
    ros1 = path.suffix == ".bag"
    report = Inspection()
    form = "ros1" if ros1 else "mcap" if path.is_file() else "rosbag2"
    notes: dict[str, Any] = {}
    try:
        default = typestore_for(ros1, definitions)
    except Exception as err:
        raise LogFormatError(f"{path}: the --types definitions cannot be read "
                             f"({type(err).__name__}: {err})") from err
    with _replayed(path) if path.is_dir() else _plain(path) as (target, journals):
        if journals:
            report.lines.append(f"sqlite journal replayed (as ingest does): {', '.join(journals)}")
        try:
            source = open_bag(target, form, default, notes)
        except BagSourceError as err:
            raise LogFormatError(f"{path}: cannot open it as a bag: {err.cause}") from err
        with source:
            try:
                scans = _scan_topics(source, ros1 or source.ros1)
            except Exception as err:  # a storage damaged past what opening it checks
                remedy = _remedy(_storage_form(target) if form == "rosbag2" else form)
                raise LogFormatError(f"{path}: reading its messages failed "
                                     f"({type(err).__name__}: {err}); the bag is damaged: "
                                     f"{remedy}") from err
    report.lines.append(f"read by {notes['reader']}")
    if "recovered" in notes:
        rec = notes["recovered"]
        report.lines.append(f"the file ends before its footer (a recorder killed): "
                            f"{rec['messages_read']} messages read, {rec['bytes_lost']} bytes "
                            "after the last intact record lost")
    joints: list[Candidate] = []
    numbers: list[Candidate] = []
    fielddefs = source.typestore.fielddefs
    for topic, why in sorted(source.unreadable.items()):
        report.lines.append(f"topic {topic}  cannot be read: {why}")
    for conn in sorted(source.empty, key=lambda c: c.topic):
        report.lines.append(f"topic {conn.topic}  [{conn.msgtype}]  0 messages")
    for scan in sorted(scans, key=lambda s: s.conn.topic):
        _describe(report, scan, source, fielddefs, joints, numbers)
    _propose_joints(report, joints)
    _propose_cell(report, numbers)
    return report


def _scan_topics(source: BagSource, ros1: bool) -> list[_TopicScan]:
    """One pass over every readable topic, decoding chunk by chunk (memory bounded by the
    chunk, whatever the bag's other topics hold)."""
    fielddefs = source.typestore.fielddefs
    scans: dict[int, _TopicScan] = {}
    for conn in source.connections:
        numeric = numeric_fields(conn.msgtype, fielddefs)
        roles: list[str] = [r for r in ("position", "velocity", "effort") if r in numeric]
        if "position" in roles:
            paths = roles
        else:
            paths = [k for k, v in numeric.items() if not v.endswith("]")][:24]
        scans[id(conn)] = _TopicScan(conn=conn, paths=paths, joints=[None])

    def flush(scan: _TopicScan) -> None:
        raws, scan.buffer = scan.buffer, []
        if not raws or scan.error is not None or not scan.paths:
            return
        if scan.size > _LARGE_MESSAGE_BYTES * len(scan.receive):
            return
        msgtype = scan.conn.msgtype
        for joint in scan.joints:
            try:
                got = decode_fields(raws, msgtype=msgtype, fielddefs=fielddefs, ros1=ros1,
                                    paths=scan.paths, joint=joint,
                                    deserialize=lambda raw: source.deserialize(raw, msgtype))
            except Exception as err:
                scan.error = f"{type(err).__name__}: {err}"
                return
            for p in scan.paths:
                scan.values.setdefault((joint, p), []).append(got.values[p])

    for conn, t, raw in source.messages(source.connections):
        scan = scans[id(conn)]
        scan.receive.append(t)
        scan.size += len(raw)
        if scan.first is None:
            scan.first = raw
            if "position" in scan.paths and _name_list(conn.msgtype, fielddefs):
                try:
                    first = source.deserialize(raw, conn.msgtype)
                    names = [str(n) for n in first.name]
                except Exception as err:
                    scan.error = f"{type(err).__name__}: {err}"
                    names = []
                scan.joints = [*names] if names else [None]
        scan.buffer.append(raw)
        if len(scan.buffer) >= _INSPECT_CHUNK:
            flush(scan)
    for scan in scans.values():
        flush(scan)
    return list(scans.values())


def _describe(report: Inspection, scan: _TopicScan, source: BagSource,
              fielddefs: dict[str, Any], joints: list[Candidate],
              numbers: list[Candidate]) -> None:
    conn = scan.conn
    receive = np.asarray(scan.receive, dtype=np.int64)
    report.lines.append(f"topic {conn.topic}  [{conn.msgtype}]  {len(receive)} messages, "
                        f"{_rate(receive):.1f} Hz")
    if not len(receive) or scan.first is None:
        return
    try:
        first = source.deserialize(scan.first, conn.msgtype)
    except Exception as err:
        report.lines.append(f"  its first message cannot be decoded ({type(err).__name__}: "
                            f"{err})")
        return
    if scan.error is not None:
        report.lines.append(f"  its messages cannot be decoded ({scan.error})")
        return
    stamp = getattr(getattr(first, "header", None), "stamp", None)
    if stamp is not None and int(stamp.sec) == 0 and int(stamp.nanosec) == 0:
        report.lines.append("  header.stamp is not set: ingest uses the receive time")
    if _name_list(conn.msgtype, fielddefs):
        names = [str(n) for n in getattr(first, "name", [])]
        if names:
            report.lines.append(f"  joints: {', '.join(names)}")
    elif isinstance(getattr(first, "name", None), str):
        report.lines.append(f"  name: {first.name!r}")
    if scan.size > _LARGE_MESSAGE_BYTES * len(receive):
        report.lines.append(f"  messages of {scan.size // len(receive)} bytes on average "
                            "(images or clouds): not decoded")
        return
    numeric = numeric_fields(conn.msgtype, fielddefs)
    for key, kind in numeric.items():
        if not key.startswith("header."):
            report.lines.append(f"  {key} ({kind}) first: {_first(first, key)}")

    def column(joint: str | None, p: str) -> FloatArray:
        parts = scan.values.get((joint, p), [])
        return np.concatenate(parts) if parts else np.zeros(0)

    if "position" in scan.paths:
        for joint in scan.joints:
            joints.append(Candidate(topic=conn.topic, msgtype=conn.msgtype, joint=joint,
                                    fields={r: r for r in scan.paths},
                                    values=column(joint, "position"),
                                    integer=not numeric["position"].startswith("float")))
    else:
        numbers += [Candidate(topic=conn.topic, msgtype=conn.msgtype, joint=None,
                              fields={"field": k}, values=column(None, k)) for k in scan.paths]


def _check_proposal(report: Inspection, path: Path, definitions: tuple[Path, ...]) -> None:
    """Ingest the proposal on the log itself (into a scratch dataset) and say what came of it:
    a proposal that is refused or reads implausible numbers is offered only with a warning."""
    import tomllib

    from rigtwin.pipeline.ingest.batch import ingest_log
    from rigtwin.pipeline.storage.manifest import load_manifest

    if set(report.proposal) != {"robot", "environment", "load_cell"}:
        missing = sorted({"robot", "environment", "load_cell"} - set(report.proposal))
        report.warnings.append(f"not checked by ingesting it: nothing proposed for "
                               f"{', '.join(missing)}")
        return
    types = "".join(f'"{d.resolve()}", ' for d in definitions)
    header = '[campaign]\nname = "inspect"\nallow_outside = true\n\n'
    if definitions:
        header += f"[types]\ndefinitions = [{types}]\n\n"
    text = (header + report.toml() + f'\n[[log]]\npath = "{path.resolve()}"\n'
            'profile = "hyperbolic"\neta = 1.0\n')
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        report.warnings.append(f"the proposal is not valid TOML ({err}); not checked")
        return
    with tempfile.TemporaryDirectory(prefix=scratch_prefix("inspect"), dir=scratch_dir()) as tmp:
        manifest_path = Path(tmp) / "campaign.toml"
        manifest_path.write_text(text, encoding="utf-8")
        try:
            manifest = load_manifest(manifest_path, require_paths=False)
        except Exception as err:
            report.warnings.append(f"the proposal is not a valid manifest ({err}); fix the "
                                   "lines marked guessed")
            return
        result = ingest_log(manifest, manifest.logs[0], Path(tmp) / "ds")
    if result.status == "refused":
        report.warnings.append("the proposal, ingested on this log, is refused: "
                               + "; ".join(p.split(": ", 1)[-1] for p in result.problems))
        return
    implausible = [f for f in result.flags if f.startswith("implausible")]
    if implausible or not result.collisions:
        report.warnings.append(f"the proposal ingests with {result.collisions} collisions and "
                               f"flags {', '.join(result.flags) or 'none'}: check the units")
        return
    report.lines.append(f"checked: the proposal ingests this log: {result.collisions} "
                        f"collisions ({result.complete} complete)"
                        + (f", flags {', '.join(result.flags)}" if result.flags else ""))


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
    if robot is None:
        report.lines.append("could not decide the robot joint: only one joint moves; set "
                            "[channels.robot] by hand")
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
        if counter is None and (c.integer or _whole(c.values)):
            counter = 1.0
        if counter is None:
            why = ("JointState in SI units (ros2_control)" if c.msgtype in _JOINT_TYPES else
                   "fractional values: an angle, not a counter")
            keys["position_unit"] = ("rad", f"guessed: {why}")
        elif counter == 1000.0:
            keys["position_unit"] = ("qc", "guessed: multiples of 1/1000, ros2_canopen's "
                                           "increments/1000")
            keys["position_scale"] = (1000.0, "guessed: ros2_canopen's default scale")
            keys["velocity_unit"] = ("rpm", "guessed: the EPOS's velocity unit, /1000")
            keys["velocity_scale"] = (1000.0, "guessed: ros2_canopen's default scale")
        else:
            keys["position_unit"] = ("qc", "guessed: whole numbers, an encoder counter")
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


def _whole(values: FloatArray) -> bool:
    """Whether every finite value is a whole number (and some are not zero)."""
    v = values[np.isfinite(values)]
    return bool(len(v) and np.any(v != 0) and np.all(v == np.round(v)))


_SCALAR_FORCE_TYPES = ("std_msgs/msg/Float64", "std_msgs/msg/Float32")


def _force_like(c: Candidate) -> bool:
    """A number that can be a load cell: a wrench's force axis, a single-number message's
    ``data``, a field named for a force; never a time stamp, a sequence number or a count."""
    field_path = c.fields["field"]
    leaf = field_path.rsplit(".", 1)[-1]
    if any(part in ("stamp", "header") for part in field_path.split(".")) or leaf in (
            "sec", "nanosec", "nsec", "seq"):
        return False
    if ".force." in f".{field_path}" or (c.msgtype in _SCALAR_FORCE_TYPES and leaf == "data"):
        return True
    return any(w in leaf.lower() for w in ("force", "load", "fz", "fx", "fy"))


def _propose_cell(report: Inspection, numbers: list[Candidate]) -> None:
    forces = [c for c in numbers if _force_like(c)]
    spans = [(c, *_spread(c.values)) for c in forces]
    spans = [s for s in spans if s[1] > 0]
    if not spans:
        others = sorted({c.topic for c in numbers})
        report.lines.append("could not decide the load cell: no force-like number varies (a "
                            "wrench's force axis, a Float64 data, a field named for a force)"
                            + (f"; other topics: {', '.join(others)}" if others else "")
                            + "; set [channels.load_cell] topic and field by hand")
        return
    c, span, _ = max(spans, key=lambda s: s[1])
    keys: dict[str, tuple[Any, str]] = {"topic": (c.topic, ""),
                                        "field": (c.fields["field"], "guessed: the force-like "
                                                  "number with the widest range")}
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
    try:
        return _read_tdms_report(path)
    except Exception as err:  # npTDMS raises plain ValueErrors and the like on damage
        raise LogFormatError(f"{path}: not a readable TDMS file ({type(err).__name__}: {err}); "
                             "re-export it from the DAQ software") from err


def _read_tdms_report(path: Path) -> Inspection:
    report = Inspection()
    with TdmsFile.open(path) as tdms:
        best: tuple[float, str, str, str] | None = None
        for group in tdms.groups():
            report.lines.append(f"group {group.name!r}  properties {dict(group.properties)}")
            for ch in group.channels():
                raw = np.asarray(ch[:])
                props = {k: str(v) for k, v in ch.properties.items()}
                if np.issubdtype(raw.dtype, np.datetime64):
                    shown = [str(v) for v in raw[:2]]
                    report.lines.append(f"  channel {ch.name!r}: {len(raw)} time stamps, first "
                                        f"{shown} (a time channel: time_column = "
                                        f"\"{ch.name}\")")
                    continue
                if not np.issubdtype(raw.dtype, np.number):
                    report.lines.append(f"  channel {ch.name!r}: {len(raw)} values of type "
                                        f"{raw.dtype} (not numbers)")
                    continue
                data = raw.astype(np.float64)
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
    header = [h.strip().strip('"').strip() for h in lines[0].split(delimiter)]
    first = lines[1].split(delimiter) if len(lines) > 1 else []
    report.lines.append(f"CSV {path.name}: delimiter {delimiter!r}, {len(lines) - 1} rows")
    for k, name in enumerate(header):
        value = first[k].strip() if k < len(first) else "-"
        report.lines.append(f"  column {name!r} first: {value}")
    report.comments = _csv_template(path.name, header, delimiter, first)
    return report


_CSV_ROLES = (("time_column", ("time", "t_", "stamp")), ("position_column", ("pos",)),
              ("velocity_column", ("vel", "speed", "rpm")),
              ("effort_column", ("current", "curr", "torque", "effort")),
              ("column", ("force", "load", "cell", "volt")))


_HEADER_UNITS = {"qc": ("position_unit", "qc"), "inc": ("position_unit", "qc"),
                 "rad": ("position_unit", "rad"), "deg": ("position_unit", "deg"),
                 "rpm": ("velocity_unit", "rpm"), "rad/s": ("velocity_unit", "rad/s"),
                 "ma": ("effort_unit", "mA"), "a": ("effort_unit", "A"),
                 "nm": ("effort_unit", "N*m"), "n*m": ("effort_unit", "N*m"),
                 "n": ("unit", "N"), "v": ("unit", "V"), "kgf": ("unit", "kgf"),
                 "lbf": ("unit", "lbf")}
_HEADER_TIME_UNITS = {"s": "s", "ms": "ms", "us": "us", "µs": "us", "ns": "ns"}


def _header_unit(column: str) -> str | None:
    """The unit a column's name states: ``Position [qc]``, ``force_n`` → ``qc``, ``n``."""
    text = column.strip().strip('"').strip()
    if "[" in text and text.endswith("]"):
        return text.rsplit("[", 1)[1][:-1].strip().lower()
    if "(" in text and text.endswith(")"):
        return text.rsplit("(", 1)[1][:-1].strip().lower()
    if "_" in text:
        return text.rsplit("_", 1)[1].lower()
    return None


def _csv_template(name: str, header: list[str], delimiter: str,
                  first: list[str] | None = None) -> list[str]:
    """Commented keys of a file channel for this CSV (which signal it is, rigtwin cannot tell),
    with the units its column names state (``[qc]``, ``[rpm]``, ``[mA]``, ``[N]``, ``[V]``)."""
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
    time_name = found["time_column"]
    unit = _HEADER_TIME_UNITS.get(_header_unit(time_name) or "")
    if unit is None:
        low = time_name.lower()
        unit = "ms" if "ms" in low else "us" if "us" in low else "s"
    lines += [f'# {key} = "{column.strip().strip(chr(34))}"' for key, column in found.items()]
    lines.append(f'# time_unit = "{unit}"')
    undecided = []
    for key, column in found.items():
        if key == "time_column":
            continue
        stated = _HEADER_UNITS.get(_header_unit(column) or "")
        expected = {"position_column": "position_unit", "velocity_column": "velocity_unit",
                    "effort_column": "effort_unit", "column": "unit"}[key]
        if stated is not None and stated[0] == expected:
            lines.append(f'# {expected} = "{stated[1]}"  # its column name says so')
        elif key == "position_column" and first is not None and \
                header.index(column) < len(first) and _is_integer_text(
                    first[header.index(column)]):
            lines.append(f'# {expected} = "qc"  # guessed: whole numbers, an encoder counter')
        else:
            undecided.append(f"{column.strip()} ({expected})")
    if undecided:
        lines.append(f"# could not decide the unit of: {', '.join(undecided)}; set it by hand "
                     "(docs/channels.md)")
    return lines


def _is_integer_text(text: str) -> bool:
    try:
        int(text.strip().strip('"'))
    except ValueError:
        return False
    return True
