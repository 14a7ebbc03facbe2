"""Readers of the bag forms of docs/logs.md: rosbag2 folders (sqlite3, MCAP; split over several
storage files, with or without ``metadata.yaml``), bare ``.mcap``, ROS 1.

Each signal is found through its channel (docs/logs.md Form 4, docs/channels.md): a topic of any
message type whose definition is known (the bag's, else the default typestore plus ``[types]``
definitions), the joint by name, a dotted field path, read in bulk by ``decode.py``; or a file
beside the bag (``files.py``). Units, scales, zeros and the tare are applied by ``channels.py``.

Bags are opened on their storage by ``bagsource.py`` (rosbags' storage readers for sqlite3 and
ROS 1, the ``mcap`` package for MCAP; ``metadata.yaml``'s QoS never decides what is read), with
the bag's own message definitions over the default typestore (``Stores.ROS2_HUMBLE`` /
``ROS1_NOETIC``). Topics whose definitions cannot be parsed are named in the notes and matter
only if the rig needs one. An MCAP cut off before its footer is read up to its last intact
record and flagged ``recovered``.

``header.stamp`` is the sample time; the receive time stands in only where a
stamp is zero (counted in the log's notes). Messages are put in stamp order where a stamp lags
the ones received before it by at most ``STAMP_TOLERANCE_NS`` (a message delivered late; counted
in the notes as ``reordered_by_stamp``) before the ingest checks that times increase.

rosbags opens a sqlite3 storage file ``immutable``, which skips whatever a recorder left in a
``-wal`` (or rollback ``-journal``) file beside it. rigtwin never loses those messages silently:
such a bag is copied into a temporary folder and opened there once with sqlite's normal rules,
which replays (or rolls back) the journal into the copy, then the copy is read. The input files
are only ever read.
"""

from __future__ import annotations

import math
import shutil
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from rigtwin.pipeline.ingest.bagsource import BagSource, BagSourceError, open_source
from rigtwin.pipeline.ingest.base import LogRefusedError, RawLog, ReadContext, index_take
from rigtwin.pipeline.ingest.channels import SignalData, assemble
from rigtwin.pipeline.ingest.decode import decode_fields, has_stamp, numeric_fields
from rigtwin.pipeline.ingest.files import read_file_signal
from rigtwin.pipeline.storage.atomic import scratch_folder
from rigtwin.pipeline.storage.manifest import Channel

__all__ = ["DEFAULT_TOPICS", "McapFileReader", "Ros1BagReader", "Rosbag2Reader", "type_name",
           "typestore_for"]

_JOINT_TYPES = {"sensor_msgs/msg/JointState", "sensor_msgs/JointState"}
_WRENCH_TYPES = {"geometry_msgs/msg/WrenchStamped", "geometry_msgs/WrenchStamped"}
_SCALAR_TYPES = {"std_msgs/msg/Float64", "std_msgs/msg/Float32", "std_msgs/Float64",
                 "std_msgs/Float32"}
_JOINT_NAMES = {"robot": "robot_joint", "environment": "environment_joint"}
DEFAULT_TOPICS = {"robot": "/robot/joint_states", "environment": "/environment/joint_states",
                  "load_cell": "/load_cell/wrench"}
_JOURNALS = ("-wal", "-journal")


_STORAGE_SUFFIXES = (".db3", ".mcap", ".zstd")
STAMP_TOLERANCE_NS = 50_000_000
"""How far [ns] a message's ``header.stamp`` may lag the latest stamp received before it and
still be put in stamp order (``stamp_order``): delivery jitter, not a clock step."""


def _storage_files(folder: Path) -> list[Path]:
    """The storage files of a rosbag2 folder, by name (rosbags reads ``metadata.yaml`` itself;
    the messages are put in time order after reading, so the order here does not matter)."""
    return sorted(p for p in folder.iterdir() if p.suffix in _STORAGE_SUFFIXES)


