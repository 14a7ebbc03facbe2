"""The Parquet dataset: one file per log, hive-partitioned, written atomically.

Layout::

    DIR/source=<source>/campaign=<campaign>/profile=<profile>/eta=<eta>/<key>.parquet

Writes go through :mod:`rigtwin.pipeline.storage.atomic` (a hidden temporary file in the same
folder, fsync'ed, renamed into place, the folder fsync'ed), so a reader (or a process killed at any
point) never sees a partial ``.parquet`` file. Files are keyed by content (:func:`content_key`):
writing a key that is already there adds nothing, so re-running is safe. Page checksums are
written, and verified on every read.

Several processes may write one dataset at once (two ingests, also under two campaign names): a
log is written to its temporary file without the lock, and its key is checked and the file
renamed into place under the dataset's lock (``DIR/.rigtwin.lock``, a :mod:`filelock` lock), so
each content key lands exactly once (a copy written meanwhile by another run is dropped).
Temporary files go to the dataset's own temporary folder (``DIR/.rigtwin-tmp``, on the same file
system so the final rename stays atomic); :func:`remove_stale_partials` clears there what killed
runs left, and only that.

**One version of each log.** A log is identified by its source, campaign and manifest path
(``LogMeta.log``). Writing a log whose identity is in the dataset under another content key (a
re-ingest after a change of the ``[rig]`` table, of η, of the recording, of ``--rate-hz``)
replaces the old version: under the lock, a journal naming the old files and the new one is
written to the temporary folder (``replacing-<key>.json``), the new file renamed into place, the
old ones deleted, and the journal removed. Readers skip what a journal says is superseded, and
the next writer finishes a replacement a killed run left half done, so a reader never counts one
log twice. :func:`write_log_chunks` returns the old keys (``replaced``) for the writer's note.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import pyarrow as pa
import pyarrow.parquet as pq
from filelock import FileLock

from rigtwin.pipeline.errors import DatasetConflictError, DatasetError
from rigtwin.pipeline.storage import atomic
from rigtwin.pipeline.storage.atomic import atomic_output
from rigtwin.pipeline.storage.schema import (
    META_KEY,
    META_SHA256_KEY,
    TRIAL_SCHEMA,
    LogMeta,
    signals_from_table,
    validate_table,
    with_meta,
)
from rigtwin.pipeline.testhook import pause_point
from rigtwin.twin.signals import Signals

__all__ = [
    "LOCK_NAME",
    "ROW_GROUP_ROWS",
    "TEMP_DIR_NAME",
    "DatasetUnion",
    "LogRecord",
    "dataset_lock",
    "dataset_temp_dir",
    "find_key",
    "finish_replacements",
    "iter_logs",
    "keep_one_version",
    "log_path",
    "read_datasets",
    "read_log",
    "read_logs",
    "remove_stale_partials",
    "same_log",
    "superseded",
    "write_log",
    "write_log_chunks",
]

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")
LOCK_NAME = ".rigtwin.lock"
TEMP_DIR_NAME = ".rigtwin-tmp"


def dataset_lock(dataset: Path) -> FileLock:
    """The lock every writer of ``dataset`` holds around its existence check and write."""
    dataset = atomic.make_folder(Path(dataset))
    return FileLock(dataset / LOCK_NAME)


def dataset_temp_dir(dataset: Path) -> Path:
    """The dataset's own temporary folder (made if missing), on the dataset's file system."""
    return atomic.make_folder(Path(dataset) / TEMP_DIR_NAME)


def remove_stale_partials(dataset: Path) -> int:
    """Delete what killed writers left in the dataset's temporary folder; return how many.

    Only rigtwin's own temporary files and working folders (decompressed bag copies) whose
    writer is gone are removed (see
    :func:`rigtwin.pipeline.storage.atomic.is_stale_partial`); a concurrent run's live files and
    anything rigtwin did not write stay.
    """
    folder = Path(dataset) / TEMP_DIR_NAME
    if not folder.is_dir():
        return 0
    return atomic.remove_stale_partials(folder) + atomic.remove_stale_scratch(folder)


@dataclass(frozen=True, kw_only=True, eq=False)
class LogRecord:
    """One log read back from a dataset."""

    path: Path
    meta: LogMeta
    table: pa.Table

    def signals(self) -> Signals:
        """The log's signals (the canonical table's columns)."""
        return signals_from_table(self.table)


_MAX_PART_CHARS = 100


def _part(value: object) -> str:
    """``value`` as one safe file-name part: only ``[A-Za-z0-9._-]``, and at most
    ``_MAX_PART_CHARS`` characters (a longer one keeps its start and a hash of the whole, so
    distinct names stay distinct and no folder name exceeds the file system's limit)."""
    safe = _SAFE.sub("_", str(value)).strip("._") or "_"
    if len(safe) <= _MAX_PART_CHARS:
        return safe
    digest = hashlib.sha256(str(value).encode("utf-8")).hexdigest()[:16]
    return f"{safe[:_MAX_PART_CHARS - 17]}-{digest}"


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


ROW_GROUP_ROWS = 1 << 20
"""Rows per row group of a table written by :func:`write_log` (pyarrow's own default for one
``write_table``, so the file is the one ``pq.write_table`` would make)."""


def write_log(dataset: Path, meta: LogMeta, table: pa.Table) -> tuple[Path, bool]:
    """Write one log atomically; return ``(path, written)``.

    ``written`` is False when a file with the same key is already in the dataset (nothing is
    changed then). The table is validated against the canonical schema first, then written by
    :func:`write_log_chunks`, :data:`ROW_GROUP_ROWS` rows a row group: the key is checked and
    the file renamed into place under the dataset's lock (module docstring), so concurrent
    writers of one key write it once.
    """
    validate_table(with_meta(table, meta), where=f"log {meta.log!r}")
    batches = (pa.RecordBatch.from_arrays(
        [column.combine_chunks() for column in table.slice(lo, ROW_GROUP_ROWS).columns],
        schema=table.schema) for lo in range(0, max(table.num_rows, 1), ROW_GROUP_ROWS))
    return write_log_chunks(dataset, meta, batches)  # an empty table: one empty row group


def write_log_chunks(dataset: Path, meta: LogMeta, batches: Iterable[pa.RecordBatch], *,
                     replaced: list[str] | None = None) -> tuple[Path, bool]:
    """Write one log atomically from its rows in chunks, one Parquet row group each (so the
    whole table is never in memory); return ``(path, written)``, ``written`` False when a file
    with the same key is already in the dataset (nothing is changed then).

    Each chunk is validated against the canonical schema, ``t_s`` increasing across chunks
    too. Another version of the same log (module docstring) is replaced; its keys are appended
    to ``replaced`` when given. The batches are consumed only when the key is not yet in the
    dataset; they are written outside the dataset's lock, which is held for the second check
    and the rename only.
    """
    schema = with_meta(TRIAL_SCHEMA.empty_table(), meta).schema
    final = log_path(dataset, meta)
    where = f"log {meta.log!r}"

    def write(handle: BinaryIO) -> None:
        last = -math.inf
        with pq.ParquetWriter(handle, schema, compression="zstd", write_page_checksum=True,
                              write_statistics=True) as writer:
            for batch in batches:
                table = pa.Table.from_batches([batch], schema=TRIAL_SCHEMA)
                validate_table(table, where=where)
                t = batch.column(0)
                if len(t) and not t[0].as_py() > last:
                    raise DatasetError(f"{where}: t_s does not increase across chunks "
                                       f"(t = {t[0].as_py()} after {last})")
                if len(t):
                    last = t[len(t) - 1].as_py()
                writer.write_table(table.replace_schema_metadata(schema.metadata))

    with dataset_lock(dataset):
        finish_replacements(dataset)
        existing = find_key(dataset, meta.key)
        if existing is not None:  # this version is there: any other one goes
            dropped = _drop_others(dataset, meta, existing)
            if replaced is not None:
                replaced.extend(dropped)
    if existing is not None:
        return existing, False
    # The rows are computed and written outside the lock (a long log takes a while, and another
    # writer of the dataset need not wait for it); the check is repeated and the rename made
    # under the lock, so a key written meanwhile by another run is kept and this copy dropped.
    lock = dataset_lock(dataset)
    try:
        with atomic_output(final, temp_dir=dataset_temp_dir(dataset)) as tmp:
            with open(tmp, "wb") as handle:
                write(handle)
            pause_point("after-temp-write")
            lock.acquire()
            existing = find_key(dataset, meta.key)
            if existing is not None:
                raise _AlreadyWrittenError(existing)
            olds = [p for p in same_log(dataset, meta) if p != final]
            journal = _journal(dataset, meta.key, final, olds) if olds else None
        if journal is not None:  # the new version is in place: the old ones go
            _finish(dataset, journal)
            if replaced is not None:
                replaced.extend(p.stem for p in olds)
    except _AlreadyWrittenError as already:
        return already.path, False
    finally:
        if lock.is_locked:
            lock.release()
    return final, True


_JOURNAL_PREFIX = "replacing-"


def _drop_others(dataset: Path, meta: LogMeta, keep: Path) -> list[str]:
    olds = [p for p in same_log(dataset, meta) if p != keep]
    if olds:
        _finish(dataset, _journal(dataset, meta.key, keep, olds))
    return [p.stem for p in olds]


def keep_one_version(dataset: Path, meta: LogMeta, keep: Path) -> list[str]:
    """Delete every other version of the log of ``meta`` than the file ``keep`` (module
    docstring), under the dataset's lock; return their keys."""
    with dataset_lock(dataset):
        finish_replacements(dataset)
        return _drop_others(dataset, meta, keep) if keep.is_file() else []


def same_log(dataset: Path, meta: LogMeta) -> list[Path]:
    """The files of ``dataset`` holding a version of the log of ``meta`` (same source,
    campaign and manifest path), whatever their content key."""
    found = []
    pattern = (f"source={_part(meta.source)}/campaign={_part(meta.campaign)}/profile=*/eta=*/"
               "*.parquet")
    for path in sorted(Path(dataset).glob(pattern)):
        if path.name.startswith("."):
            continue
        try:
            metadata = pq.read_schema(path).metadata or {}
            other = json.loads(metadata[META_KEY])
        except (OSError, pa.ArrowException, KeyError, ValueError):
            continue  # unreadable: readers name it; it is not this log's version to replace
        if (other.get("source"), other.get("campaign"), other.get("log")) == (
                meta.source, meta.campaign, meta.log):
            found.append(path)
    return found


def _journal(dataset: Path, key: str, new: Path, olds: Sequence[Path]) -> Path:
    """Write the journal of a replacement (module docstring); return its path."""
    root = Path(dataset)
    path = dataset_temp_dir(dataset) / f"{_JOURNAL_PREFIX}{_part(key)}.json"
    doc = {"new": new.relative_to(root).as_posix(),
           "old": [p.relative_to(root).as_posix() for p in olds]}
    atomic.write_json(path, doc)
    return path


def _journals(dataset: Path) -> list[tuple[Path, Path, list[Path]]]:
    """``(journal, new, olds)`` of every replacement journal of ``dataset``."""
    folder = Path(dataset) / TEMP_DIR_NAME
    if not folder.is_dir():
        return []
    found = []
    for path in sorted(folder.glob(f"{_JOURNAL_PREFIX}*.json")):
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            new = Path(dataset) / doc["new"]
            olds = [Path(dataset) / old for old in doc["old"]]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        found.append((path, new, olds))
    return found


def _finish(dataset: Path, journal: Path) -> None:
    for path, new, olds in _journals(dataset):
        if path != journal:
            continue
        if new.is_file():
            for old in olds:
                with contextlib.suppress(FileNotFoundError):
                    old.unlink()
            for folder in {old.parent for old in olds}:
                atomic.fsync_folder(folder)
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def finish_replacements(dataset: Path) -> int:
    """Finish the replacements of log versions a killed writer left half done (module
    docstring): the old files of a journal whose new file is in place are deleted, a journal
    whose new file never landed is dropped. Call under the dataset's lock; return how many."""
    journals = _journals(dataset)
    for path, _, _ in journals:
        _finish(dataset, path)
    return len(journals)


def superseded(dataset: Path) -> set[Path]:
    """The files of ``dataset`` a replacement in progress has superseded (module docstring)."""
    return {old for _, new, olds in _journals(dataset) if new.is_file() for old in olds}


class _AlreadyWrittenError(Exception):
    """Another run wrote the key while this one wrote its copy (which is then dropped)."""

    def __init__(self, path: Path) -> None:
        super().__init__(str(path))
        self.path = path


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
    text = metadata[META_KEY]
    if metadata.get(META_SHA256_KEY) != hashlib.sha256(text).hexdigest().encode():
        raise DatasetError(
            f"{path}: the rigtwin.log metadata does not match its checksum (the file is corrupt, "
            "or older than the checksum): delete it and re-run the command that made it (ingest "
            "and simulate are safe to repeat)"
        )
    meta = LogMeta.from_json(text, where=str(path))
    validate_table(table, where=str(path))
    return LogRecord(path=path, meta=meta, table=table)


def iter_logs(dataset: Path) -> Iterator[LogRecord]:
    """Every log of ``dataset``, in a stable order (by path)."""
    dataset = Path(dataset)
    if not dataset.is_dir():
        raise DatasetError(f"{dataset}: no such dataset folder; make one with rigtwin ingest or "
                           "rigtwin simulate")
    gone = superseded(dataset)
    for path in sorted(dataset.glob("source=*/campaign=*/profile=*/eta=*/*.parquet")):
        if path.name.startswith(".") or path in gone:
            continue
        yield read_log(path)


def read_logs(dataset: Path) -> list[LogRecord]:
    """All logs of ``dataset`` as a list (see :func:`iter_logs`), each log once: two versions
    of one log (a dataset older than the one-version rule, or one copied together by hand) are
    refused as :func:`read_datasets` refuses them, so no command counts a log twice."""
    return read_datasets([Path(dataset)]).records


@dataclass(frozen=True, kw_only=True)
class DatasetUnion:
    """The logs of several datasets with every log counted once.

    ``by_dataset`` keeps, per dataset in the order given, the records that were not already seen in
    an earlier one (or earlier in the same one); ``duplicates`` counts, per dataset, the records
    left out because their content key was already taken, and ``notes`` says so in words.
    """

    by_dataset: tuple[tuple[Path, tuple[LogRecord, ...]], ...]
    duplicates: tuple[tuple[Path, int], ...]
    notes: tuple[str, ...]

    @property
    def records(self) -> list[LogRecord]:
        """Every unique record, in dataset order."""
        return [r for _, recs in self.by_dataset for r in recs]


def read_datasets(datasets: Sequence[Path]) -> DatasetUnion:
    """Read ``datasets`` counting each log once.

    A log is the same log when its content key is the same: a dataset given twice, or a re-ingest
    of the same recordings into another folder, adds nothing. A real conflict — one log (same
    source, campaign and log path) with *different* content in two places — raises
    :class:`~rigtwin.pipeline.errors.DatasetConflictError` naming both files: the report cannot
    know which recording is meant.
    """
    seen: dict[str, LogRecord] = {}
    by_identity: dict[tuple[str, str, str], LogRecord] = {}
    kept: list[tuple[Path, tuple[LogRecord, ...]]] = []
    duplicates: list[tuple[Path, int]] = []
    conflicts: list[str] = []
    sources_of_dups: dict[Path, set[Path]] = {}
    for dataset in datasets:
        dataset = Path(dataset)
        mine: list[LogRecord] = []
        dropped = 0
        for record in iter_logs(dataset):
            meta = record.meta
            first = seen.get(meta.key)
            if first is not None:
                dropped += 1
                sources_of_dups.setdefault(dataset, set()).add(_dataset_of(first.path))
                continue
            identity = (meta.source, meta.campaign, meta.log)
            other = by_identity.get(identity)
            if other is not None:
                conflicts.append(
                    f"log {meta.log!r} of campaign {meta.campaign!r} ({meta.source}) has "
                    f"different content in {other.path} and {record.path}"
                )
                continue
            seen[meta.key] = record
            by_identity[identity] = record
            mine.append(record)
        kept.append((dataset, tuple(mine)))
        duplicates.append((dataset, dropped))
    if conflicts:
        raise DatasetConflictError(
            "the datasets disagree about a log:\n  " + "\n  ".join(conflicts)
            + "\nremedy: keep one version of each log: re-run rigtwin ingest with the "
            "manifest as it is now (the version it writes replaces the others, docs/logs.md), "
            "delete the stale file, or give each re-recording its own log path or campaign "
            "name in the manifest"
        )
    notes = tuple(
        f"{dataset}: {n} log(s) already read from "
        f"{', '.join(sorted(map(str, sources_of_dups[dataset])))} (same content) counted once"
        for dataset, n in duplicates if n
    )
    return DatasetUnion(by_dataset=tuple(kept), duplicates=tuple(duplicates), notes=notes)


def _dataset_of(path: Path) -> Path:
    """The dataset folder of a log file (``DIR/source=…/campaign=…/profile=…/eta=…/key``)."""
    return path.parents[4]
