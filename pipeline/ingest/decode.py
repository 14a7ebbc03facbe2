"""Decoding only the fields rigtwin uses from serialized messages of any type.

rosbags reads the bag (storage, chunks, indices, compression) and its deserializer is the
reference. Building a full message object per sample is most of the cost of a plain rosbags
loop, so messages of one *layout* (same length, same frame id, joint names and array lengths)
are decoded together: the layout is found once from the first message of the group, checked
against rosbags' deserialization of that message, and every message of the group is checked to
share the layout's fixed bytes before its stamp and doubles are read as numpy columns. A message
that does not fit is deserialized by rosbags, so the result is the same either way
(``tests/pipeline/ingest/test_decode.py`` compares the two).

The layout of a message is found by walking its type's field definitions (the bag's typestore)
over its bytes (:func:`message_layout`): every number gets its offset and type under its dotted
path (``header.stamp.sec``, ``wrench.force.z``, ``position[2]``), every string its text, every
sequence its length. What fixes a layout is the bytes of the lengths and of the strings (a joint's
name decides which element is read); numbers and alignment padding may differ between messages
of one layout. Messages of one length are grouped by layout one after another, so a
``/joint_states`` whose joints come in several orders still decodes in bulk, one group per order.

Offsets follow the two wire formats: CDR (ROS 2; 4-byte encapsulation header, little endian,
fields aligned to their size relative to the end of that header, no padding for an empty
sequence) and the ROS 1 format (packed, little endian, ``header.seq`` first).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.typesys import Stores, get_typestore

__all__ = [
    "DecodedFields",
    "DecodedJoints",
    "DecodedWrenches",
    "Layout",
    "decode_fields",
    "decode_joint_states",
    "decode_wrenches",
    "has_stamp",
    "message_layout",
    "numeric_fields",
    "value_at",
]

_CDR_LE = b"\x00\x01"
_U32 = struct.Struct("<I")


_SIZES = {"bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
          "int32": 4, "uint32": 4, "int64": 8, "uint64": 8, "float32": 4, "float64": 8}
_DTYPES = {"bool": "u1", "byte": "u1", "char": "u1", "int8": "i1", "uint8": "u1",
           "int16": "<i2", "uint16": "<u2", "int32": "<i4", "uint32": "<u4", "int64": "<i8",
           "uint64": "<u8", "float32": "<f4", "float64": "<f8"}
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4
_MAX_LAYOUTS_PER_LENGTH = 64


@dataclass(frozen=True, eq=False)
class Layout:
    """Where everything is in one serialized message (and every message of its layout).

    ``numbers``: dotted path → (byte offset, numpy dtype, ROS type); ``strings``: path → text;
    ``sequences``: path → length; ``fixed``: the bytes every message of the layout shares."""

    numbers: dict[str, tuple[int, str, str]]
    strings: dict[str, str]
    sequences: dict[str, int]
    fixed: npt.NDArray[np.bool_]
    template: npt.NDArray[np.uint8]
    length: int


class _Walk:
    """Walks a serialized message along its field definitions, applying CDR alignment (or
    none, for ROS 1)."""

    def __init__(self, raw: bytes, ros1: bool, fielddefs: Mapping[str, Any]) -> None:
        self.raw = raw
        self.ros1 = ros1
        self.defs = fielddefs
        self.base = 0 if ros1 else 4
        self.pos = self.base
        self.fixed = np.zeros(len(raw), dtype=bool)
        self.numbers: dict[str, tuple[int, str, str]] = {}
        self.strings: dict[str, str] = {}
        self.sequences: dict[str, int] = {}

    def align(self, size: int) -> None:
        if not self.ros1:
            rel = self.pos - self.base
            self.pos = self.base + (rel + size - 1) // size * size

    def u32(self) -> int:
        self.align(4)
        (value,) = _U32.unpack_from(self.raw, self.pos)
        self.fixed[self.pos:self.pos + 4] = True
        self.pos += 4
        return int(value)

    def base_value(self, path: str, typ: str) -> None:
        if typ == "string":
            n = self.u32()
            text = self.raw[self.pos:self.pos + n]
            if len(text) != n:
                raise IndexError(path)
            # a frame id may change from message to message without moving anything
            if not path.endswith("frame_id"):
                self.fixed[self.pos:self.pos + n] = True
            self.pos += n
            self.strings[path] = text.rstrip(b"\x00").decode("utf-8", "replace")
            return
        size = _SIZES.get(typ)
        if size is None:
            raise KeyError(typ)  # wstring and the like: left to rosbags
        self.align(size)
        if self.pos + size > len(self.raw):
            raise IndexError(path)
        self.numbers[path] = (self.pos, _DTYPES[typ], typ)
        self.pos += size

    def node(self, path: str, node: tuple[int, Any]) -> None:
        kind, detail = node
        if kind == _BASE:
            self.base_value(path, detail[0])
        elif kind == _NAME:
            self.message(path, detail)
        elif kind == _ARRAY:
            element, count = detail
            for i in range(count):
                self.node(f"{path}[{i}]", element)
        elif kind == _SEQUENCE:
            element = detail[0]
            count = self.u32()
            if count > len(self.raw):
                raise IndexError(path)
            self.sequences[path] = count
            for i in range(count):
                self.node(f"{path}[{i}]", element)
        else:
            raise KeyError(kind)

    def message(self, path: str, msgtype: str) -> None:
        if self.ros1 and msgtype in ("builtin_interfaces/msg/Time",
                                     "builtin_interfaces/msg/Duration"):
            # ROS 1 time and duration: two 32-bit words, packed
            for part, typ in (("sec", "uint32" if msgtype.endswith("Time") else "int32"),
                              ("nanosec", "uint32")):
                self.base_value(f"{path}.{part}" if path else part, typ)
            return
        _consts, fields = self.defs[msgtype]
        for name, node in fields:
            self.node(f"{path}.{name}" if path else name, node)


def message_layout(raw: bytes, msgtype: str, fielddefs: Mapping[str, Any], *,
                   ros1: bool) -> Layout | None:
    """The layout of one serialized message (module docstring); ``None`` where it cannot be
    walked (another encoding, a type rosbags alone handles, bytes left over)."""
    if not ros1 and raw[:2] != _CDR_LE:
        return None
    walk = _Walk(raw, ros1, fielddefs)
    try:
        walk.message("", msgtype)
    except (struct.error, IndexError, KeyError, ValueError):
        return None
    # CDR pads a message to a multiple of 4 bytes; anything beyond that is not this type
    if walk.pos > len(raw) or len(raw) - walk.pos >= (1 if ros1 else 8):
        return None
    return Layout(walk.numbers, walk.strings, walk.sequences, walk.fixed,
                  np.frombuffer(raw, dtype=np.uint8), len(raw))


@dataclass(frozen=True, kw_only=True, eq=False)
class DecodedJoints:
    """Per message: stamp [ns], θ, θ̇ (NaN where absent), effort (NaN where absent)."""

    stamp_ns: npt.NDArray[np.int64]
    position: npt.NDArray[np.float64]
    velocity: npt.NDArray[np.float64]
    effort: npt.NDArray[np.float64]
    names: tuple[tuple[str, ...], ...]
    """The distinct joint-name lists seen."""
    bulk: int
    """How many messages were decoded in bulk (the rest by rosbags)."""


@dataclass(frozen=True, kw_only=True, eq=False)
class DecodedWrenches:
    stamp_ns: npt.NDArray[np.int64]
    force_x: npt.NDArray[np.float64]
    bulk: int


def _column(rows: npt.NDArray[np.uint8], offset: int, dtype: str) -> npt.NDArray[Any]:
    size = np.dtype(dtype).itemsize
    return np.ascontiguousarray(rows[:, offset:offset + size]).view(dtype)[:, 0]


def _groups(raws: Sequence[bytes], layout_of: Callable[[bytes], Layout | None],
            ) -> tuple[list[tuple[Layout, npt.NDArray[np.intp], npt.NDArray[np.uint8]]],
                       list[int]]:
    """Messages grouped by layout (with their rows of bytes), and the indices that fit none.

    Within one length, the first message not yet placed gives the next layout, until every
    message has one (or a length holds implausibly many layouts: the rest go to rosbags)."""
    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=len(raws))
    groups = []
    rest: list[int] = []
    for length in np.unique(lengths):
        idx = np.flatnonzero(lengths == length)
        rows = np.frombuffer(b"".join([raws[int(i)] for i in idx]), dtype=np.uint8)
        rows = rows.reshape(len(idx), int(length))
        for _ in range(_MAX_LAYOUTS_PER_LENGTH):
            if not len(idx):
                break
            layout = layout_of(raws[int(idx[0])])
            if layout is None:
                rest.append(int(idx[0]))
                idx, rows = idx[1:], rows[1:]
                continue
            ok = np.all(rows[:, layout.fixed] == layout.template[layout.fixed], axis=1)
            groups.append((layout, idx[ok], rows[ok]))
            idx, rows = idx[~ok], rows[~ok]
        rest.extend(int(i) for i in idx)
    return groups, sorted(rest)


@dataclass(frozen=True, kw_only=True, eq=False)
class DecodedFields:
    """Per message: ``values[path]`` as float64 (NaN where a message lacks it), the header
    stamp [ns] (``None``: the type has no ``header.stamp``), and for joint selection which
    messages did not name the joint."""

    values: dict[str, npt.NDArray[np.float64]]
    stamp_ns: npt.NDArray[np.int64] | None
    names: tuple[tuple[str, ...], ...]
    """The distinct joint-name lists seen (empty when the type has no ``name`` sequence)."""
    joint_missing: npt.NDArray[np.bool_]
    bulk: int
    """How many messages were decoded in bulk (the rest by rosbags)."""


_STAMP = ("header.stamp.sec", "header.stamp.nanosec")


def _names_of(layout: Layout, field: str) -> tuple[str, ...] | None:
    if field not in layout.sequences:
        return None
    return tuple(layout.strings.get(f"{field}[{i}]", "") for i in range(layout.sequences[field]))


def _sibling(path: str, name: str) -> str:
    return f"{path.rsplit('.', 1)[0]}.{name}" if "." in path else name


def _element(names: Sequence[str] | None, count: int, joint: str | None) -> int | None:
    """Which element of a sequence is the joint's: by name, else the only one."""
    if names is not None and joint is not None:
        return list(names).index(joint) if joint in names else None
    if names is not None:
        return 0 if len(names) == 1 else None
    return 0 if count == 1 else None