@contextmanager
def _replayed(folder: Path) -> Iterator[tuple[Path, list[str]]]:
    """``folder`` itself, or a temporary copy with leftover sqlite journals replayed."""
    journals = [Path(f"{db}{suffix}") for db in _storage_files(folder) if db.suffix == ".db3"
                for suffix in _JOURNALS if Path(f"{db}{suffix}").exists()]
    journals = [j for j in journals if j.stat().st_size > 0]
    if not journals:
        yield folder, []
        return
    with scratch_folder("wal") as tmp:  # held locked while in use: no clean-up removes it
        copy = tmp / folder.name
        copy.mkdir()
        for item in folder.iterdir():
            if item.is_file() and not item.name.endswith("-shm"):
                shutil.copy2(item, copy / item.name)
        for db in _storage_files(copy):
            if db.suffix != ".db3":
                continue
            conn = sqlite3.connect(db)
            try:
                conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
                conn.execute("PRAGMA journal_mode=DELETE")
            finally:
                conn.close()
        yield copy, [j.name for j in journals]


def _remedy(form: str) -> str:
    """What repairs a damaged bag of ``form``."""
    if form == "ros1":
        return "re-copy the bag from the rig PC, or run `rosbag reindex` on a copy"
    if form in ("mcap", "rosbag2-mcap"):
        return ("re-copy the file from the rig PC, or run `mcap recover` on a copy (it keeps "
                "every intact chunk)")
    return ("re-copy the bag from the rig PC (with any -wal file beside the .db3: rigtwin "
            "replays it), or run `ros2 bag reindex` on a copy of the folder")


@dataclass(frozen=True, kw_only=True)
class _Metadata:
    """What a rosbag2 folder's ``metadata.yaml`` says that the storage cannot."""

    files: list[Path] | None
    declared: dict[str, int] | None
    compression: str
    note: str | None
    missing: tuple[str, ...] = ()
    """Storage files it lists that are not in the folder."""


def _metadata(folder: Path) -> _Metadata:
    meta = folder / "metadata.yaml"
    if not meta.is_file():
        return _Metadata(files=None, declared=None, compression="",
                         note="absent: storage files read as they are")
    from ruamel.yaml import YAML

    try:
        info = dict(YAML(typ="safe").load(meta.read_text(encoding="utf-8"))[
            "rosbag2_bagfile_information"])
        names = [Path(str(p)).name for p in info.get("relative_file_paths") or []]
        files = [folder / n for n in names if (folder / n).is_file()] or None
        missing = tuple(n for n in names if not (folder / n).is_file())
        declared: dict[str, int] = {}
        for item in info.get("topics_with_message_count") or []:
            declared[str(item["topic_metadata"]["name"])] = int(item["message_count"])
        mode = str(info.get("compression_mode") or "").lower()
    except Exception as err:  # a hand-edited or foreign metadata.yaml: the storage decides
        return _Metadata(files=None, declared=None, compression="",
                         note=f"unreadable ({type(err).__name__}): storage files read as "
                              "they are")
    return _Metadata(files=files, declared=declared or None,
                     compression="" if mode == "none" else mode, note=None, missing=missing)


def _storage_form(folder: Path) -> str:
    """``rosbag2-mcap`` or ``rosbag2-sqlite3``, by the storage files' names (``.mcap``,
    ``.mcap.zstd``; ``.db3``, ``.db3.zstd``)."""
    names = [p.name for p in _storage_files(folder)]
    return "rosbag2-mcap" if any(n.endswith((".mcap", ".mcap.zstd")) for n in names) else \
        "rosbag2-sqlite3"


