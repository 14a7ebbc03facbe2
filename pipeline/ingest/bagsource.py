"""Opening a bag's storage for reading, whatever wrote it (docs/logs.md, "How bags are read").

A :class:`BagSource` lists a bag's topics (:class:`Topic`: name, type, message count), yields
the raw messages of the topics asked for in storage order, and deserializes one message. It is
opened on the storage itself, never through what ``metadata.yaml`` says about it:

- **sqlite3** (``.db3``) and **ROS 1** (``.bag``) through rosbags' storage readers, each storage
  file on its own. ``metadata.yaml`` is read only for what the storage cannot say (which files
  belong to the recording, the compression mode, the message counts it declares): its QoS
  profiles, type hashes and version are not compared with the storage's, so a folder whose
  metadata was written by another distribution (QoS as a YAML string or a list, Foxy to Jazzy)
  or re-indexed reads like any other.
- **MCAP** through the official ``mcap`` package's record stream, which reads every layout the
  MCAP specification allows (no summary, no message indexes, channels and schemas only where
  first used, chunk indexes only): the summary is never needed. A file that ends before its
  footer (a recorder killed) is read up to its last intact record, and the source says so
  (:attr:`BagSource.recovered`); a record that is damaged before the end of the file is a
  corrupt file.

Message definitions: each topic's own (a schema, the connection's definition), on top of the
default typestore and ``[types]`` definitions for types a bag carries none of. A topic whose
definition cannot be parsed (a service's ``.srv`` text, an unknown schema encoding, no
definition at all) is listed in :attr:`BagSource.unreadable` with the reason and is otherwise
left out; only if the rig needs that topic does the ingest refuse the log.
"""

from __future__ import annotations

import os
import shutil
import struct
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from rosbags.interfaces import MessageDefinitionFormat
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from rigtwin.pipeline.storage.atomic import scratch_dir, scratch_prefix

__all__ = ["BagSource", "BagSourceError", "Topic", "open_source"]

_IDL_SEP = "=" * 80 + "\n"
_NAME = 2


class BagSourceError(Exception):
    """The storage cannot be read. ``cause`` says why in words a user can act on; ``kind`` is
    ``"corrupt"`` (damaged or truncated bytes) or ``"unsupported"`` (a valid file in a profile,
    encoding or version rigtwin does not read)."""

    def __init__(self, cause: str, *, kind: str = "corrupt") -> None:
        super().__init__(cause)
        self.cause = cause
        self.kind = kind


@dataclass(kw_only=True, eq=False)
class Topic:
    """One topic of a bag: name, message type, how many messages the bag holds of it (``-1``:
    not known before reading) and the storage's own handles of it."""

    topic: str
    msgtype: str
    msgcount: int
    encoding: str = "cdr"
    handles: list[tuple[int, Any]] = field(default_factory=list)
    """(storage file number, the storage reader's connection or MCAP channel id)."""


@dataclass(kw_only=True, eq=False)
class BagSource:
    """An open bag (module docstring). Close it with :meth:`close` (or use ``with``)."""

    connections: list[Topic]
    typestore: Typestore
    unreadable: dict[str, str]
    """Topic → why its definition cannot be used (the topic is not in :attr:`connections`)."""
    empty: list[Topic]
    """Topics the bag declares that hold no message (not in :attr:`connections`)."""
    reader: str
    """Which reader read the storage, and why (for the log's notes)."""
    recovered: dict[str, Any] | None = None
    """For an MCAP that ends before its footer: what was read and what was lost."""
    _stack: ExitStack = field(default_factory=ExitStack)
    _iter: Any = None
    _ros1: bool = False
    _decompress: Any = None

    @property
    def ros1(self) -> bool:
        """Whether the messages are in the ROS 1 wire format (else CDR)."""
        return self._ros1

    def messages(self, connections: Sequence[Topic]) -> Iterator[tuple[Topic, int, bytes]]:
        """``(topic, receive time [ns], raw bytes)`` of ``connections``, in storage order."""
        yield from self._iter(connections)

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """One message as rosbags' object of ``msgtype``."""
        if self._ros1:
            return self.typestore.deserialize_ros1(raw, msgtype)
        return self.typestore.deserialize_cdr(raw, msgtype)

    def close(self) -> None:
        self._stack.close()

    def __enter__(self) -> BagSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _parse_definition(fmt: str, text: str, msgtype: str) -> dict[str, Any]:
    """The field definitions a connection's definition text gives (raises where unparseable)."""
    if fmt == "idl":
        typs: dict[str, Any] = {}
        if text.startswith(f"{_IDL_SEP}IDL: "):
            for block in text.split(_IDL_SEP)[1:]:
                _hdr, idl = block.split("\n", 1)
                typs.update(get_types_from_idl(idl))
        else:
            typs.update(get_types_from_idl(text))
        return typs
    return dict(get_types_from_msg(text, msgtype))


