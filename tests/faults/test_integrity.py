"""Integrity where a format has none: ``[[log]] sha256`` pins a raw log (a file's SHA-256, or a
folder's digest over its members) and is verified at ingest; a log whose format carries no
checksum and that no sha256 pins says so in its notes."""

from __future__ import annotations

import hashlib
import shutil
import struct
import subprocess
from pathlib import Path

import pytest

from rigtwin.pipeline.emulation.logwriters import (
    Recording,
    write_csv_trio,
    write_mcap,
    write_ros1,
    write_rosbag2,
)
from rigtwin.pipeline.errors import ManifestError
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest
from tests.faults.campaigns import RIG, ingest, one_log_manifest, two_strikes


@pytest.fixture(scope="module")
def recording() -> Recording:
    return two_strikes()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _folder_digest(folder: Path) -> str:
    """What ``cd FOLDER && LC_ALL=C sha256sum * | sha256sum`` prints, computed here."""
    names = sorted((p.name for p in folder.iterdir() if p.is_file()), key=str.encode)
    listing = "".join(f"{_sha256(folder / n)}  {n}\n" for n in names)
    return hashlib.sha256(listing.encode()).hexdigest()


def _pinned(campaign: Path, path: str, digest: str) -> Path:
    return one_log_manifest(campaign, path, log_extra=f'sha256 = "{digest}"\n')


def _flip_a_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))


def test_a_pinned_bag_lands_and_a_changed_one_is_refused(
    tmp_path: Path, recording: Recording, capsys: pytest.CaptureFixture[str],
) -> None:
    campaign = tmp_path / "campaign"
    campaign.mkdir()
    bag = write_ros1(campaign / "run.bag", recording)
    good = _sha256(bag)
    code, said = ingest(_pinned(campaign, "run.bag", good.upper()), tmp_path / "ds", capsys)
    assert code == 0, said
    (record,) = read_logs(tmp_path / "ds")
    integrity = record.meta.quality["notes"]["integrity"]
    assert integrity["sha256"] == "verified"
    assert "unprotected" not in integrity
    _flip_a_byte(bag)
    changed = _sha256(bag)
    code, said = ingest(_pinned(campaign, "run.bag", good), tmp_path / "ds2", capsys)
    assert code == 1, said
    assert f"{bag} (manifest line 5): its SHA-256 is {changed}, but [[log]] sha256 " \
           f"(manifest line 5) pins {good}" in said
    assert "re-copy the log from the rig PC, or correct sha256" in said
    assert not (tmp_path / "ds2").exists() or not read_logs(tmp_path / "ds2")


def test_a_pin_is_verified_for_a_log_already_in_the_dataset(
    tmp_path: Path, recording: Recording, capsys: pytest.CaptureFixture[str],
) -> None:
    campaign = tmp_path / "campaign"
    campaign.mkdir()
    bag = write_ros1(campaign / "run.bag", recording)
    code, said = ingest(one_log_manifest(campaign, "run.bag"), tmp_path / "ds", capsys)
    assert code == 0, said
    code, said = ingest(_pinned(campaign, "run.bag", "0" * 64), tmp_path / "ds", capsys)
    assert code == 1, said
    assert f"its SHA-256 is {_sha256(bag)}, but [[log]] sha256" in said


def test_a_folder_log_is_pinned_by_the_digest_of_its_members(
    tmp_path: Path, recording: Recording, capsys: pytest.CaptureFixture[str],
) -> None:
    campaign = tmp_path / "campaign"
    trio = write_csv_trio(campaign / "trio", recording, RIG)
    digest = _folder_digest(trio)
    if shutil.which("sha256sum") and shutil.which("sh"):  # the command docs/logs.md gives
        shell = subprocess.run(["sh", "-c", "LC_ALL=C sha256sum * | sha256sum"], cwd=trio,
                               capture_output=True, text=True, check=True)
        assert shell.stdout.split()[0] == digest
    code, said = ingest(_pinned(campaign, "trio", digest), tmp_path / "ds", capsys)
    assert code == 0, said
    _flip_a_byte(trio / "environment.csv")
    code, said = ingest(_pinned(campaign, "trio", digest), tmp_path / "ds2", capsys)
    assert code == 1, said
    assert f"the digest of its files (docs/logs.md) is {_folder_digest(trio)}, but [[log]] " \
           f"sha256 (manifest line 5) pins {digest}" in said
    (trio / "notes.txt").write_text("a file added to the folder is part of what is pinned\n")
    code, said = ingest(_pinned(campaign, "trio", _folder_digest(trio)), tmp_path / "ds3",
                        capsys)
    assert code == 0, said


@pytest.mark.parametrize("value", ["abc", "g" * 64, "0" * 63])
def test_a_malformed_pin_is_a_manifest_error(tmp_path: Path, value: str) -> None:
    (tmp_path / "log").mkdir()
    with pytest.raises(ManifestError, match=r"\[\[log\]\] #1 key 'sha256' must be 64 "
                                            "hexadecimal digits"):
        load_manifest(_pinned(tmp_path, "log", value))


def _zero_mcap_crcs(path: Path) -> None:
    """Set every chunk's CRC to 0 ("not computed"), as rosbags' own writer leaves them."""
    data = bytearray(path.read_bytes())
    pos = 8
    while pos + 9 <= len(data):
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if opcode == 0x02:  # footer
            break
        if opcode == 0x06:  # chunk: start, end, uncompressed size (u64 each), then the CRC
            struct.pack_into("<I", data, pos + 9 + 24, 0)
        pos += 9 + length
    path.write_bytes(bytes(data))


@pytest.mark.parametrize(("form", "protected"), [
    ("csv", False), ("ros1", False), ("sqlite3", False), ("mcap", True), ("mcap-crc0", False),
])
def test_the_notes_say_when_nothing_protects_the_bytes(
    tmp_path: Path, recording: Recording, form: str, protected: bool,
    capsys: pytest.CaptureFixture[str],
) -> None:
    campaign = tmp_path / "campaign"
    campaign.mkdir()
    if form == "csv":
        path = write_csv_trio(campaign / "trio", recording, RIG)
    elif form == "ros1":
        path = write_ros1(campaign / "run.bag", recording)
    elif form == "sqlite3":
        path = write_rosbag2(campaign / "bag", recording)
    else:
        path = write_mcap(campaign / "run.mcap", recording)
        if form == "mcap-crc0":
            _zero_mcap_crcs(path)
    code, said = ingest(one_log_manifest(campaign, path.name), tmp_path / "ds", capsys)
    assert code == 0, said
    assert ("unprotected: 1 log in a format without a checksum" in said) is not protected
    (record,) = read_logs(tmp_path / "ds")
    integrity = record.meta.quality["notes"]["integrity"]
    assert integrity["sha256"] == "not given"
    if protected:
        assert integrity["format_checksum"] == "MCAP chunk CRC-32 (every chunk)"
        assert "unprotected" not in integrity
    else:
        assert integrity["format_checksum"] == "none"
        assert "carries no checksum and the manifest pins no sha256" in integrity["unprotected"]
    # a pin protects what the format does not
    digest = _folder_digest(path) if path.is_dir() else _sha256(path)
    code, said = ingest(_pinned(campaign, path.name, digest), tmp_path / "ds2", capsys)
    assert code == 0, said
    assert "unprotected:" not in said
    (record,) = read_logs(tmp_path / "ds2")
    assert "unprotected" not in record.meta.quality["notes"]["integrity"]