def open_bag(path: Path, form: str, default: Typestore,
             notes: dict[str, Any]) -> BagSource:
    """The bag at ``path`` (``form`` as the readers name it) opened for reading; what was read
    how goes to ``notes``. Raises :class:`BagSourceError`."""
    if form.startswith("rosbag2"):
        meta = _metadata(path)
        if meta.missing and meta.files:
            raise BagSourceError(f"metadata.yaml lists storage files the folder does not hold: "
                                 f"{', '.join(meta.missing)} (a split recording copied in "
                                 "part); copy the whole folder from the rig PC, or delete "
                                 "metadata.yaml to read the files that are there")
        files = meta.files or _storage_files(path)
        if meta.note:
            notes["metadata_yaml"] = meta.note
        if len(files) > 1 or path.is_dir():
            notes["storage_files"] = [f.name for f in files]
        if not files:
            raise BagSourceError("the folder holds no storage file (.db3, .mcap)")
        source = open_source(files, default, declared=meta.declared,
                             compression=meta.compression)
    else:
        source = open_source([path], default, ros1=form == "ros1")
    notes["reader"] = source.reader
    if source.unreadable:
        notes["unreadable_topics"] = dict(sorted(source.unreadable.items()))
    if source.empty:
        notes["empty_topics"] = sorted(t.topic for t in source.empty)
    if source.recovered is not None:
        notes["recovered"] = source.recovered
    return source


def _open_problem(form: str, err: BagSourceError) -> str:
    if err.kind == "unsupported":
        return f"cannot read the bag: {err.cause}"
    return f"cannot open the bag: {err.cause}: {_remedy(form)}"


def type_name(path: Path) -> str:
    """The ROS type a ``.msg`` file defines, from its path: ``.../pkg/msg/Name.msg`` →
    ``pkg/msg/Name``."""
    parts = path.with_suffix("").parts
    return "/".join(parts[-3:])


def typestore_for(ros1: bool, definitions: tuple[Path, ...]) -> Typestore:
    """The default typestore (``ROS2_HUMBLE`` / ``ROS1_NOETIC``) plus ``[types]`` definitions."""
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    for path in definitions:
        try:
            store.register(get_types_from_msg(path.read_text(encoding="utf-8"), type_name(path)))
        except Exception as err:  # the parser's message quotes the file: never shown
            msg = (f"{path} ({type(err).__name__}): not a message definition rosbags can "
                   "parse")
            raise ValueError(msg) from err
    return store


def _read(path: Path, ctx: ReadContext, form: str, files: tuple[Path, ...]) -> RawLog:
    where = str(path)
    problems: list[str] = []
    notes: dict[str, Any] = {}
    ros1 = form == "ros1"
    try:
        default = typestore_for(ros1, ctx.types)
    except Exception as err:
        raise LogRefusedError(where, [f"[types] definitions: {err}; fix the .msg file"]) from err
    with _replayed(path) if form.startswith("rosbag2") else _plain(path) as (target, journals):
        if journals:
            notes["sqlite_journal_replayed"] = journals
        try:
            source = open_bag(target, form, default, notes)
        except BagSourceError as err:
            raise LogRefusedError(where, [_open_problem(form, err)]) from err
        with source:
            signals, labels = _collect(source, ctx, path, problems, notes, form)
    if problems:
        raise LogRefusedError(where, problems)
    return assemble(signals, ctx.channels, ctx.rig, form=form, files=files, notes=notes,
                    where=where, onset_force_n=ctx.onset_force_n, labels=labels)


@contextmanager
def _plain(path: Path) -> Iterator[tuple[Path, list[str]]]:
    yield path, []


def _fields_text(numeric: dict[str, str]) -> str:
    shown = [f"{k} ({v})" for k, v in numeric.items() if not k.startswith("header.")]
    return ", ".join(shown[:24]) + (" ..." if len(shown) > 24 else "") or "none"


def _field_problem(topic: str, stream: str, msgtype: str, key: str, path: str,
                   fielddefs: dict[str, Any], numeric: dict[str, str]) -> str | None:
    """Why ``path`` cannot be read from ``msgtype`` (``None``: it can)."""
    kind = numeric.get(path)
    if kind is not None and (not kind.endswith("]") or kind.endswith("[]")):
        return None
    if kind is not None:
        what = f"a fixed array ({kind}): give one element, e.g. {path}[0]"
    elif path.rstrip("]").rsplit("[", 1)[0] in numeric and path.endswith("]"):
        return None
    elif any(k.startswith(f"{path}.") for k in numeric) or path in ("header", "header.stamp"):
        what = "a message, not a number: give a path down to a number"
    elif _is_text(msgtype, fielddefs, path):
        what = "text, not a number"
    else:
        what = "not in the message"
    return (f"topic {topic!r} ({stream}): [channels.{stream}] {key} = {path!r} is {what}; "
            f"{msgtype} holds the numbers: {_fields_text(numeric)}; fix {key}")