def _complete(msgtype: str, defs: dict[str, Any], seen: set[str] | None = None) -> str | None:
    """The first type ``msgtype`` needs that ``defs`` lacks (``None``: all present)."""
    seen = set() if seen is None else seen
    if msgtype in seen:
        return None
    seen.add(msgtype)
    if msgtype not in defs:
        return msgtype
    for _name, node in defs[msgtype][1]:
        kind, detail = node
        inner = detail[0] if kind in (3, 4) else node
        if inner[0] == _NAME and (missing := _complete(inner[1], defs, seen)):
            return missing
    return None


def _build_typestore(default: Typestore, topics: list[tuple[Topic, str, str]],
                     unreadable: dict[str, str]) -> tuple[Typestore, list[Topic]]:
    """The typestore of the default types plus every parseable definition the bag carries, and
    the topics whose type it then fully defines (the rest go to ``unreadable``)."""
    defs: dict[str, Any] = dict(default.fielddefs)
    parsed: dict[str, dict[str, Any]] = {}
    for topic, fmt, text in topics:
        if fmt in ("", "none") or not text.strip():
            continue
        if fmt not in ("msg", "idl"):
            unreadable[topic.topic] = f"its schema encoding {fmt!r} is not a ROS message " \
                                      "definition"
            continue
        try:
            parsed[topic.topic] = _parse_definition(fmt, text, topic.msgtype)
        except Exception as err:  # rosbags' parser raises several kinds
            first = text.strip().splitlines()[0] if text.strip() else ""
            why = "a service definition (.srv text: request --- response)" if "\n---" in \
                f"\n{text}" else f"{type(err).__name__}: {err}"
            unreadable[topic.topic] = f"its definition of {topic.msgtype} cannot be parsed " \
                                      f"({why}; starts {first[:40]!r})"
    for typs in parsed.values():
        defs.update(typs)
    store = get_typestore(Stores.EMPTY)
    readable = []
    ok_defs: dict[str, Any] = {}
    for topic, _fmt, _text in topics:
        if topic.topic in unreadable:
            continue
        missing = _complete(topic.msgtype, defs)
        if missing is not None:
            what = "its type" if missing == topic.msgtype else f"{missing}, which it uses,"
            unreadable[topic.topic] = (f"the bag carries no definition of {topic.msgtype} and "
                                       f"{what} is not a standard type; add its .msg file to "
                                       "[types] definitions")
            continue
        readable.append(topic)
        _closure(topic.msgtype, defs, ok_defs)
    store.register(ok_defs)
    return store, readable


def _closure(msgtype: str, defs: dict[str, Any], into: dict[str, Any]) -> None:
    if msgtype in into:
        return
    into[msgtype] = defs[msgtype]
    for _name, node in defs[msgtype][1]:
        kind, detail = node
        inner = detail[0] if kind in (3, 4) else node
        if inner[0] == _NAME:
            _closure(inner[1], defs, into)


# ------------------------------------------------------------------------ rosbags storage

