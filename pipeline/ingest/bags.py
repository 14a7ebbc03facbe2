"""Readers of the bag forms of docs/logs.md: rosbag2 folders (sqlite3, MCAP), bare ``.mcap``, ROS 1.

Bags are opened with rosbags' ``AnyReader`` (storage plugins, indices, compression) and the
typestore of the bag's own message definitions (``Stores.ROS2_HUMBLE`` / ``ROS1_NOETIC`` where a
bag has none). ``header.stamp`` is the sample time; the receive time stands in only where a
stamp is zero (counted in the log's notes).

rosbags opens a sqlite3 storage file ``immutable``, which skips whatever a recorder left in a
``-wal`` (or rollback ``-journal``) file beside it. rigtwin never loses those messages silently:
such a bag is copied into a temporary folder and opened there once with sqlite's normal rules,
which replays (or rolls back) the journal into the copy, then the copy is read. The input files
are only ever read.
"""

from __future__ import annotations

import shutil
import sqlite3
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

from rigtwin.pipeline.ingest.base import (
    JointSamples,
    LogRefusedError,
    RawLog,
    ReadContext,
    WrenchSamples,
)
from rigtwin.pipeline.ingest.decode import decode_joint_states, decode_wrenches

__all__ = ["McapFileReader", "Ros1BagReader", "Rosbag2Reader"]

_JOINT_TYPES = {"sensor_msgs/msg/JointState", "sensor_msgs/JointState"}
_WRENCH_TYPES = {"geometry_msgs/msg/WrenchStamped", "geometry_msgs/WrenchStamped"}
_JOINT_NAMES = {"robot": "robot_joint", "environment": "environment_joint"}
_JOURNALS = ("-wal", "-journal")


def _storage_files(folder: Path) -> list[Path]:
    try:
        meta = YAML(typ="safe").load((folder / "metadata.yaml").read_text())
        info = meta["rosbag2_bagfile_information"]
        return [folder / Path(p).name for p in info["relative_file_paths"]]
    except Exception:  # a broken metadata.yaml is reported by the reader itself
        return sorted(p for p in folder.iterdir() if p.suffix in (".db3", ".mcap", ".zstd"))


@contextmanager
def _replayed(folder: Path) -> Iterator[tuple[Path, list[str]]]:
    """``folder`` itself, or a temporary copy with leftover sqlite journals replayed."""
    journals = [Path(f"{db}{suffix}") for db in _storage_files(folder) if db.suffix == ".db3"
                for suffix in _JOURNALS if Path(f"{db}{suffix}").exists()]
    journals = [j for j in journals if j.stat().st_size > 0]
    if not journals:
        yield folder, []
        return
    with tempfile.TemporaryDirectory(prefix="rigtwin-wal-") as tmp:
        copy = Path(tmp) / folder.name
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
    if form == "ros1":
        return "re-copy the bag from the rig PC, or run `rosbag reindex` on a copy"
    return "re-copy the bag from the rig PC, or run `ros2 bag reindex` on a copy of the folder"


def _read(path: Path, ctx: ReadContext, form: str, files: tuple[Path, ...]) -> RawLog:
    where = str(path)
    problems: list[str] = []
    notes: dict[str, Any] = {}
    ros1 = form == "ros1"
    default = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    with _replayed(path) if form.startswith("rosbag2") else _plain(path) as (target, journals):
        if journals:
            notes["sqlite_journal_replayed"] = journals
        try:
            reader = AnyReader([target], default_typestore=default)
            reader.open()
        except Exception as err:
            raise LogRefusedError(where, [f"cannot open the bag ({type(err).__name__}: {err}); it "
                                      f"is truncated or corrupt: {_remedy(form)}"]) from err
        try:
            raw = _collect(reader, ctx, where, problems, notes, form)
        finally:
            reader.close()
    if problems:
        raise LogRefusedError(where, problems)
    return _to_raw(raw, form, files, notes, problems, where)


@contextmanager
def _plain(path: Path) -> Iterator[tuple[Path, list[str]]]:
    yield path, []