def _is_text(msgtype: str, fielddefs: dict[str, Any], path: str) -> bool:
    """Whether ``path`` names a string (or a sequence of strings) of ``msgtype``."""
    node: Any = (2, msgtype)
    for part in path.split("."):
        if node[0] != 2 or node[1] not in fielddefs:
            return False
        node = dict(fielddefs[node[1]][1]).get(part)
        if node is None:
            return False
    leaf = node[1][0] if node[0] in (3, 4) else node
    return bool(leaf[0] == 1 and leaf[1][0] in ("string", "wstring"))


def _collect(reader: BagSource, ctx: ReadContext, path: Path, problems: list[str],
             notes: dict[str, Any], form: str) -> tuple[dict[str, SignalData], dict[str, str]]:
    by_topic: dict[str, list[Any]] = {}
    for conn in reader.connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    out: dict[str, SignalData] = {}
    labels: dict[str, str] = {}
    ros1 = form == "ros1" or reader.ros1
    folder = path if path.is_dir() else path.parent
    for stream in ("robot", "environment", "load_cell"):
        channel = ctx.channels.get(stream)
        if channel is not None and channel.is_file:
            data, found, _ = read_file_signal(folder, channel, str(path))
            problems += found
            if data is not None:
                out[stream] = data
            continue
        topic = (channel.get("topic") if channel is not None else None) or ctx.topics.get(
            stream) or DEFAULT_TOPICS[stream]
        conns = by_topic.get(topic)
        if not conns and topic in reader.unreadable:
            problems.append(f"topic {topic!r} ({stream}) cannot be read: "
                            f"{reader.unreadable[topic]}")
            continue
        if not conns and topic in {t.topic for t in reader.empty}:
            problems.append(f"topic {topic!r} ({stream}) has no messages; re-record")
            continue
        if not conns:
            listed = ", ".join(f"{t} ({c[0].msgtype})" for t, c in sorted(by_topic.items()))
            key = f"[channels.{stream}] topic" if channel is not None and "topic" in \
                channel.settings and not channel.origin.startswith("[topics]") else \
                f"[topics] {stream}"
            problems.append(f"topic {topic!r} ({stream}) missing; the bag has: {listed or 'none'}"
                            f"; remap it in the manifest's {key} = \"...\"")
            continue
        msgtype = conns[0].msgtype
        fielddefs = reader.typestore.fielddefs
        numeric = numeric_fields(msgtype, fielddefs)
        paths, joint, ok = _plan(stream, topic, msgtype, channel, numeric, fielddefs, problems)
        if not ok:
            continue
        stamp_mode = str(channel.get("stamp", "header")) if channel is not None else "header"
        decoded = _decode_topic(reader, conns, topic, form, problems, msgtype=msgtype,
                                paths=paths, joint=joint, stream=stream, ros1=ros1,
                                bulk=ctx.decode == "bulk", receive_times=stamp_mode == "receive",
                                chunk=ctx.chunk_messages)
        if decoded is None:
            continue
        joint = decoded.joint
        notes.setdefault("bulk_decoded", {})[topic] = decoded.bulk
        keep = ~decoded.joint_missing
        if stream != "load_cell" and not keep.any():
            names = sorted({n for names in decoded.names for n in names})
            key = "joint" if channel is not None and "joint" in channel.settings else \
                "joint (not given: the default)"
            problems.append(f"topic {topic!r} ({stream}): joint {joint!r} ({key}) is in no "
                            f"message; the messages name: {', '.join(map(repr, names))}; set "
                            f"joint = \"...\" in [channels.{stream}] (rigtwin inspect shows "
                            "which joint moves how)")
            continue
        if stream != "load_cell" and joint is None and any(len(n) > 1 for n in decoded.names):
            names = sorted({n for names in decoded.names for n in names})
            problems.append(f"topic {topic!r} ({stream}): JointState names {names} hold no "
                            f"{_JOINT_NAMES[stream]!r}; name the joint: [channels.{stream}] "
                            "joint = \"...\" (docs/logs.md Form 4)")
            continue
        if not keep.all():
            notes.setdefault("messages_without_joint", {})[f"{topic} {joint}"] = int(
                (~keep).sum())
        if not decoded.has_stamp or stamp_mode == "receive":
            how = "receive (the type has no header)" if not decoded.has_stamp else "receive"
        else:
            how = "header"
            if decoded.zero_stamps:
                notes.setdefault("zero_stamps", {})[topic] = decoded.zero_stamps
                how = ("receive (header.stamp never set)"
                       if decoded.zero_stamps == len(keep) else
                       f"header (receive where zero: {decoded.zero_stamps})")
        values = {role: decoded.values[p] for role, p in paths.items()
                  if role in ("position", "velocity", "effort", "force")}
        index = None if keep.all() else np.flatnonzero(keep)
        kinds = {role: numeric.get(p.rstrip("]").rsplit("[", 1)[0], numeric.get(p, ""))
                 for role, p in paths.items()}
        mapping: dict[str, Any] = {
            "source": topic, "type": msgtype, "stamp": how,
            "origin": channel.origin if channel is not None else "default (docs/logs.md Form 1)"}
        if stream == "load_cell":
            mapping["field"] = paths["force"]
            axis = _axis_problem(topic, paths["force"], decoded.ranges)
            if axis:
                problems.append(axis)
                continue
        else:
            mapping["joint"] = joint
            mapping["fields"] = dict(paths)
            labels[stream] = f"field (joint {joint!r}) " if joint else "field "
        t_kept = decoded.t_ns
        order = stamp_order(t_kept)
        if order is not None:
            notes.setdefault("reordered_by_stamp", {})[topic] = int(
                np.count_nonzero(order != np.arange(len(order))))
            t_kept, index = t_kept[order], index_take(index, order)
            values = {role: v[order] for role, v in values.items()}
        out[stream] = SignalData(
            signal=stream, source=topic, t_ns=t_kept, values=values, index=index,
            integer_counter=not kinds.get("position", "float").startswith("float"),
            mapping=mapping)
        if stream == "load_cell":
            labels[stream] = f"field {paths['force']!r}"
    return out, labels


