"""The canonical trial table and the atomic, idempotent Parquet dataset."""

from __future__ import annotations

import os
import re
import secrets
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from rigtwin.pipeline.errors import DatasetError
from rigtwin.pipeline.storage.atomic import PARTIAL_SUFFIX, PAUSE_POINTS, atomic_output
from rigtwin.pipeline.storage.dataset import (
    LOCK_NAME,
    TEMP_DIR_NAME,
    log_path,
    read_log,
    read_logs,
    remove_stale_partials,
    write_log,
    write_log_chunks,
)
from rigtwin.pipeline.storage.schema import (
    TRIAL_SCHEMA,
    LogMeta,
    content_key,
    table_from_signals,
    validate_table,
)
from rigtwin.pipeline.testhook import PAUSE_AT_ENV, pause_point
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


def test_a_log_written_in_chunks_reads_back_as_written_whole(tmp_path: Path) -> None:
    force = np.linspace(0, 1, 50)
    force[7] = np.nan
    meta = make_meta(quality={"gaps": 0})
    table = table_from_signals(make_signals(force=force), meta)
    whole, _ = write_log(tmp_path / "whole", meta, table)
    path, written = write_log_chunks(tmp_path / "chunks", meta,
                                     table.to_batches(max_chunksize=7))
    assert written
    assert pq.ParquetFile(path).num_row_groups == 8
    back, ref = read_log(path), read_log(whole)
    assert back.meta == ref.meta == meta
    assert back.table.schema.equals(ref.table.schema, check_metadata=True)
    for name in SIGNAL_COLUMNS:  # NaN included
        np.testing.assert_array_equal(back.table.column(name).to_numpy(zero_copy_only=False),
                                      ref.table.column(name).to_numpy(zero_copy_only=False))
    again, written = write_log_chunks(tmp_path / "chunks", meta, iter(()))
    assert (again, written) == (path, False)  # the key is there: the rows are not even asked for


def test_chunks_whose_times_do_not_increase_leave_nothing(tmp_path: Path) -> None:
    meta = make_meta()
    batches = table_from_signals(make_signals(20), meta).to_batches(max_chunksize=10)
    with pytest.raises(DatasetError, match=r"t_s does not increase across chunks"):
        write_log_chunks(tmp_path, meta, [batches[1], batches[0]])
    assert not list(tmp_path.rglob("*.parquet"))
    assert not list((tmp_path / TEMP_DIR_NAME).iterdir())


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


@settings(suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(force=hnp.arrays(np.float64, st.integers(1, 40),
                        elements=st.floats(allow_nan=True, allow_infinity=True, width=64)))
def test_parquet_round_trip_is_lossless(tmp_path: Path, force: np.ndarray) -> None:
    meta = make_meta(key=str(force.tobytes().hex()))
    signals = make_signals(len(force), force=force)
    path, _ = write_log(tmp_path, meta, table_from_signals(signals, meta))
    back = read_log(path).signals().force_n
    np.testing.assert_array_equal(back, force)  # NaN positions equal too


# --- kill -9 at each step of the atomic write ---------------------------------------------------
# A child process writes KILL_LOGS logs; before the last one it arms the test hook of
# rigtwin.pipeline.storage.atomic, which stops it (SIGSTOP) at the chosen step. The parent waits
# for that stop (an event, not a delay), kills it with SIGKILL and inspects the dataset exactly as
# it was left: nothing is cleaned before the checks.

KILL_LOGS = 2
KILL_ROWS = 20_000
REPOSITORY = Path(__file__).resolve().parents[3]
# Steps at which the protocol has made its hidden temporary file and not yet renamed it.
TEMP_EXISTS = frozenset({"after-temp-write", "before-fsync", "before-rename"})


@contextmanager
def output_in_place(path: Path, *, temp_dir: Path | None = None) -> Iterator[Path]:
    """Negative control: the destination itself is written, no temporary file (visible from
    its first byte, before the write is done)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    yield path


@contextmanager
def output_unhidden_temp(path: Path, *, temp_dir: Path | None = None) -> Iterator[Path]:
    """Negative control: a temporary file and a rename, but under a name no one cleans up."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{secrets.token_hex(4)}{PARTIAL_SUFFIX}")
    yield tmp
    pause_point("before-rename")
    os.replace(tmp, path)


OUTPUTS: dict[str, Callable[..., AbstractContextManager[Path]]] = {
    "atomic": atomic_output,
    "in-place": output_in_place,
    "unhidden-temp": output_unhidden_temp,
}
"""What ``write_log`` writes its file through (``dataset.atomic_output``): the protocol, and
two writers that break it."""