def _collect(reader: AnyReader, ctx: ReadContext, where: str, problems: list[str],
             notes: dict[str, Any], form: str) -> dict[str, Any]:
    by_topic: dict[str, list[Any]] = {}
    for conn in reader.connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    out: dict[str, Any] = {}
    ros1 = form == "ros1"
    for stream, expected in (("robot", _JOINT_TYPES), ("environment", _JOINT_TYPES),
                             ("load_cell", _WRENCH_TYPES)):
        topic = ctx.topics[stream]
        conns = by_topic.get(topic)
        if not conns:
            found = ", ".join(f"{t} ({c[0].msgtype})" for t, c in sorted(by_topic.items()))
            problems.append(f"topic {topic!r} ({stream}) missing; the bag has: {found or 'none'}"
                            f"; remap it in the manifest's [topics] {stream} = \"...\"")
            continue
        types = {c.msgtype for c in conns}
        if not types <= expected:
            problems.append(f"topic {topic!r} ({stream}) has message type "
                            f"{', '.join(sorted(types))}; expected {sorted(expected)[-1]} "
                            "(docs/logs.md Form 1); point [topics] at the right topic or re-record")
            continue
        try:
            items = [(ts, raw) for _, ts, raw in reader.messages(connections=conns)]
        except Exception as err:
            problems.append(f"topic {topic!r}: reading messages failed ({type(err).__name__}: "
                            f"{err}); the bag is truncated or corrupt: {_remedy(form)}")
            continue
        declared = sum(max(c.msgcount, 0) for c in conns)
        if declared and declared != len(items):
            problems.append(f"topic {topic!r}: the bag's metadata declares {declared} messages "
                            f"but {len(items)} are present; the bag is incomplete or its "
                            f"metadata stale: {_remedy(form)}")
            continue
        if not items:
            problems.append(f"topic {topic!r} ({stream}) has no messages; re-record")
            continue
        receive = np.fromiter((t for t, _ in items), dtype=np.int64, count=len(items))
        raws = [r for _, r in items]
        msgtype = conns[0].msgtype

        def deserialize(raw: bytes, msgtype: str = msgtype) -> Any:
            return reader.deserialize(raw, msgtype)

        try:
            if stream == "load_cell":
                decoded: Any = decode_wrenches(raws, ros1=ros1, deserialize=deserialize,
                                               bulk=ctx.decode == "bulk")
            else:
                decoded = decode_joint_states(raws, ros1=ros1, joint=_JOINT_NAMES[stream],
                                              deserialize=deserialize,
                                              bulk=ctx.decode == "bulk")
        except Exception as err:
            problems.append(f"topic {topic!r}: a message cannot be decoded as {msgtype} "
                            f"({type(err).__name__}: {err}); the bag is corrupt: {_remedy(form)}")
            continue
        stamp = decoded.stamp_ns.copy()
        zero = stamp == 0
        if zero.any():
            stamp[zero] = receive[zero]
            notes.setdefault("zero_stamps", {})[topic] = int(zero.sum())
        if stream != "load_cell":
            names = [n for n in decoded.names if _JOINT_NAMES[stream] not in n]
            if names and any(len(n) != 1 for n in names):
                problems.append(f"topic {topic!r}: JointState names {list(names)} hold no "
                                f"{_JOINT_NAMES[stream]!r}; docs/logs.md wants name = "
                                f"[\"{_JOINT_NAMES[stream]}\"]")
                continue
            if names:
                notes.setdefault("joint_names", {})[topic] = [list(n) for n in names]
        out[stream] = (topic, stamp, decoded)
        notes.setdefault("bulk_decoded", {})[topic] = decoded.bulk
    return out


def _to_raw(raw: dict[str, Any], form: str, files: tuple[Path, ...], notes: dict[str, Any],
            problems: list[str], where: str) -> RawLog:
    ref = int(raw["robot"][1][0])
    streams: dict[str, Any] = {}
    for stream in ("robot", "environment"):
        topic, stamp, d = raw[stream]
        index = np.arange(len(stamp), dtype=np.int64)
        bad = ~np.isfinite(d.position)
        if bad.any():
            i = int(np.argmax(bad))
            problems.append(f"topic {topic!r}: position is not finite in {int(bad.sum())} "
                            f"messages, first message {i} (t = {(stamp[i] - ref) / 1e9:.6f} s); "
                            "the encoder reading is unusable: re-record")
            continue
        velocity = d.velocity if np.all(np.isfinite(d.velocity)) else None
        effort = d.effort if np.all(np.isfinite(d.effort)) else None
        if velocity is None:
            notes.setdefault("velocity_derived", []).append(topic)
        streams[stream] = JointSamples(source=topic, t_s=(stamp - ref) / 1e9,
                                       theta_rad=d.position, omega_rad_s=velocity,
                                       effort_nm=effort, index=index)
    topic, stamp, d = raw["load_cell"]
    if problems:
        raise LogRefusedError(where, problems)
    load_cell = WrenchSamples(source=topic, t_s=(stamp - ref) / 1e9, force_n=d.force_x,
                              missing=np.zeros(len(stamp), dtype=bool),
                              index=np.arange(len(stamp), dtype=np.int64))
    notes["stamp_reference_ns"] = ref
    return RawLog(form=form, robot=streams["robot"], environment=streams["environment"],
                  load_cell=load_cell, files=files, force_clock="shared", notes=notes)


class Rosbag2Reader:
    """A rosbag2 folder (``metadata.yaml`` + sqlite3 ``.db3`` or ``.mcap`` storage)."""

    form = "rosbag2"

    def detect(self, path: Path) -> bool:
        return path.is_dir() and (path / "metadata.yaml").is_file()

    def files(self, path: Path) -> tuple[Path, ...]:
        return tuple(sorted(p for p in path.iterdir() if p.is_file()))

    def read(self, path: Path, ctx: ReadContext) -> RawLog:
        storage = "mcap" if any(p.suffix == ".mcap" for p in path.iterdir()) else "sqlite3"
        return _read(path, ctx, f"rosbag2-{storage}", self.files(path))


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