def stamp_order(t_ns: npt.NDArray[np.int64]) -> npt.NDArray[np.intp] | None:
    """The permutation that orders messages by ``header.stamp``, or ``None`` to keep them.

    Messages come in receive order; one received late (a busy executor, a network hop) sits
    after messages stamped later. Where every stamp is at most :data:`STAMP_TOLERANCE_NS`
    behind the latest before it, the messages are put in stamp order; a larger step back is a
    clock that stepped, left in place for the monotonicity check to report.
    """
    if len(t_ns) < 2:
        return None
    behind = np.maximum.accumulate(t_ns) - t_ns
    if not behind.any() or int(behind.max()) > STAMP_TOLERANCE_NS:
        return None
    return np.argsort(t_ns, kind="stable")


def _default_joint(stream: str, first: Any) -> str | None:
    names = [str(n) for n in getattr(first, "name", [])]
    return _JOINT_NAMES[stream] if _JOINT_NAMES[stream] in names else None


def _plan(stream: str, topic: str, msgtype: str, channel: Channel | None,
          numeric: dict[str, str], fielddefs: dict[str, Any],
          problems: list[str]) -> tuple[dict[str, str], str | None, bool]:
    """Which field paths to decode for ``stream`` (role → path), the joint, and whether the
    topic can be read as asked."""
    get = channel.get if channel is not None else (lambda key, default=None: default)
    if stream == "load_cell":
        default = ("wrench.force.x" if msgtype in _WRENCH_TYPES else
                   "data" if msgtype in _SCALAR_TYPES else None)
        field = get("field") or default
        if field is None:
            problems.append(f"topic {topic!r} (load_cell) has message type {msgtype}; expected "
                            f"{sorted(_WRENCH_TYPES)[-1]} (docs/logs.md Form 1) or a field path: "
                            f"[channels.load_cell] field = \"...\", one of the numbers "
                            f"{_fields_text(numeric)}")
            return {}, None, False
        bad = _field_problem(topic, stream, msgtype, "field", field, fielddefs, numeric)
        if bad:
            problems.append(bad)
            return {}, None, False
        paths = {"force": field}
        # the other axes, to tell a wrongly mapped axis from a quiet cell
        for other, kind in numeric.items():
            if other != field and not other.startswith("header.") and not kind.endswith("]") \
                    and len(paths) < 12:
                paths[f"axis:{other}"] = other
        return paths, None, True
    if get("joint") is not None and "name" not in dict(fielddefs[msgtype][1]):
        problems.append(f"topic {topic!r} ({stream}): [channels.{stream}] joint = "
                        f"{get('joint')!r}, but {msgtype} has no name list to pick a joint "
                        "from (one motor per message); remove joint")
        return {}, None, False
    paths = {}
    for role in ("position", "velocity", "effort"):
        key = f"{role}_field"
        path = get(key) or role
        explicit = get(key) is not None
        bad = _field_problem(topic, stream, msgtype, key, path, fielddefs, numeric)
        if bad and role == "position" and channel is None and msgtype not in _JOINT_TYPES:
            problems.append(f"topic {topic!r} ({stream}) has message type {msgtype}; expected "
                            f"{sorted(_JOINT_TYPES)[-1]} (docs/logs.md Form 1) or the fields of "
                            f"a [channels.{stream}] table (position_field, ...); it holds the "
                            f"numbers: {_fields_text(numeric)}")
            return {}, None, False
        if bad and (explicit or role == "position"):
            problems.append(bad)
            return {}, None, False
        if not bad:
            paths[role] = path
    return paths, get("joint"), True


