"""rigtwin's MCAP files carry chunk CRCs, so a damaged chunk is refused instead of read."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from rigtwin.pipeline.emulation.logwriters import Recording, recording_from_signals, write_mcap
from rigtwin.pipeline.ingest.batch import ingest
from rigtwin.pipeline.storage.manifest import load_manifest
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical
from tests.pipeline.ingest.conftest import manifest_text


@pytest.fixture(scope="module")
def recording() -> Recording:
    rig = RigParams()
    signals = simulate_physical(rig, Hyperbolic(eta=1.0), duration_s=rig.trajectory.duration_for(2))
    return recording_from_signals(signals, t0_s=100.0)


def _chunks(data: bytes) -> list[tuple[int, int, int, int]]:
    """``(crc field offset, stored crc, records start, records length)`` of every chunk."""
    pos, found = 8, []
    while pos + 9 <= len(data):
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body = pos + 9
        if opcode == 0x06:
            (crc,) = struct.unpack_from("<I", data, body + 24)
            (name_len,) = struct.unpack_from("<I", data, body + 28)
            (records_len,) = struct.unpack_from("<Q", data, body + 32 + name_len)
            found.append((body + 24, crc, body + 40 + name_len, records_len))
        if opcode == 0x02:
            break
        pos = body + length
    return found


@pytest.mark.parametrize("compress", [False, True])
def test_every_chunk_has_the_crc_of_its_records(tmp_path: Path, recording: Recording,
                                                compress: bool) -> None:
    path = write_mcap(tmp_path / "log.mcap", recording, compress=compress)
    data = path.read_bytes()
    chunks = _chunks(data)
    assert chunks
    for _, crc, start, length in chunks:
        assert crc != 0
        if not compress:
            assert crc == zlib.crc32(data[start:start + length])
    with AnyReader([path]) as reader:  # still a valid MCAP file
        assert sum(1 for _ in reader.messages()) > 0


def test_a_flipped_byte_in_a_chunk_is_refused_by_ingest(
        tmp_path: Path, recording: Recording) -> None:
    (tmp_path / "logs").mkdir()
    path = write_mcap(tmp_path / "logs" / "run.mcap", recording)
    data = bytearray(path.read_bytes())
    _, _, start, length = _chunks(bytes(data))[0]
    data[start + length // 2] ^= 0x40  # inside a message's payload, uncompressed
    path.write_bytes(bytes(data))
    manifest = tmp_path / "campaign.toml"
    manifest.write_text(manifest_text(["logs/run.mcap"]))
    results = ingest(load_manifest(manifest), tmp_path / "ds", progress=False)
    assert [r.status for r in results] == ["refused"]
    assert "checksum" in " ".join(results[0].problems).lower()
