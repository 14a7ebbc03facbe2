"""The Parquet dataset: one file per log, hive-partitioned, written atomically.

Layout::

    DIR/source=<source>/campaign=<campaign>/profile=<profile>/eta=<eta>/<key>.parquet

Writes go through :mod:`rigtwin.pipeline.storage.atomic` (a hidden temporary file in the same
folder, fsync'ed, renamed into place, the folder fsync'ed), so a reader (or a process killed at any
point) never sees a partial ``.parquet`` file. Files are keyed by content (:func:`content_key`):
writing a key that is already there adds nothing, so re-running is safe. Page checksums are
written, and verified on every read.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from rigtwin.pipeline.errors import DatasetError
from rigtwin.pipeline.storage.atomic import atomic_write, remove_stale_partials
from rigtwin.pipeline.storage.schema import (
    META_KEY,
    LogMeta,
    signals_from_table,
    validate_table,
    with_meta,
)
from rigtwin.twin.signals import Signals

__all__ = [
    "LogRecord",
    "find_key",
    "iter_logs",
    "log_path",
    "read_log",
    "read_logs",
    "remove_stale_partials",
    "write_log",
]

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


@dataclass(frozen=True, kw_only=True, eq=False)
class LogRecord:
    """One log read back from a dataset."""

    path: Path
    meta: LogMeta
    table: pa.Table

    def signals(self) -> Signals:
        """The log's signals (the canonical table's columns)."""
        return signals_from_table(self.table)


def _part(value: object) -> str:
    return _SAFE.sub("_", str(value)).strip("._") or "_"


def _eta_part(eta: float) -> str:
    return f"{float(eta):g}"


def log_path(dataset: Path, meta: LogMeta) -> Path:
    """Where the file of ``meta`` lives in ``dataset``."""
    return (
        Path(dataset)
        / f"source={_part(meta.source)}"
        / f"campaign={_part(meta.campaign)}"
        / f"profile={_part(meta.profile)}"
        / f"eta={_eta_part(meta.eta)}"
        / f"{_part(meta.key)}.parquet"
    )


def find_key(dataset: Path, key: str) -> Path | None:
    """The file holding ``key`` anywhere in ``dataset``, or ``None``."""
    for path in Path(dataset).glob(f"source=*/campaign=*/profile=*/eta=*/{_part(key)}.parquet"):
        return path
    return None


def write_log(dataset: Path, meta: LogMeta, table: pa.Table) -> tuple[Path, bool]:
    """Write one log atomically; return ``(path, written)``.

    ``written`` is False when a file with the same key is already in the dataset (nothing is
    changed then). The table is validated against the canonical schema first.
    """
    existing = find_key(dataset, meta.key)
    if existing is not None:
        return existing, False
    table = with_meta(table, meta)
    validate_table(table, where=f"log {meta.log!r}")
    final = log_path(dataset, meta)
    atomic_write(final, lambda handle: pq.write_table(
        table, handle, compression="zstd", write_page_checksum=True, write_statistics=True))
    return final, True


def read_log(path: Path) -> LogRecord:
    """Read one log file, verifying page checksums and the canonical schema."""
    path = Path(path)
    try:
        table = pq.read_table(path, page_checksum_verification=True)
    except (OSError, pa.ArrowException) as err:
        raise DatasetError(
            f"{path}: unreadable Parquet file ({err}); the file is corrupt: delete it and "
            "re-run the command that made it (ingest and simulate are safe to repeat)"
        ) from err
    metadata = table.schema.metadata or {}
    if META_KEY not in metadata:
        raise DatasetError(f"{path}: no rigtwin.log metadata; not a rigtwin dataset file")
    meta = LogMeta.from_json(metadata[META_KEY], where=str(path))
    validate_table(table, where=str(path))
    return LogRecord(path=path, meta=meta, table=table)


def iter_logs(dataset: Path) -> Iterator[LogRecord]:
    """Every log of ``dataset``, in a stable order (by path)."""
    dataset = Path(dataset)
    if not dataset.is_dir():
        raise DatasetError(f"{dataset}: no such dataset folder; make one with rigtwin ingest or "
                           "rigtwin simulate")
    for path in sorted(dataset.glob("source=*/campaign=*/profile=*/eta=*/*.parquet")):
        if path.name.startswith("."):
            continue
        yield read_log(path)


def read_logs(dataset: Path) -> list[LogRecord]:
    """All logs of ``dataset`` as a list (see :func:`iter_logs`)."""
    return list(iter_logs(dataset))