@dataclass(kw_only=True, eq=False)
class _Decoded:
    """One stream decoded from its topic, chunk by chunk: per message kept (the joint named),
    in receive order, the sample time [ns] (``header.stamp``, or the receive time as the
    channel says) and the numbers of each path; ``ranges`` holds, per path, what
    :func:`_axis_problem` needs (whether a finite value occurs, the least and greatest value,
    the greatest magnitude)."""

    t_ns: npt.NDArray[np.int64]
    values: dict[str, npt.NDArray[np.float64]]
    joint_missing: npt.NDArray[np.bool_]
    names: set[tuple[str, ...]]
    joint: str | None
    bulk: int
    has_stamp: bool
    zero_stamps: int
    ranges: dict[str, tuple[bool, float, float, float]]


def _chunks(reader: BagSource, conns: list[Any],
            size: int) -> Iterator[tuple[npt.NDArray[np.int64], list[bytes]]]:
    """The topic's messages, ``size`` at a time: receive times [ns] and raw bytes."""
    times: list[int] = []
    raws: list[bytes] = []
    for _, ts, raw in reader.messages(conns):
        times.append(ts)
        raws.append(raw)
        if len(raws) >= size:
            yield np.asarray(times, dtype=np.int64), raws
            times, raws = [], []
    if raws:
        yield np.asarray(times, dtype=np.int64), raws


def _ranges(values: dict[str, npt.NDArray[np.float64]],
            into: dict[str, tuple[bool, float, float, float]]) -> None:
    for path, v in values.items():
        finite = bool(np.isfinite(v).any())
        real = v[~np.isnan(v)]
        if not len(real):
            lo, hi, top = math.nan, math.nan, math.nan
        else:
            lo, hi, top = float(real.min()), float(real.max()), float(np.abs(real).max())
        was = into.get(path)
        if was is not None:
            finite |= was[0]
            lo, hi, top = (float(np.fmin(was[1], lo)), float(np.fmax(was[2], hi)),
                           float(np.fmax(was[3], top)))
        into[path] = finite, lo, hi, top