def _resolve(layout: Layout, path: str, joint: str | None,
             names_field: str) -> tuple[int, str] | bool | None:
    """``(offset, dtype)`` of ``path`` in ``layout``; ``None``: absent in this message (an empty
    sequence, a joint without that interface); ``False``: the joint is not in the message."""
    if path in layout.numbers:
        offset, dtype, _ = layout.numbers[path]
        return offset, dtype
    if path in layout.sequences:
        names = _names_of(layout, _sibling(path, names_field))
        j = _element(names, layout.sequences[path], joint)
        if j is None:
            return False if names is not None else None
        leaf = layout.numbers.get(f"{path}[{j}]")
        return None if leaf is None else (leaf[0], leaf[1])
    return None


def value_at(msg: Any, path: str, joint: str | None = None,
             names_field: str = "name") -> float | None:
    """The number at dotted ``path`` of a deserialized message (a sequence gives the joint's
    element, as :func:`decode_fields`); ``None`` where the message lacks it."""
    obj = msg
    parts = path.split(".")
    for k, part in enumerate(parts):
        index = None
        if part.endswith("]") and "[" in part:
            part, _, tail = part.partition("[")
            index = int(tail[:-1])
        parent = obj
        obj = getattr(obj, part, None)
        if obj is None:
            return None
        if index is not None:
            obj = obj[index] if index < len(obj) else None
        elif not isinstance(obj, int | float | np.generic) and hasattr(obj, "__len__") and \
                k == len(parts) - 1:
            names = getattr(parent, names_field, None)
            names_t = None if names is None else tuple(str(n) for n in names)
            j = _element(names_t, len(obj), joint)
            obj = obj[j] if j is not None and j < len(obj) else None
        if obj is None:
            return None
    return float(obj)