KILLED_WRITER = """
import os, sys
from pathlib import Path
from rigtwin.pipeline.storage import dataset
from rigtwin.pipeline.testhook import PAUSE_AT_ENV
from tests.pipeline.storage.test_dataset import OUTPUTS, kill_log

folder, writer, point = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
dataset.atomic_output = OUTPUTS[writer]
for i in range(int(sys.argv[4])):
    if i == int(sys.argv[4]) - 1:
        os.environ[PAUSE_AT_ENV] = point
    dataset.write_log(folder, *kill_log(i))
print("not stopped", flush=True)
"""


def kill_log(i: int) -> tuple[LogMeta, pa.Table]:
    """The i-th log the killed writer writes (and the checks expect), with its table."""
    meta = make_meta(key=f"run{i}", log=f"run-{i}")
    return meta, table_from_signals(make_signals(KILL_ROWS), meta)


def kill_writer_at(folder: Path, writer: str, point: str) -> None:
    """Run the writer in a child, wait until it stops at ``point``, then SIGKILL it."""
    env = {k: v for k, v in os.environ.items() if k != PAUSE_AT_ENV}
    proc = subprocess.Popen(
        [sys.executable, "-c", KILLED_WRITER, str(folder), writer, point, str(KILL_LOGS)],
        cwd=REPOSITORY, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _, status = os.waitpid(proc.pid, os.WUNTRACED)
    if not os.WIFSTOPPED(status):
        out, err = proc.communicate()
        pytest.fail(f"the writer ended (status {status}) without stopping at {point!r}:\n"
                    f"{out.decode()}{err.decode()}")
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL


def check_left_as_the_protocol_says(folder: Path, point: str) -> None:
    """Every visible file is whole; a ``.partial`` is there exactly where the protocol has one."""
    files = ({p for p in folder.rglob("*") if p.is_file() and p.name != LOCK_NAME}
             if folder.exists() else set())
    last_meta, _ = kill_log(KILL_LOGS - 1)
    finished = KILL_LOGS - 1 + (point == "after-rename")
    expected = {log_path(folder, kill_log(i)[0]) for i in range(finished)}
    partials = {p for p in files if p.name.endswith(PARTIAL_SUFFIX)}
    for path in sorted(files - partials):
        try:
            record = read_log(path)
        except DatasetError as err:
            raise AssertionError(f"{path.name} is visible but not whole: {err}") from err
        assert path in expected, f"{path.name} is visible but no write of it completed"
        i = int(record.meta.log.removeprefix("run-"))
        assert record.meta == kill_log(i)[0]
        back, written = record.signals(), make_signals(KILL_ROWS)
        for name in SIGNAL_COLUMNS:
            np.testing.assert_array_equal(getattr(back, name), getattr(written, name))
    assert files - partials == expected, f"missing: {sorted(expected - files)}"
    if point not in TEMP_EXISTS:
        assert not partials, f"{sorted(partials)} left at {point!r}, where there is no temp file"
        return
    final = log_path(folder, last_meta)
    hidden = re.compile(rf"\.{re.escape(final.name)}\.rigtwin-[0-9]+-[0-9a-f]{{8}}"
                        rf"{re.escape(PARTIAL_SUFFIX)}")
    assert len(partials) == 1, f"at {point!r} one temporary file, not {sorted(partials)}"
    (partial,) = partials
    assert hidden.fullmatch(partial.name), (
        f"{partial.name} is not the protocol's hidden temporary name for {final.name}: "
        "readers would not skip it, nor remove_stale_partials remove it")
    assert partial.parent == folder / TEMP_DIR_NAME, (
        f"{partial} is not in the dataset's temporary folder")


@pytest.mark.parametrize(("writer", "point", "caught"), [
    *[pytest.param("atomic", point, None, id=point) for point in PAUSE_POINTS],
    pytest.param("in-place", "after-temp-write", "is visible but no write of it completed",
                 id="negative-control-in-place"),
    pytest.param("unhidden-temp", "before-rename", "not the protocol's hidden temporary name",
                 id="negative-control-unhidden-temp"),
])
def test_kill_9_never_leaves_a_partial_file(
    tmp_path: Path, writer: str, point: str, caught: str | None
) -> None:
    folder = tmp_path / "ds"
    kill_writer_at(folder, writer, point)
    if caught is not None:  # a writer that breaks the protocol must not pass these checks
        with pytest.raises(AssertionError, match=caught):
            check_left_as_the_protocol_says(folder, point)
        return
    check_left_as_the_protocol_says(folder, point)

    # what the next run does: clear the killed writer's temporary file, write everything again
    assert remove_stale_partials(folder) == (point in TEMP_EXISTS)
    assert not list(tmp_path.rglob(f"*{PARTIAL_SUFFIX}"))
    rerun = [write_log(folder, *kill_log(i))[1] for i in range(KILL_LOGS)]
    assert rerun == [*[False] * (KILL_LOGS - 1), point != "after-rename"]
    reference = tmp_path / "reference"
    for i in range(KILL_LOGS):
        write_log(reference, *kill_log(i))
    assert _tree(folder) == _tree(reference)
    assert len(read_logs(folder)) == KILL_LOGS


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}
