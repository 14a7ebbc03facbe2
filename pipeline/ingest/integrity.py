"""What protects a raw log against a changed byte: confinement, the manifest's pin, the format's own
checksums (docs/logs.md "Confinement" and "Pinning a log").

- **Confinement.** Every file a log is read from (a folder's members, a rosbag2 folder's storage
  files and the ones its ``metadata.yaml`` names, the channels' ``file =``, the ``[types]``
  definitions) must resolve, symlinks followed, inside the manifest's folder, unless the campaign
  sets ``[campaign] allow_outside = true`` (:func:`outside_files`).
- **The pin.** ``[[log]] sha256`` is the SHA-256 of a file log's bytes, or for a folder log the
  SHA-256 of what ``sha256sum`` prints for the folder's files in name order
  (:func:`pin_digest`), verified before the log is read.
- **The format's checksums** (:func:`format_checksum`): MCAP chunks carry a CRC-32 of their
  records (0 means "not computed"), a zstd frame may carry one of its content; sqlite3, ROS 1,
  CSV and TDMS carry none, so a flipped byte there lands as a changed sample unless the log is
  pinned: the log's notes say so.
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Iterable, Mapping
from pathlib import Path

from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from rigtwin.pipeline.ingest.base import sha256_file

__all__ = ["folder_members", "format_checksum", "outside_files", "pin_digest",
           "storage_named_by_metadata"]

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_MCAP_CHUNK, _MCAP_FOOTER = 0x06, 0x02
_ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"


def storage_named_by_metadata(folder: Path) -> list[Path]:
    """The storage files a rosbag2 folder's ``metadata.yaml`` names (``relative_file_paths``),
    as paths under ``folder`` (a reader opens them there); none when it names none or cannot be
    parsed (the bag reader then refuses the log on its own)."""
    meta = folder / "metadata.yaml"
    if not meta.is_file():
        return []
    try:
        doc = YAML(typ="safe").load(meta.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, YAMLError):
        return []
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    names = info.get("relative_file_paths") if isinstance(info, dict) else None
    if not isinstance(names, list):
        return []
    return [folder / name for name in names if isinstance(name, str) and name]


def outside_files(root: Path, files: Iterable[Path]) -> list[Path]:
    """Those of ``files`` that resolve (symlinks followed) outside ``root``, in order."""
    base = root.resolve()
    return [f for f in files if not f.resolve().is_relative_to(base)]


def folder_members(folder: Path) -> list[Path]:
    """The files a folder log's pin covers: every regular file directly in it whose name does
    not start with a dot, in byte order of their names (what ``LC_ALL=C`` sorts ``*`` into)."""
    return sorted((p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")),
                  key=lambda p: p.name.encode("utf-8", "surrogateescape"))


def pin_digest(path: Path, known: Mapping[Path, str] | None = None) -> str:
    """The digest ``[[log]] sha256`` is compared with: a file's SHA-256; for a folder, the
    SHA-256 of the lines ``<sha256>  <name>\\n`` of its members (:func:`folder_members`), which
    is what ``cd FOLDER && LC_ALL=C sha256sum * | sha256sum`` prints. ``known``: SHA-256 of
    files already read (not read again)."""
    known = known or {}

    def digest(p: Path) -> str:
        return known[p] if p in known else sha256_file(p)

    if not path.is_dir():
        return digest(path)
    listing = "".join(f"{digest(p)}  {p.name}\n" for p in folder_members(path))
    return hashlib.sha256(listing.encode("utf-8", "surrogateescape")).hexdigest()


def _mcap_chunk_crcs(path: Path) -> tuple[int, int]:
    """How many chunks an MCAP file has and how many of them carry a CRC (non-zero), walking the
    records by their lengths (a chunk's records are not read)."""
    chunks = with_crc = 0
    size = path.stat().st_size
    with open(path, "rb") as handle:
        if handle.read(8) != _MCAP_MAGIC:
            return 0, 0
        pos = 8
        while pos + 9 <= size:
            handle.seek(pos)
            head = handle.read(9)
            if len(head) < 9:
                break
            opcode, length = head[0], struct.unpack("<Q", head[1:])[0]
            if opcode == _MCAP_FOOTER:
                break
            if opcode == _MCAP_CHUNK:
                body = handle.read(28)
                if len(body) < 28:
                    break
                chunks += 1
                with_crc += struct.unpack_from("<I", body, 24)[0] != 0
            pos += 9 + length
    return chunks, with_crc


def _zstd_content_checksum(path: Path) -> bool:
    """Whether a zstd file's first frame carries a checksum of its content (its frame header
    descriptor's bit 2)."""
    with open(path, "rb") as handle:
        head = handle.read(5)
    return len(head) == 5 and head[:4] == _ZSTD_MAGIC and bool(head[4] & 0x04)


def format_checksum(form: str, files: Iterable[Path]) -> str | None:
    """What checksum the log's format carries over its data, or ``None`` when it carries none
    (sqlite3, ROS 1, CSV, TDMS, MCAP whose chunks have CRC 0)."""
    files = list(files)
    mcaps = [f for f in files if f.suffix == ".mcap"]
    if form in ("mcap", "rosbag2-mcap") and mcaps:
        counts = [_mcap_chunk_crcs(f) for f in mcaps]
        if all(chunks and with_crc == chunks for chunks, with_crc in counts):
            return "MCAP chunk CRC-32 (every chunk)"
        return None
    packed = [f for f in files if f.suffix == ".zstd"]
    if form.startswith("rosbag2") and packed and all(map(_zstd_content_checksum, packed)):
        return "zstd frame content checksum"
    return None