def _joint_named(msg: Any, path: str, joint: str | None, names_field: str) -> bool:
    parent = msg
    for part in path.split(".")[:-1]:
        parent = getattr(parent, part, None)
    names = getattr(parent, names_field, None)
    return joint is None or names is None or joint in [str(n) for n in names]


def decode_fields(raws: Sequence[bytes], *, msgtype: str, fielddefs: Mapping[str, Any],
                  ros1: bool, paths: Sequence[str], deserialize: Callable[[bytes], Any],
                  joint: str | None = None, names_field: str = "name",
                  bulk: bool = True) -> DecodedFields:
    """Decode the numbers at ``paths`` (and ``header.stamp``, where the type has one) from every
    message; a path to a sequence reads the element of ``joint`` (by the ``names_field``
    sequence beside it), or the only element. The caller has checked that the paths exist."""
    n = len(raws)
    values = {path: np.full(n, np.nan) for path in paths}
    stamped = has_stamp(msgtype, fielddefs)
    stamp = np.zeros(n, dtype=np.int64) if stamped else None
    missing = np.zeros(n, dtype=bool)
    names: set[tuple[str, ...]] = set()
    done = 0
    groups, rest = _groups(raws, lambda raw: message_layout(raw, msgtype, fielddefs, ros1=ros1)
                           ) if bulk else ([], list(range(n)))
    for layout, idx, rows in groups:
        if not len(idx):
            continue
        first = deserialize(raws[int(idx[0])])
        for field in {_sibling(p, names_field) for p in paths}:
            if (seen := _names_of(layout, field)) is not None:
                names.add(seen)
        good = True
        for path in paths:
            where = _resolve(layout, path, joint, names_field)
            if where is False:
                missing[idx] = True
                continue
            if where is None or where is True:
                got = math.nan
            else:
                offset, dtype = where
                values[path][idx] = _column(rows, offset, dtype).astype(np.float64)
                got = float(values[path][idx[0]])
            want = value_at(first, path, joint, names_field)
            want = math.nan if want is None else want
            if not (got == want or (math.isnan(got) and math.isnan(want))):
                good = False
        if stamp is not None:
            sec_at, sec_type, _ = layout.numbers[_STAMP[0]]
            nsec_at, _, _ = layout.numbers[_STAMP[1]]
            stamp[idx] = (_column(rows, sec_at, sec_type).astype(np.int64) * 1_000_000_000
                          + _column(rows, nsec_at, "<u4").astype(np.int64))
            good &= int(stamp[idx[0]]) == _stamp_of(first)
        if not good:  # the layout guess was wrong: use rosbags
            missing[idx] = False
            rest.extend(int(i) for i in idx)
            continue
        done += len(idx)
    for i in sorted(set(rest)):
        msg = deserialize(raws[i])
        for field in {_sibling(p, names_field) for p in paths}:
            parent = msg
            for part in field.split(".")[:-1]:
                parent = getattr(parent, part, None)
            seq = getattr(parent, field.rsplit(".", 1)[-1], None)
            if seq is not None and not isinstance(seq, str | bytes | np.ndarray):
                names.add(tuple(str(x) for x in seq))
        for path in paths:
            if not _joint_named(msg, path, joint, names_field):
                missing[i] = True
                continue
            value = value_at(msg, path, joint, names_field)
            values[path][i] = math.nan if value is None else value
        if stamp is not None:
            stamp[i] = _stamp_of(msg)
    return DecodedFields(values=values, stamp_ns=stamp, names=tuple(sorted(names)),
                         joint_missing=missing, bulk=done)