def _rosbags_source(paths: list[Path], default: Typestore, *, ros1: bool,
                    declared: dict[str, int] | None, decompress: Any) -> BagSource:
    from rosbags.rosbag1 import Reader as Reader1
    from rosbags.rosbag2 import Reader as Reader2

    stack = ExitStack()
    readers = []
    try:
        for path in paths:
            reader = Reader1(path) if ros1 else Reader2(path)
            reader.open()
            stack.callback(reader.close)
            readers.append(reader)
    except Exception as err:
        stack.close()
        raise BagSourceError(_rosbags_cause(err), kind=_kind(err)) from err
    by_topic: dict[tuple[str, str], Topic] = {}
    stored: dict[tuple[str, str], int] = {}
    texts: dict[tuple[str, str], tuple[str, str]] = {}
    for k, reader in enumerate(readers):
        for conn in reader.connections:
            key = (conn.topic, conn.msgtype)
            topic = by_topic.setdefault(key, Topic(topic=conn.topic, msgtype=conn.msgtype,
                                                   msgcount=0))
            topic.msgcount += max(int(conn.msgcount), 0)
            stored[key] = stored.get(key, 0) + max(int(conn.msgcount), 0)
            topic.handles.append((k, conn))
            fmt = {MessageDefinitionFormat.MSG: "msg", MessageDefinitionFormat.IDL: "idl"}.get(
                conn.msgdef.format, "")
            if fmt and key not in texts:
                texts[key] = (fmt, conn.msgdef.data)
    if declared is not None:
        for topic in by_topic.values():
            if topic.topic in declared:
                topic.msgcount = declared[topic.topic]
    unreadable: dict[str, str] = {}
    for key, topic in list(by_topic.items()):
        fmt = getattr(topic.handles[0][1].ext, "serialization_format", "cdr") if not ros1 \
            else "ros1"
        if fmt not in ("cdr", "ros1"):
            unreadable[topic.topic] = (f"its serialization format is {fmt!r}; rigtwin reads "
                                       "CDR (ROS 2's default)")
            del by_topic[key]
    listed = [(t, *texts.get(key, ("", ""))) for key, t in by_topic.items()]
    store, readable = _build_typestore(default, listed, unreadable)
    empty = [t for t in readable if t.msgcount == 0 and not stored[(t.topic, t.msgtype)]]
    readable = [t for t in readable if t not in empty]

    def iterate(conns: Sequence[Topic]) -> Iterator[tuple[Topic, int, bytes]]:
        for k, reader in enumerate(readers):
            mine = {id(c): t for t in conns for (j, c) in t.handles if j == k}
            wanted = [c for t in conns for (j, c) in t.handles if j == k]
            if not wanted:
                continue
            for conn, ts, raw in reader.messages(connections=wanted):
                yield mine[id(conn)], ts, raw if decompress is None else decompress(raw)

    form = "rosbag1" if ros1 else "rosbag2 sqlite3"
    return BagSource(connections=readable, typestore=store, unreadable=unreadable, empty=empty,
                     reader=f"rosbags ({form} storage read directly; metadata.yaml used only "
                            "for the file list, compression and message counts)",
                     _stack=stack, _iter=iterate, _ros1=ros1)


def _rosbags_cause(err: Exception) -> str:
    return f"{type(err).__name__}: {err}"


def _kind(err: Exception) -> str:
    text = str(err).lower()
    return "unsupported" if any(w in text for w in ("not supported", "version", "unsupported",
                                                    "profile", "serialization")) else "corrupt"


# ------------------------------------------------------------------------------- MCAP

@dataclass(kw_only=True, eq=False)
class _McapFile:
    path: Path
    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    end: int = 0
    """Where the last intact record ends (the file's length when it is complete)."""
    footer: bool = False
    profile: str = ""
    chunks: int = 0


_U16 = struct.Struct("<H")
_U64 = struct.Struct("<Q")
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x03, 0x04, 0x05


def _chunk_data(chunk: Any) -> bytes:
    """A chunk's records, decompressed and checked against its CRC (where one is written)."""
    import zlib

    if chunk.compression == "zstd":
        import zstandard

        data: bytes = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise BagSourceError(f"a chunk is compressed with {chunk.compression!r}, which the MCAP "
                             "specification does not name", kind="unsupported")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError(f"the chunk's checksum (CRC-32) does not match: written "
                         f"{chunk.uncompressed_crc}, computed {zlib.crc32(data)}")
    return data