def _decode_topic(reader: BagSource, conns: list[Any], topic: str, form: str,
                  problems: list[str], *, msgtype: str, paths: dict[str, str],
                  joint: str | None, stream: str, ros1: bool, bulk: bool, receive_times: bool,
                  chunk: int, pick: bool = True) -> _Decoded | None:
    """Read and decode one stream's messages ``chunk`` at a time (only the numbers kept, never
    the whole topic's bytes); ``None`` with the problem recorded where the topic cannot be read.

    Messages are decoded in the order the bag yields them; should their receive times not be
    in order (split storage files), the decoded messages are put in receive order after."""
    fielddefs = reader.typestore.fielddefs
    stamped = has_stamp(msgtype, fielddefs)
    pick_joint = pick and stream != "load_cell" and joint is None and "name" in dict(
        fielddefs[msgtype][1])

    def deserialize(raw: bytes, msgtype: str = msgtype) -> Any:
        return reader.deserialize(raw, msgtype)

    declared = sum(max(c.msgcount, 0) for c in conns)
    receive_col = _Column(np.int64, declared)
    stamp_col = _Column(np.int64, declared)
    # the load cell's other axes are only summed up (ranges), never stored
    stored = [paths["force"]] if stream == "load_cell" else list(paths.values())
    value_cols = {p: _Column(np.float64, declared) for p in stored}
    ranges: dict[str, tuple[bool, float, float, float]] = {}
    missing_col = _Column(np.bool_, declared)
    names: set[tuple[str, ...]] = set()
    done = 0
    first: bytes | None = None
    try:
        for receive, raws in _chunks(reader, conns, chunk):
            if first is None:
                first = raws[0]
                if pick_joint:
                    joint = _default_joint(stream, deserialize(first))
            try:
                got = decode_fields(raws, msgtype=msgtype, fielddefs=fielddefs, ros1=ros1,
                                    paths=list(paths.values()), deserialize=deserialize,
                                    joint=joint, bulk=bulk)
            except Exception as err:
                problems.append(f"topic {topic!r}: a message cannot be decoded as {msgtype} "
                                f"({type(err).__name__}: {err}); the bag is corrupt: "
                                f"{_remedy(form)}")
                return None
            receive_col.append(receive)
            if got.stamp_ns is not None:
                stamp_col.append(got.stamp_ns)
            for path, column in value_cols.items():
                column.append(got.values[path])
            missing_col.append(got.joint_missing)
            if stream == "load_cell":
                named = ~got.joint_missing
                _ranges({path: v[named] for path, v in got.values.items()}, ranges)
            names |= set(got.names)
            done += got.bulk
    except Exception as err:
        problems.append(f"topic {topic!r}: reading messages failed ({type(err).__name__}: "
                        f"{err}); the bag is truncated or corrupt: {_remedy(form)}")
        return None
    receive_all = receive_col.array()
    count = len(receive_all)
    if declared and declared != count:
        problems.append(f"topic {topic!r}: the bag's metadata declares {declared} messages "
                        f"but {count} are present; the bag is incomplete or its "
                        f"metadata stale: {_remedy(form)}")
        return None
    if not count:
        problems.append(f"topic {topic!r} has no messages; re-record")
        return None
    stamp = stamp_col.array() if stamped else None
    values = {path: column.array() for path, column in value_cols.items()}
    missing = missing_col.array()
    del receive_col, stamp_col, value_cols, missing_col
    if np.any(receive_all[1:] < receive_all[:-1]):
        order = np.argsort(receive_all, kind="stable")
        receive_all = receive_all[order]
        stamp = None if stamp is None else stamp[order]
        values = {path: v[order] for path, v in values.items()}
        missing = missing[order]
        if pick_joint and order[0] != 0:  # the first received decides the default joint
            raw = next(r for k, (_, _, r) in enumerate(reader.messages(conns))
                       if k == int(order[0]))
            right = _default_joint(stream, deserialize(raw))
            if right != joint:
                return _decode_topic(reader, conns, topic, form, problems, msgtype=msgtype,
                                     paths=paths, joint=right, stream=stream, ros1=ros1,
                                     bulk=bulk, receive_times=receive_times, chunk=chunk,
                                     pick=False)
    zero_stamps = 0
    if stamp is None or receive_times:
        t_ns = receive_all
    else:
        t_ns = stamp
        zero = t_ns == 0
        zero_stamps = int(zero.sum())
        if zero_stamps:
            t_ns[zero] = receive_all[zero]
    keep = ~missing
    every = bool(keep.all())

    def kept(v: Any) -> Any:
        return v if every else v[keep]

    return _Decoded(t_ns=kept(t_ns), values={path: kept(v) for path, v in values.items()},
                    joint_missing=missing, names=names, joint=joint, bulk=done,
                    has_stamp=stamped, zero_stamps=zero_stamps, ranges=ranges)


