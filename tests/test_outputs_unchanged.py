"""Every command's data outputs on the shipped campaign are what they were.

``tests/golden/outputs.json`` holds digests of what ``rigtwin ingest``, ``report``, ``plan``,
``replay``, ``identify``, ``simulate`` (paper model and twin) and ``sweep`` write for
``data/campaign``: Parquet tables column by column, CSV cells, JSON and TOML values (see
``tests/golden/make_golden.py`` for the commands and for what is normalised: paths, the software
version, timestamps, wall times, the sweep's code fingerprint; never numbers). The slow test
reruns those commands through the installed ``rigtwin`` and requires the same digests, so a
restructuring of the code cannot change a result unnoticed.

The digests were made from the code before the move to the ``rigtwin`` package. Regenerate them
only on purpose (the shipped campaign changed, or a command's output changes by design, said in
the commit), from the repository root with the package installed::

    .venv/bin/python tests/golden/make_golden.py            # rewrites tests/golden/outputs.json
    .venv/bin/python tests/golden/make_golden.py --check    # lists the differences, changes nothing
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from tests.golden import make_golden
from tests.golden.make_golden import Normaliser, differences, digest, parquet_digest


def _rigtwin() -> str:
    """The ``rigtwin`` of the environment running the tests (not whatever is first on PATH)."""
    beside = Path(sys.executable).with_name("rigtwin")
    return str(beside) if beside.exists() else make_golden.find_rigtwin()


@pytest.mark.slow
def test_every_commands_outputs_match_the_golden_digests(tmp_path: Path) -> None:
    expected = json.loads(make_golden.GOLDEN.read_text(encoding="utf-8"))
    actual = make_golden.collect(_rigtwin(), tmp_path / "work")
    lines = differences(expected, actual)
    assert not lines, (
        "outputs differ from tests/golden/outputs.json (command/file/column or key: "
        "golden -> now):\n  " + "\n  ".join(lines)
        + "\nA deliberate change? Regenerate: python tests/golden/make_golden.py")


def test_golden_file_covers_every_command() -> None:
    golden = json.loads(make_golden.GOLDEN.read_text(encoding="utf-8"))
    assert golden["format"] == make_golden.FORMAT
    assert sorted(golden["outputs"]) == sorted(
        ["ingest", "report", "plan", "replay", "identify", "simulate-paper", "simulate-twin",
         "sweep-paper"])
    for name, entry in golden["outputs"].items():
        data = [f for f, d in entry["files"].items() if d is not None]
        assert data, f"{name}: no data file digested"


# --- the digests see what they must and nothing else ----------------------------------------


def _table(values: list[float | None]) -> pa.Table:
    return pa.table({"x": pa.array(values, type=pa.float64()),
                     "y": pa.array([1.0] * len(values), type=pa.float64())})


def test_one_ulp_in_one_parquet_cell_changes_that_columns_digest(tmp_path: Path) -> None:
    normaliser = Normaliser(tmp_path)
    pq.write_table(_table([0.1, 0.2, 0.3]), tmp_path / "a.parquet")
    pq.write_table(_table([0.1, float(np.nextafter(0.2, 1.0)), 0.3]), tmp_path / "b.parquet")
    a = parquet_digest(tmp_path / "a.parquet", normaliser)
    b = parquet_digest(tmp_path / "b.parquet", normaliser)
    assert a["columns"]["x"] != b["columns"]["x"]
    assert a["columns"]["y"] == b["columns"]["y"]
    assert (a["schema"], a["rows"]) == (b["schema"], b["rows"])


def test_null_and_nan_digest_differently(tmp_path: Path) -> None:
    normaliser = Normaliser(tmp_path)
    pq.write_table(_table([1.0, None]), tmp_path / "null.parquet")
    pq.write_table(_table([1.0, float("nan")]), tmp_path / "nan.parquet")
    assert (parquet_digest(tmp_path / "null.parquet", normaliser)["columns"]["x"]
            != parquet_digest(tmp_path / "nan.parquet", normaliser)["columns"]["x"])


def test_normalised_are_versions_times_and_paths_never_numbers(tmp_path: Path) -> None:
    normaliser = Normaliser(tmp_path)
    document = {
        "software_version": "0.1.0",
        "seconds": 3.25,
        "made": "2026-12-15T20:58:47+00:00",
        "dataset": f"{tmp_path}/dataset",
        "fingerprint": {"code": "437613de775f5f0b", "seed": 0},
        "peak_force_n": 26.6393,
    }
    assert normaliser.value(document) == {
        "software_version": "<software version>",
        "seconds": "<wall time>",
        "made": "<time>",
        "dataset": "<work>/dataset",
        "fingerprint": {"code": "<code fingerprint>", "seed": 0},
        "peak_force_n": 26.6393,
    }
    bumped = {**document, "software_version": "0.2.0", "seconds": 9.0}
    assert digest(normaliser.value(bumped)) == digest(normaliser.value(document))
    nudged = {**document, "peak_force_n": float(np.nextafter(26.6393, 0.0))}
    assert digest(normaliser.value(nudged)) != digest(normaliser.value(document))


def test_differences_name_the_command_file_and_column() -> None:
    def document(x: str) -> dict[str, object]:
        files = {"t.parquet": {"rows": 3, "columns": {"x": x, "y": "b"}}, "f.png": None}
        return {"format": 1, "outputs": {"report": {"argv": ["report"], "files": files}}}

    assert differences(document("a"), document("a")) == []
    assert differences(document("a"), document("c")) == [
        "outputs/report/t.parquet/columns/x: 'a' -> 'c'"]
    renamed = document("a")
    renamed["outputs"]["report"]["argv"] = ["report", "--collisions"]  # type: ignore[index]
    assert differences(document("a"), renamed) == []