def _stamp_of(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def has_stamp(msgtype: str, fielddefs: Mapping[str, Any]) -> bool:
    """Whether ``msgtype`` has a ``std_msgs/Header`` ``header`` (so a ``header.stamp``)."""
    fields = dict(fielddefs[msgtype][1])
    header = fields.get("header")
    return header is not None and header[0] == _NAME and header[1] in (
        "std_msgs/msg/Header", "std_msgs/Header")


def numeric_fields(msgtype: str, fielddefs: Mapping[str, Any], *,
                   prefix: str = "") -> dict[str, str]:
    """Every number a message of ``msgtype`` holds, by dotted path → ROS type (a sequence of
    numbers as ``"float64[]"``, a fixed array ``"float64[9]"``; nested messages walked)."""
    out: dict[str, str] = {}
    if msgtype in ("builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration") and \
            msgtype not in fielddefs:
        return {f"{prefix}sec": "int32", f"{prefix}nanosec": "uint32"}
    for name, (kind, detail) in fielddefs[msgtype][1]:
        path = f"{prefix}{name}"
        if kind == _BASE and detail[0] in _SIZES:
            out[path] = detail[0]
        elif kind == _NAME:
            out.update(numeric_fields(detail, fielddefs, prefix=f"{path}."))
        elif kind in (_ARRAY, _SEQUENCE) and detail[0][0] == _BASE and detail[0][1][0] in _SIZES:
            out[path] = f"{detail[0][1][0]}[{detail[1] if kind == _ARRAY else ''}]"
    return out


def decode_joint_states(raws: Sequence[bytes], *, ros1: bool, joint: str,
                        deserialize: Callable[[bytes], Any], bulk: bool = True) -> DecodedJoints:
    """Decode ``sensor_msgs/JointState`` messages, picking the joint named ``joint`` (or the only
    one): :func:`decode_fields` with the standard definitions."""
    got = decode_fields(raws, msgtype="sensor_msgs/msg/JointState", fielddefs=_standard(ros1),
                        ros1=ros1, paths=("position", "velocity", "effort"),
                        deserialize=deserialize, joint=joint, bulk=bulk)
    assert got.stamp_ns is not None
    return DecodedJoints(stamp_ns=got.stamp_ns, position=got.values["position"],
                         velocity=got.values["velocity"], effort=got.values["effort"],
                         names=got.names, bulk=got.bulk)


def decode_wrenches(raws: Sequence[bytes], *, ros1: bool,
                    deserialize: Callable[[bytes], Any], bulk: bool = True) -> DecodedWrenches:
    """Decode ``geometry_msgs/WrenchStamped`` messages: stamp [ns] and ``wrench.force.x`` [N]."""
    got = decode_fields(raws, msgtype="geometry_msgs/msg/WrenchStamped",
                        fielddefs=_standard(ros1), ros1=ros1, paths=("wrench.force.x",),
                        deserialize=deserialize, bulk=bulk)
    assert got.stamp_ns is not None
    return DecodedWrenches(stamp_ns=got.stamp_ns, force_x=got.values["wrench.force.x"],
                           bulk=got.bulk)


def _standard(ros1: bool) -> Mapping[str, Any]:
    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE).fielddefs