_OP_HEADER, _OP_FOOTER, _OP_CHUNK = 0x01, 0x02, 0x06
_MAGIC = b"\x89MCAP0\r\n"


def _parsed(opcode: int, body: bytes) -> Any:
    """A record the reader needs in full (header, schema, channel, chunk), by the mcap
    package's own parsers."""
    from io import BytesIO

    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Chunk, Header, Schema

    kind: dict[int, Any] = {_OP_HEADER: Header, _OP_SCHEMA: Schema, _OP_CHANNEL: Channel,
                            _OP_CHUNK: Chunk}
    return kind[opcode].read(ReadDataStream(BytesIO(body)))


def _messages_in(data: bytes, wanted: set[int] | None,
                 ) -> Iterator[tuple[str, Any, int, bytes | None]]:
    """The records of a run of bytes (a chunk's, or a file's between chunks): a message's
    header alone is parsed, its bytes copied only where its channel is ``wanted``."""
    pos, n = 0, len(data)
    while pos + 9 <= n:
        opcode = data[pos]
        (length,) = _U64.unpack_from(data, pos + 1)
        body, end = pos + 9, pos + 9 + length
        if end > n:
            raise ValueError("a record overruns its chunk")
        if opcode == _OP_MESSAGE:
            (cid,) = _U16.unpack_from(data, body)
            if wanted is None:
                yield "message", cid, 0, None
            elif cid in wanted:
                (log_time,) = _U64.unpack_from(data, body + 6)
                yield "message", cid, log_time, data[body + 22:end]
        elif opcode in (_OP_SCHEMA, _OP_CHANNEL):
            yield ("schema" if opcode == _OP_SCHEMA else "channel"), _parsed(
                opcode, data[body:end]), 0, None
        pos = end


def _events(handle: BinaryIO, wanted: set[int] | None,
            positions: list[int]) -> Iterator[tuple[str, Any, int, bytes | None]]:
    """The file's records as ``(kind, record or channel id, log time, message bytes)``, read
    in order from the magic to the footer; indexes, statistics and attachments are skipped
    unread (nothing is looked up in them). A chunk is read, decompressed and checked whole
    before its messages are given. ``positions[0]`` is kept at the end of the last record read
    whole; a record cut off by the end of the file raises :class:`EOFError`."""
    if handle.read(8) != _MAGIC:
        raise ValueError("no MCAP magic at the start")
    positions[0] = 8
    while True:
        head = handle.read(9)
        if len(head) < 9:
            if not head:
                raise EOFError("the file ends before its footer")
            raise EOFError("the file ends inside a record")
        opcode = head[0]
        (length,) = _U64.unpack_from(head, 1)
        if opcode in (_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK):
            body = handle.read(length)
            if len(body) < length:
                raise EOFError("the file ends inside a record")
            if opcode == _OP_CHUNK:
                chunk = _parsed(opcode, body)
                yield from _messages_in(_chunk_data(chunk), wanted)
                yield "chunk", chunk, 0, None
            elif opcode == _OP_MESSAGE:
                yield from _messages_in(head + body, wanted)
            elif opcode == _OP_FOOTER:
                positions[0] = handle.tell()
                yield "footer", None, 0, None
                return
            else:
                yield ("header" if opcode == _OP_HEADER else "schema" if opcode == _OP_SCHEMA
                       else "channel"), _parsed(opcode, body), 0, None
        else:
            here = handle.tell()
            if here + length > os.fstat(handle.fileno()).st_size:
                raise EOFError("the file ends inside a record")
            handle.seek(length, os.SEEK_CUR)
        positions[0] = handle.tell()


