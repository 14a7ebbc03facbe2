"""CRC-32 of every chunk of an MCAP file, filled in after rosbags has written it.

rosbags' MCAP writer leaves each chunk's ``uncompressed_crc`` at 0, which the MCAP format reads
as "not computed": a reader then cannot tell a damaged chunk from a good one, and a flipped byte
lands as an altered sample. Recorders (``ros2 bag record``) write the CRC; so do rigtwin's
writers, by patching the field in place (the file's layout does not change).

Record layout (MCAP specification): magic (8 bytes), then records of ``opcode (u8)``,
``length (u64)``, content; a Chunk (opcode 0x06) holds ``message_start_time (u64)``,
``message_end_time (u64)``, ``uncompressed_size (u64)``, ``uncompressed_crc (u32)``,
``compression (string: u32 length + bytes)``, ``records (u64 length + bytes)``.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import lz4.frame
from backports import zstd  # what rosbags itself decompresses zstd chunks with (Python < 3.14)

from rigtwin.pipeline.storage.atomic import atomic_write

__all__ = ["set_chunk_crcs"]

_MAGIC = b"\x89MCAP0\r\n"
_CHUNK, _FOOTER = 0x06, 0x02


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        return bytes(zstd.decompress(data))
    if compression == "lz4":
        return bytes(lz4.frame.decompress(data))
    msg = f"MCAP chunk compression {compression!r} is not one rigtwin writes"
    raise ValueError(msg)


def set_chunk_crcs(path: Path) -> int:
    """Write the CRC-32 of each chunk's uncompressed records into ``path``; return how many."""
    data = bytearray(Path(path).read_bytes())
    if data[:8] != _MAGIC:
        msg = f"{path}: not an MCAP file"
        raise ValueError(msg)
    pos, patched = 8, 0
    while pos + 9 <= len(data):
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body = pos + 9
        if opcode == _CHUNK:
            (size,) = struct.unpack_from("<Q", data, body + 16)
            (name_len,) = struct.unpack_from("<I", data, body + 28)
            compression = bytes(data[body + 32:body + 32 + name_len]).decode()
            (records_len,) = struct.unpack_from("<Q", data, body + 32 + name_len)
            start = body + 40 + name_len
            raw = _decompress(bytes(data[start:start + records_len]), compression, size)
            struct.pack_into("<I", data, body + 24, zlib.crc32(raw))
            patched += 1
        elif opcode == _FOOTER:
            break
        pos = body + length
    atomic_write(Path(path), lambda handle: handle.write(bytes(data)))
    return patched
