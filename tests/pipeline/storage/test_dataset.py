"""The canonical trial table and the atomic, idempotent Parquet dataset."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from rigtwin.pipeline.errors import DatasetError
from rigtwin.pipeline.storage.dataset import (
    find_key,
    read_log,
    read_logs,
    remove_stale_partials,
    write_log,
)
from rigtwin.pipeline.storage.schema import (
    TRIAL_SCHEMA,
    LogMeta,
    content_key,
    table_from_signals,
    validate_table,
)
from rigtwin.twin.signals import SIGNAL_COLUMNS, Signals


def make_signals(n: int = 50, *, force: np.ndarray | None = None) -> Signals:
    t = np.arange(n) * 1e-3
    columns = {name: np.sin(t * (i + 1)) for i, name in enumerate(SIGNAL_COLUMNS)}
    columns["t_s"] = t
    if force is not None:
        columns["force_n"] = force
    return Signals(**columns)


def make_meta(key: str = "k", **changes: object) -> LogMeta:
    fields: dict[str, object] = {
        "source": "twin",
        "campaign": "test campaign",
        "log": "run-1",
        "profile": "hyperbolic",
        "eta": 0.5,
        "damping_nms_per_rad": None,
        "params": {"kr_nm_per_rad": 8.0},
        "key": content_key(key),
    }
    fields.update(changes)
    return LogMeta(**fields)  # type: ignore[arg-type]


def test_write_read_round_trip_keeps_nan_and_metadata(tmp_path: Path) -> None:
    force = np.linspace(0, 1, 50)
    force[3] = np.nan
    signals = make_signals(force=force)
    meta = make_meta(quality={"gaps": 0}, inputs={"a.bag": "00" * 32})
    path, written = write_log(tmp_path, meta, table_from_signals(signals, meta))
    assert written
    assert path.relative_to(tmp_path).parts[:4] == (
        "source=twin", "campaign=test_campaign", "profile=hyperbolic", "eta=0.5"
    )
    record = read_log(path)
    assert record.meta == meta
    back = record.signals()
    for name in SIGNAL_COLUMNS:
        np.testing.assert_array_equal(getattr(back, name), getattr(signals, name))
    assert record.table.column("force_n").null_count == 0  # NaN is not null


def test_nulls_and_nans_are_distinct(tmp_path: Path) -> None:
    meta = make_meta()
    table = table_from_signals(make_signals(4), meta)
    force = pa.array([1.0, None, float("nan"), 2.0], type=pa.float64(), from_pandas=False)
    table = table.set_column(SIGNAL_COLUMNS.index("force_n"), TRIAL_SCHEMA.field("force_n"), force)
    path, _ = write_log(tmp_path, meta, table)
    column = read_log(path).table.column("force_n")
    assert column.null_count == 1
    assert np.isnan(column.to_numpy(zero_copy_only=False)[2])


def test_rewriting_the_same_key_adds_nothing(tmp_path: Path) -> None:
    meta = make_meta()
    table = table_from_signals(make_signals(), meta)
    first, written1 = write_log(tmp_path, meta, table)
    mtime = first.stat().st_mtime_ns
    second, written2 = write_log(tmp_path, meta, table)
    assert (written1, written2) == (True, False)
    assert first == second
    assert first.stat().st_mtime_ns == mtime
    assert len(read_logs(tmp_path)) == 1


def test_schema_is_enforced(tmp_path: Path) -> None:
    meta = make_meta()
    table = table_from_signals(make_signals(), meta).drop_columns(["tau_r_nm"])
    with pytest.raises(DatasetError, match=r"columns .* differ from the canonical"):
        write_log(tmp_path, meta, table)
    t = np.arange(5) * 1e-3
    t[3] = t[2]
    bad = make_signals(5)
    bad = Signals(**{**bad.columns(), "t_s": t})
    with pytest.raises(DatasetError, match="t_s does not increase at row 3"):
        validate_table(table_from_signals(bad, meta), where="x")
    assert not list(tmp_path.rglob("*.parquet"))


def test_flipped_bit_is_caught_by_page_checksums(tmp_path: Path) -> None:
    meta = make_meta()
    path, _ = write_log(tmp_path, meta, table_from_signals(make_signals(5000), meta))
    data = bytearray(path.read_bytes())
    data[len(data) // 3] ^= 0x10  # inside the column data, far from the footer
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="unreadable Parquet file"):
        read_log(path)


def test_missing_dataset_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no such dataset folder"):
        read_logs(tmp_path / "nope")


def test_foreign_parquet_is_refused(tmp_path: Path) -> None:
    folder = tmp_path / "source=x/campaign=y/profile=z/eta=0"
    folder.mkdir(parents=True)
    pq.write_table(pa.table({"a": [1]}), folder / "f.parquet")
    with pytest.raises(DatasetError, match=r"no rigtwin\.log metadata"):
        read_logs(tmp_path)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(force=hnp.arrays(np.float64, st.integers(1, 40),
                        elements=st.floats(allow_nan=True, allow_infinity=True, width=64)))
def test_parquet_round_trip_is_lossless(tmp_path: Path, force: np.ndarray) -> None:
    meta = make_meta(key=str(force.tobytes().hex()))
    signals = make_signals(len(force), force=force)
    path, _ = write_log(tmp_path, meta, table_from_signals(signals, meta))
    back = read_log(path).signals().force_n
    np.testing.assert_array_equal(back, force)  # NaN positions equal too


WRITER = textwrap.dedent(
    """
    import sys, numpy as np
    from pathlib import Path
    sys.path.insert(0, {tests!r})
    from tests.pipeline.storage.test_dataset import make_meta, make_signals
    from rigtwin.pipeline.storage.dataset import write_log
    from rigtwin.pipeline.storage.schema import table_from_signals
    print("ready", flush=True)
    for i in range(10_000):
        meta = make_meta(key=f"run{{i}}", log=f"run-{{i}}")
        write_log(Path({dataset!r}), meta, table_from_signals(make_signals(20_000), meta))
    """
)


@pytest.mark.parametrize("delay_s", [0.05, 0.3, 0.9])
def test_kill_9_never_leaves_a_partial_file(tmp_path: Path, delay_s: float) -> None:
    dataset = tmp_path / "ds"
    script = WRITER.format(tests=str(Path(__file__).parents[3]), dataset=str(dataset))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == b"ready"
    time.sleep(delay_s)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    records = read_logs(dataset) if dataset.exists() else []  # every visible file is whole
    for record in records:
        assert record.table.num_rows == 20_000
    remove_stale_partials(dataset) if dataset.exists() else None
    assert not list(tmp_path.rglob("*.partial"))
    if records:
        assert find_key(dataset, records[0].meta.key) is not None