def _scan_mcap(path: Path) -> _McapFile:
    """Every schema, channel and message count of one MCAP, read record by record."""
    info = _McapFile(path=path)
    size = path.stat().st_size
    with open(path, "rb") as handle:
        magic = handle.read(8)
        if magic != b"\x89MCAP0\r\n":
            raise BagSourceError("it does not start with the MCAP magic bytes (not an MCAP "
                                 "file, or damaged at its start)")
        handle.seek(0)
        positions = [0]
        counts: dict[int, int] = {}
        events = _events(handle, None, positions)
        while True:
            try:
                kind, item, _, _ = next(events)
            except StopIteration:
                break
            except BagSourceError:
                raise
            except Exception as err:
                info.end = positions[0]
                _damage(info, path, size, err)
                info.counts = counts
                return info
            if kind == "message":
                counts[item] = counts.get(item, 0) + 1
                continue
            if kind == "header":
                info.profile = item.profile
            elif kind == "schema":
                info.schemas[item.id] = item
            elif kind == "channel":
                info.channels[item.id] = item
            elif kind == "chunk":
                info.chunks += 1
            elif kind == "footer":
                info.footer = True
        info.counts = counts
        info.end = info.end or positions[0]
    return info


def _damage(info: _McapFile, path: Path, size: int, err: Exception) -> None:
    """Decide whether the bytes after the last intact record are a cut-off end (recoverable)
    or damage inside the file (raise)."""
    with open(path, "rb") as handle:
        handle.seek(info.end)
        head = handle.read(9)
    if len(head) == 9:
        (length,) = struct.unpack_from("<Q", head, 1)
        if info.end + 9 + length <= size:
            raise BagSourceError(f"a record at byte {info.end} is damaged ({type(err).__name__}"
                                 f": {err}); the file is corrupt") from err


def _mcap_source(paths: list[Path], default: Typestore) -> BagSource:
    files = [_scan_mcap(p) for p in paths]
    for info in files:
        if info.profile not in ("", "ros2", "ros1"):
            raise BagSourceError(f"its MCAP profile is {info.profile!r}; rigtwin reads the "
                                 "ros2 (and ros1) profile: re-record through rosbag2, or "
                                 "convert the file", kind="unsupported")
    by_topic: dict[tuple[str, str], Topic] = {}
    listed: dict[tuple[str, str], tuple[str, str]] = {}
    unreadable: dict[str, str] = {}
    encodings: set[str] = set()
    for k, info in enumerate(files):
        for cid, channel in sorted(info.channels.items()):
            schema = info.schemas.get(channel.schema_id)
            msgtype = schema.name if schema is not None else ""
            if channel.message_encoding not in ("cdr", "ros1"):
                unreadable[channel.topic] = (f"its message encoding is "
                                             f"{channel.message_encoding!r}, not CDR")
                continue
            if schema is None:
                unreadable[channel.topic] = ("it has no schema (schemaless channel): the "
                                             "message type is unknown")
                continue
            if channel.message_encoding == "ros1" and msgtype.count("/") == 1:
                msgtype = msgtype.replace("/", "/msg/")  # ROS 1's pkg/Name, as rosbags names it
            key = (channel.topic, msgtype)
            topic = by_topic.setdefault(key, Topic(topic=channel.topic, msgtype=msgtype,
                                                   msgcount=0,
                                                   encoding=channel.message_encoding))
            topic.msgcount += info.counts.get(cid, 0)
            topic.handles.append((k, cid))
            encodings.add(channel.message_encoding)
            fmt = {"ros2msg": "msg", "ros1msg": "msg", "ros2idl": "idl"}.get(schema.encoding,
                                                                             schema.encoding)
            if key not in listed:
                listed[key] = (fmt or "unknown", schema.data.decode("utf-8", "replace"))
    if len(encodings) > 1:
        raise BagSourceError("its channels mix the CDR and ROS 1 encodings",
                             kind="unsupported")
    ros1 = encodings == {"ros1"}
    if ros1:  # ROS 1's standard types, and the [types] definitions given
        humble = get_typestore(Stores.ROS2_HUMBLE).fielddefs
        extra = {k: v for k, v in default.fielddefs.items() if k not in humble}
        default = get_typestore(Stores.ROS1_NOETIC)
        default.register(extra)
    store, readable = _build_typestore(default, [(t, *listed[k]) for k, t in by_topic.items()],
                                       unreadable)
    empty = [t for t in readable if t.msgcount == 0]
    readable = [t for t in readable if t.msgcount > 0]

    def iterate(conns: Sequence[Topic]) -> Iterator[tuple[Topic, int, bytes]]:
        for k, info in enumerate(files):
            mine = {cid: t for t in conns for (j, cid) in t.handles if j == k}
            if not mine:
                continue
            with open(info.path, "rb") as handle:
                positions = [0]
                events = _events(handle, set(mine), positions)
                while True:
                    try:
                        _kind, cid, log_time, data = next(events)
                    except StopIteration:
                        break
                    except Exception:
                        if info.footer:
                            raise
                        break  # the cut-off end the scan found: what was before is all
                    if data is not None:
                        # a chunk is read and checked whole before its messages are given
                        yield mine[cid], log_time, data

    lost = [(info, info.path.stat().st_size - info.end) for info in files if not info.footer]
    recovered = None
    for info, n in lost:
        if not info.counts:
            raise BagSourceError(f"{info.path.name} ends before its footer ({n} bytes after "
                                 f"byte {info.end} cut off) and no intact chunk holds a message:"
                                 " nothing to recover; the file is truncated")
    if lost:
        recovered = {"files": [info.path.name for info, _ in lost],
                     "bytes_lost": int(sum(n for _, n in lost)),
                     "chunks_read": int(sum(info.chunks for info, _ in lost)),
                     "messages_read": int(sum(sum(info.counts.values()) for info, _ in lost))}
    return BagSource(connections=readable, typestore=store, unreadable=unreadable, empty=empty,
                     reader="mcap (the official MCAP package, record by record: reads files "
                            "without a summary, message indexes or repeated channels and "
                            "schemas, and a file cut off before its footer)",
                     recovered=recovered, _iter=iterate, _ros1=ros1)


