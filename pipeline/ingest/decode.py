"""Decoding only the fields rigtwin uses from serialized JointState / WrenchStamped messages.

rosbags reads the bag (storage, chunks, indices, compression) and its deserializer is the
reference. Building a full message object per sample is most of the cost of a plain rosbags
loop, so messages of one *layout* (same length, same frame id, joint names and array lengths)
are decoded together: the layout is found once from the first message of the group, checked
against rosbags' deserialization of that message, and every message of the group is checked to
share the layout's fixed bytes before its stamp and doubles are read as numpy columns. A message
that does not fit is deserialized by rosbags, so the result is the same either way
(``tests/pipeline/ingest/test_decode.py`` compares the two).

Offsets follow the two wire formats: CDR (ROS 2; 4-byte encapsulation header, little endian,
fields aligned to their size relative to the end of that header, no padding for an empty
sequence) and the ROS 1 format (packed, little endian, ``header.seq`` first).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["DecodedJoints", "DecodedWrenches", "decode_joint_states", "decode_wrenches"]

_CDR_LE = b"\x00\x01"
_U32 = struct.Struct("<I")


@dataclass(frozen=True)
class _Layout:
    stamp_off: int
    signed_sec: bool
    names: tuple[str, ...]
    arrays: tuple[tuple[int, int], ...]  # (data offset, count) of position, velocity, effort
    fixed: npt.NDArray[np.bool_]
    template: npt.NDArray[np.uint8]
    length: int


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


class _Reader:
    """Walks a serialized message, applying CDR alignment (or none, for ROS 1)."""

    def __init__(self, raw: bytes, ros1: bool) -> None:
        self.raw = raw
        self.ros1 = ros1
        self.base = 0 if ros1 else 4
        self.pos = self.base
        self.fixed = np.ones(len(raw), dtype=bool)

    def align(self, size: int) -> None:
        if not self.ros1:
            rel = self.pos - self.base
            self.pos = self.base + (rel + size - 1) // size * size

    def u32(self) -> int:
        self.align(4)
        (value,) = _U32.unpack_from(self.raw, self.pos)
        self.pos += 4
        return int(value)

    def skip_varying(self, size: int) -> int:
        self.align(size)
        start = self.pos
        self.fixed[start:start + size] = False
        self.pos += size
        return start

    def string(self) -> str:
        n = self.u32()
        text = self.raw[self.pos:self.pos + n]
        self.pos += n
        return text.rstrip(b"\x00").decode("utf-8", "replace")

    def doubles(self) -> tuple[int, int]:
        n = self.u32()
        if n == 0:
            return (self.pos, 0)
        self.align(8)
        start = self.pos
        self.fixed[start:start + 8 * n] = False
        self.pos += 8 * n
        return (start, n)

    def header(self) -> int:
        if self.ros1:
            self.skip_varying(4)  # seq
        stamp = self.skip_varying(4)
        self.skip_varying(4)
        self.string()  # frame_id (part of the fixed bytes)
        return stamp


def _joint_layout(raw: bytes, ros1: bool) -> _Layout | None:
    if not ros1 and raw[:2] != _CDR_LE:
        return None
    try:
        r = _Reader(raw, ros1)
        stamp = r.header()
        names = tuple(r.string() for _ in range(r.u32()))
        arrays = (r.doubles(), r.doubles(), r.doubles())
    except (struct.error, IndexError):
        return None
    if r.pos > len(raw) or len(raw) - r.pos >= 8:
        return None
    buf = np.frombuffer(raw, dtype=np.uint8)
    return _Layout(stamp, not ros1, names, arrays, r.fixed, buf, len(raw))


def _wrench_layout(raw: bytes, ros1: bool) -> _Layout | None:
    if not ros1 and raw[:2] != _CDR_LE:
        return None
    try:
        r = _Reader(raw, ros1)
        stamp = r.header()
        r.align(8)
        start = r.pos
        r.fixed[start:start + 48] = False
        r.pos += 48
    except (struct.error, IndexError):
        return None
    if r.pos > len(raw) or len(raw) - r.pos >= 8:
        return None
    buf = np.frombuffer(raw, dtype=np.uint8)
    return _Layout(stamp, not ros1, (), ((start, 3),), r.fixed, buf, len(raw))


def _column(rows: npt.NDArray[np.uint8], offset: int, dtype: str) -> npt.NDArray[Any]:
    size = np.dtype(dtype).itemsize
    return np.ascontiguousarray(rows[:, offset:offset + size]).view(dtype)[:, 0]


def _groups(raws: Sequence[bytes], layout_of: Callable[[bytes], _Layout | None],
            ) -> tuple[list[tuple[_Layout, npt.NDArray[np.intp], npt.NDArray[np.uint8]]],
                       list[int]]:
    """Messages grouped by layout (with their rows of bytes), and the indices that fit none."""
    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=len(raws))
    groups = []
    rest: list[int] = []
    for length in np.unique(lengths):
        idx = np.flatnonzero(lengths == length)
        layout = layout_of(raws[int(idx[0])])
        if layout is None:
            rest.extend(int(i) for i in idx)
            continue
        rows = np.frombuffer(b"".join([raws[int(i)] for i in idx]), dtype=np.uint8)
        rows = rows.reshape(len(idx), int(length))
        ok = np.all(rows[:, layout.fixed] == layout.template[layout.fixed], axis=1)
        rest.extend(int(i) for i in idx[~ok])
        groups.append((layout, idx[ok], rows[ok]))
    return groups, sorted(rest)


def _stamp(rows: npt.NDArray[np.uint8], layout: _Layout) -> npt.NDArray[np.int64]:
    sec = _column(rows, layout.stamp_off, "<i4" if layout.signed_sec else "<u4")
    nsec = _column(rows, layout.stamp_off + 4, "<u4")
    return sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64)


def decode_joint_states(raws: Sequence[bytes], *, ros1: bool, joint: str,
                        deserialize: Callable[[bytes], Any], bulk: bool = True) -> DecodedJoints:
    """Decode JointState messages, picking the joint named ``joint`` (or the only one)."""
    n = len(raws)
    stamp = np.zeros(n, dtype=np.int64)
    pos, vel, eff = (np.full(n, np.nan) for _ in range(3))
    names: set[tuple[str, ...]] = set()
    done = 0

    def pick(names_: Sequence[str]) -> int | None:
        if joint in names_:
            return list(names_).index(joint)
        return 0 if len(names_) == 1 else None

    groups, rest = _groups(raws, lambda raw: _joint_layout(raw, ros1)) if bulk else ([], list(
        range(n)))
    for layout, idx, rows in groups:
        j = pick(layout.names)
        names.add(layout.names)
        reference = deserialize(raws[idx[0]]) if len(idx) else None
        if j is None or reference is None:
            rest.extend(int(i) for i in idx)
            continue
        stamp[idx] = _stamp(rows, layout)
        for target, (offset, count) in zip((pos, vel, eff), layout.arrays, strict=True):
            if j < count:
                target[idx] = _column(rows, offset + 8 * j, "<f8")
        if not _same_joint(reference, j, stamp[idx[0]], pos[idx[0]], vel[idx[0]], eff[idx[0]]):
            rest.extend(int(i) for i in idx)  # the layout guess was wrong: use rosbags
            continue
        done += len(idx)
    for i in sorted(set(rest)):
        msg = deserialize(raws[i])
        names.add(tuple(msg.name))
        j = pick(tuple(msg.name))
        stamp[i] = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        if j is None:
            pos[i] = np.nan
            continue
        for target, values in zip((pos, vel, eff), (msg.position, msg.velocity, msg.effort),
                                  strict=True):
            target[i] = values[j] if j < len(values) else np.nan
    return DecodedJoints(stamp_ns=stamp, position=pos, velocity=vel, effort=eff,
                         names=tuple(sorted(names)), bulk=done)


def _same_joint(msg: Any, j: int, stamp: int, p: float, v: float, e: float) -> bool:
    want_stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    got = (p, v, e)
    for value, values in zip(got, (msg.position, msg.velocity, msg.effort), strict=True):
        expected = values[j] if j < len(values) else np.nan
        if not (value == expected or (np.isnan(value) and np.isnan(expected))):
            return False
    return stamp == want_stamp


def decode_wrenches(raws: Sequence[bytes], *, ros1: bool,
                    deserialize: Callable[[bytes], Any], bulk: bool = True) -> DecodedWrenches:
    """Decode WrenchStamped messages: stamp [ns] and ``wrench.force.x`` [N]."""
    n = len(raws)
    stamp = np.zeros(n, dtype=np.int64)
    force = np.full(n, np.nan)
    done = 0
    groups, rest = _groups(raws, lambda raw: _wrench_layout(raw, ros1)) if bulk else ([], list(
        range(n)))
    for layout, idx, rows in groups:
        if not len(idx):
            continue
        stamp[idx] = _stamp(rows, layout)
        force[idx] = _column(rows, layout.arrays[0][0], "<f8")
        ref = deserialize(raws[idx[0]])
        want = int(ref.header.stamp.sec) * 1_000_000_000 + int(ref.header.stamp.nanosec)
        fx = float(ref.wrench.force.x)
        if stamp[idx[0]] != want or not (force[idx[0]] == fx or np.isnan(fx)):
            rest.extend(int(i) for i in idx)
            continue
        done += len(idx)
    for i in sorted(set(rest)):
        msg = deserialize(raws[i])
        stamp[i] = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        force[i] = float(msg.wrench.force.x)
    return DecodedWrenches(stamp_ns=stamp, force_x=force, bulk=done)