class _Column:
    """A column filled chunk by chunk: allocated once at the bag's declared message count (so
    the whole column is never held twice), grown by doubling where that count is wrong."""

    def __init__(self, dtype: Any, capacity: int) -> None:
        self.data = np.empty(max(capacity, 1), dtype=dtype)
        self.size = 0

    def append(self, values: npt.NDArray[Any]) -> None:
        end = self.size + len(values)
        if end > len(self.data):
            grown = np.empty(max(end, 2 * len(self.data)), dtype=self.data.dtype)
            grown[:self.size] = self.data[:self.size]
            self.data = grown
        self.data[self.size:end] = values
        self.size = end

    def array(self) -> Any:
        return self.data[:self.size]


def _axis_problem(topic: str, field: str,
                  ranges: dict[str, tuple[bool, float, float, float]]) -> str | None:
    """An axis that is all NaN or all zero while another carries the signal."""
    finite, _, _, top = ranges[field]
    if finite and top > 0:
        return None
    spans = {}
    for other, (other_finite, lo, hi, _) in ranges.items():
        if other == field or not other_finite:
            continue
        span = float(hi - lo)
        if span > 0:
            spans[other] = (span, lo, hi)
    if not spans:
        return None
    best = max(spans, key=lambda k: spans[k][0])
    what = "NaN" if not finite else "zero"
    return (f"topic {topic!r} (load_cell): field {field!r} is {what} in every message while "
            f"{best!r} carries a signal ({spans[best][1]:.3g} to {spans[best][2]:.3g}); the cell "
            f"is on another axis: set [channels.load_cell] field = \"{best}\"")


class Rosbag2Reader:
    """A rosbag2 folder (``metadata.yaml`` + sqlite3 ``.db3`` or ``.mcap`` storage; one file or
    a split recording of several, read in time order; without ``metadata.yaml`` its storage
    files are read as they are)."""

    form = "rosbag2"

    def detect(self, path: Path) -> bool:
        return path.is_dir() and ((path / "metadata.yaml").is_file() or any(
            p.suffix in _STORAGE_SUFFIXES for p in path.iterdir()))

    def files(self, path: Path) -> tuple[Path, ...]:
        return tuple(sorted(p for p in path.iterdir() if p.is_file()))

    def read(self, path: Path, ctx: ReadContext) -> RawLog:
        return _read(path, ctx, _storage_form(path), self.files(path))


class McapFileReader:
    """A bare ``.mcap`` file (ROS 2 profile)."""

    form = "mcap"

    def detect(self, path: Path) -> bool:
        return path.is_file() and path.suffix == ".mcap"

    def files(self, path: Path) -> tuple[Path, ...]:
        return (path,)

    def read(self, path: Path, ctx: ReadContext) -> RawLog:
        return _read(path, ctx, "mcap", self.files(path))


class Ros1BagReader:
    """A ROS 1 ``.bag`` (types ``sensor_msgs/JointState``, ``geometry_msgs/WrenchStamped``)."""

    form = "ros1"

    def detect(self, path: Path) -> bool:
        return path.is_file() and path.suffix == ".bag"

    def files(self, path: Path) -> tuple[Path, ...]:
        return (path,)

    def read(self, path: Path, ctx: ReadContext) -> RawLog:
        return _read(path, ctx, "ros1", self.files(path))