# --------------------------------------------------------------------------- dispatch

def _zstd_decompressor() -> Any:
    import importlib

    try:
        return importlib.import_module("compression.zstd")
    except ImportError:
        return importlib.import_module("backports.zstd")


def open_source(paths: list[Path], default: Typestore, *, ros1: bool = False,
                declared: dict[str, int] | None = None, compression: str = "") -> BagSource:
    """Open the storage files ``paths`` of one bag (module docstring).

    ``declared``: per topic, the message count ``metadata.yaml`` states; ``compression``:
    its ``compression_mode`` (``"file"``: each storage file is zstd-compressed whole, and is
    decompressed into a scratch folder first; ``"message"``: each message is)."""
    stack = ExitStack()
    zstd = _zstd_decompressor() if compression in ("file", "message") or any(
        p.suffix == ".zstd" for p in paths) else None
    if zstd is not None and (compression == "file" or any(p.suffix == ".zstd" for p in paths)):
        tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix=scratch_prefix("zstd"),
                                                              dir=scratch_dir()))
        plain = []
        for path in paths:
            if path.suffix != ".zstd":
                plain.append(path)
                continue
            out = Path(tmp) / path.stem
            try:
                with open(path, "rb") as src, zstd.open(src, "rb") as infile, \
                        open(out, "wb") as dst:
                    shutil.copyfileobj(infile, dst)
            except Exception as err:
                stack.close()
                raise BagSourceError(f"{path.name} cannot be decompressed ({type(err).__name__}"
                                     f": {err})") from err
            plain.append(out)
        paths = plain
    try:
        if all(p.suffix == ".mcap" for p in paths) and not ros1:
            source = _mcap_source(paths, default)
        elif any(p.suffix == ".mcap" for p in paths):
            raise BagSourceError("its storage files mix MCAP and sqlite3", kind="unsupported")
        else:
            source = _rosbags_source(paths, default, ros1=ros1, declared=declared,
                                     decompress=zstd.decompress if compression == "message"
                                     and zstd is not None else None)
    except BaseException:
        stack.close()
        raise
    source._stack.enter_context(stack)
    return source


def storage_size(paths: list[Path]) -> int:
    return sum(os.path.getsize(p) for p in paths)
