"""The log metadata in a dataset file's footer is checked on read (page checksums miss it)."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from rigtwin.pipeline.errors import DatasetError
from rigtwin.pipeline.storage.dataset import read_log, read_logs
from tests.pipeline.report.report_data import write_dataset


def _one_file(tmp_path: Path) -> Path:
    write_dataset(tmp_path / "ds")
    return sorted((tmp_path / "ds").rglob("*.parquet"))[0]


def test_an_intact_file_reads(tmp_path: Path) -> None:
    record = read_log(_one_file(tmp_path))
    assert record.meta.campaign == "known"


def _flip_in_arrow_schema(path: Path, needle: bytes) -> None:
    """Flip one bit of ``needle`` inside the footer's ``ARROW:schema`` (base64 of the Arrow
    schema, where pyarrow reads the metadata from), keeping the file's length and layout."""
    data = path.read_bytes()
    found = re.compile(rb"[A-Za-z0-9+/=]{200,}").search(data, data.find(b"ARROW:schema"))
    assert found is not None
    schema = bytearray(base64.b64decode(found.group(0)))
    at = schema.find(needle)
    assert at >= 0
    schema[at + len(needle) - 2] ^= 0x01
    encoded = base64.b64encode(bytes(schema))
    assert len(encoded) == len(found.group(0))
    path.write_bytes(data[:found.start()] + encoded + data[found.end():])


@pytest.mark.parametrize("needle", [b'"campaign": "known"', b'"eta": 0.5', b'"profile": "'])
def test_a_flipped_bit_in_the_metadata_is_refused(tmp_path: Path, needle: bytes) -> None:
    path = _one_file(tmp_path)
    _flip_in_arrow_schema(path, needle)
    with pytest.raises(DatasetError, match="does not match its checksum"):
        read_logs(tmp_path / "ds")


def test_without_the_checksum_the_flip_would_pass(tmp_path: Path) -> None:
    """The negative control: the same flip changes what a plain read returns."""
    path = _one_file(tmp_path)
    before = pq.read_schema(path).metadata[b"rigtwin.log"]
    _flip_in_arrow_schema(path, b'"eta": 0.5')
    after = pq.read_schema(path).metadata[b"rigtwin.log"]
    assert after != before
