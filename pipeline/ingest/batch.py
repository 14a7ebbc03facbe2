"""``rigtwin ingest MANIFEST --dataset DIR``: every rig log of a campaign into the dataset.

Each log is read by the reader of its form (:data:`READERS`, a registry of name → reader behind
the :class:`~rigtwin.pipeline.ingest.base.LogReader` protocol) through the channel of each
signal (the manifest's ``[channels]``, the log's own ``[log.channels.*]``, ``[topics]``;
docs/logs.md Form 4 and docs/channels.md: the mapping applied is reported per log), checked,
aligned, resampled and split into collisions (``process.py``), and written as one canonical
trial table with ``source = "hardware"`` by
:func:`rigtwin.pipeline.storage.dataset.write_log_chunks` (atomic, keyed by content; the rows are
made and written a chunk at a time, docs/logs.md "How ingest streams").

Every log is validated on its own and every failure of every log is reported, together, at the
end; good logs land whatever happens to the others, a refused log leaves nothing behind, and the
exit status is 1 when any log was refused. The key of a log is a hash of its input files, its
manifest entry, the rig parameters, topics, channels, thresholds and the ingest's own format
version, so a re-run over the same inputs adds nothing (and skips the work). Inputs are only
ever read.
"""

from __future__ import annotations

import sys
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from tqdm import tqdm

from rigtwin.pipeline import __version__
from rigtwin.pipeline.errors import IngestError, OutputError
from rigtwin.pipeline.ingest.bags import McapFileReader, Ros1BagReader, Rosbag2Reader
from rigtwin.pipeline.ingest.base import (
    CHUNK_MESSAGES,
    LogReader,
    LogRefusedError,
    ReadContext,
    sha256_file,
)
from rigtwin.pipeline.ingest.channels import describe
from rigtwin.pipeline.ingest.csvtrio import CsvTrioReader
from rigtwin.pipeline.ingest.files import FilesReader
from rigtwin.pipeline.ingest.integrity import (
    format_checksum,
    outside_files,
    pin_digest,
    storage_named_by_metadata,
)
from rigtwin.pipeline.ingest.limits import RATE_MAX_HZ, RATE_MIN_HZ
from rigtwin.pipeline.ingest.process import CHUNK_SAMPLES, process
from rigtwin.pipeline.storage.atomic import make_folder, scratch_in
from rigtwin.pipeline.storage.dataset import (
    dataset_temp_dir,
    find_key,
    keep_one_version,
    read_log,
    remove_stale_partials,
    write_log_chunks,
)
from rigtwin.pipeline.storage.manifest import Channel, LogEntry, Manifest
from rigtwin.pipeline.storage.schema import LogMeta, content_key

__all__ = ["READERS", "LogResult", "detect_reader", "ingest", "summary"]

INGEST_FORMAT = "ingest/1"
"""Bumped when ingest would turn the same inputs into a different table."""

READERS: Mapping[str, LogReader] = {
    "csv": CsvTrioReader(),
    "files": FilesReader(),
    "mcap": McapFileReader(),
    "ros1": Ros1BagReader(),
    "rosbag2": Rosbag2Reader(),
}
"""Log forms of docs/logs.md, by name (sorted)."""


@dataclass(kw_only=True)
class LogResult:
    """What happened to one log: ``status`` is ``written``, ``present`` or ``refused``."""

    entry: LogEntry
    status: str
    form: str = ""
    key: str = ""
    path: str = ""
    collisions: int = 0
    complete: int = 0
    flags: list[str] = field(default_factory=list)
    clock_offset_s: float | None = None
    problems: list[str] = field(default_factory=list)
    channels: dict[str, Any] = field(default_factory=dict)
    """The mapping applied to each signal (docs/channels.md), for the ingest report."""
    unprotected: bool = False
    """Whether nothing protects the log's bytes: its format carries no checksum and the
    manifest pins no sha256 (docs/logs.md "Pinning a log")."""
    replaced: list[str] = field(default_factory=list)
    """Keys of the earlier versions of this log the dataset held, replaced by this one
    (docs/logs.md, "One version of each log")."""


def detect_reader(path: Path, channels: Mapping[str, Channel] | None = None) -> LogReader:
    """The reader for ``path`` (a folder log whose channels name files is read by those);
    raise LogRefusedError when no form matches."""
    if not path.exists():
        raise LogRefusedError(str(path), ["no such file or folder (paths are relative to the "
                                      "manifest's folder); fix [[log]] path"])
    bag = READERS["rosbag2"].detect(path)
    if not bag and path.is_dir() and any(c.is_file for c in (channels or {}).values()):
        return READERS["files"]
    for name, reader in READERS.items():
        if name != "files" and reader.detect(path):
            return reader
    raise LogRefusedError(str(path), [
        "not a log form rigtwin reads (docs/logs.md): expected a rosbag2 folder (metadata.yaml), "
        "a .mcap or .bag file, or a folder with robot.csv, environment.csv, load_cell.csv"])


def _key(manifest: Manifest, entry: LogEntry, hashes: Mapping[str, str], rate_hz: float) -> str:
    parts: list[Any] = [INGEST_FORMAT, dict(hashes), entry.as_dict(),
                        manifest.rig.as_flat_dict(), asdict(manifest.topics),
                        asdict(manifest.thresholds), rate_hz]
    channels = manifest.channels_for(entry)
    if any(not c.origin.startswith("[topics]") for c in channels.values()) or manifest.types:
        parts.append({k: c.as_dict() for k, c in sorted(channels.items())})
        parts.append(sorted(str(t) for t in manifest.types))
    return content_key(*parts)


def _channel_files(path: Path, channels: Mapping[str, Channel]) -> list[Path]:
    folder = path if path.is_dir() else path.parent
    return [folder / str(c.get("file")) for c in channels.values()
            if c.is_file and (folder / str(c.get("file"))).is_file()]


def _outside(manifest: Manifest, path: Path, reader: LogReader,
             channels: Mapping[str, Channel]) -> list[str]:
    """A refusal for every file the log would be read from that resolves outside the
    manifest's folder (docs/logs.md "Confinement"); empty when none does."""
    folder = path if path.is_dir() else path.parent
    named: list[tuple[Path, str]] = [(f, "a file of the log") for f in reader.files(path)]
    if reader.form == "rosbag2":
        named += [(f, "a storage file its metadata.yaml names")
                  for f in storage_named_by_metadata(path)]
    named += [(folder / str(c.get("file")), f"{c.origin} file = {c.get('file')!r}")
              for c in channels.values() if c.is_file]
    first: dict[Path, str] = {}
    for f, what in named:
        first.setdefault(f, what)
    bad = set(outside_files(manifest.root, first))
    return [f"{f}: {what} resolves outside the manifest's folder {manifest.root} (symlinks "
            "followed); move or copy it into that folder, or set [campaign] allow_outside = "
            "true" for f, what in first.items() if f in bad]


def _pin_problem(entry: LogEntry, path: Path, known: Mapping[Path, str]) -> str | None:
    """Why the log does not match its ``[[log]] sha256`` (``None``: it does, or none is given);
    ``known``: digests of files already read."""
    if entry.sha256 is None:
        return None
    actual = pin_digest(path, known)
    if actual == entry.sha256:
        return None
    what = "the digest of its files (docs/logs.md)" if path.is_dir() else "its SHA-256"
    return (f"{what} is {actual}, but [[log]] sha256 (manifest line {entry.line}) pins "
            f"{entry.sha256}: the raw log changed since it was pinned, or the pin is wrong; "
            "re-copy the log from the rig PC, or correct sha256")


def _integrity_note(entry: LogEntry, form: str, files: Sequence[Path]) -> dict[str, Any]:
    """What protects the log's bytes (docs/logs.md "Pinning a log"), for its notes."""
    checksum = format_checksum(form, files)
    note: dict[str, Any] = {"format_checksum": checksum or "none",
                            "sha256": "verified" if entry.sha256 else "not given"}
    if checksum is None and entry.sha256 is None:
        note["unprotected"] = (f"the {form} format carries no checksum and the manifest pins "
                               "no sha256: a changed byte would land as a changed sample; add "
                               "[[log]] sha256 to pin it")
    return note


def _present(entry: LogEntry, form: str, key: str, existing: Path, dataset: Path) -> LogResult:
    """The result for a log already in the dataset, with the counts stored in its file's
    metadata (so a re-run reports what the dataset holds rather than zeros); any other version
    of the log goes (docs/logs.md, "One version of each log")."""
    meta = read_log(existing).meta
    per = meta.quality.get("collisions", [])
    integrity = meta.quality.get("notes", {}).get("integrity", {})
    replaced = keep_one_version(dataset, meta, existing)
    return LogResult(entry=entry, status="present", form=form, key=key, path=str(existing),
                     replaced=replaced,
                     collisions=len(per), complete=sum(bool(c.get("complete")) for c in per),
                     flags=list(meta.quality.get("flags", [])),
                     clock_offset_s=meta.clock_offset_s,
                     unprotected="unprotected" in integrity and entry.sha256 is None)


def ingest_log(manifest: Manifest, entry: LogEntry, dataset: Path, *, rate_hz: float = 1000.0,
               decode: str = "bulk", chunk_messages: int = CHUNK_MESSAGES,
               chunk_samples: int = CHUNK_SAMPLES) -> LogResult:
    """Ingest one log of ``manifest``; never raises for bad input (the result says why).

    ``chunk_messages`` (bag messages decoded at a time) and ``chunk_samples`` (table rows made
    and written at a time) bound the memory; any sizes give the same file contents."""
    path = manifest.log_path(entry)
    where = f"{path} (manifest line {entry.line})"
    if entry.problems:
        return LogResult(entry=entry, status="refused",
                         problems=[f"{where}: {p}" for p in entry.problems])
    channels = manifest.channels_for(entry)
    try:
        reader = detect_reader(path, channels)
        outside = [] if manifest.allow_outside else _outside(manifest, path, reader, channels)
        if outside:
            return LogResult(entry=entry, status="refused",
                             problems=[f"{where}: {p}" for p in outside])
        files = tuple(dict.fromkeys([*reader.files(path), *_channel_files(path, channels),
                                     *manifest.types]))
        digests = {f: sha256_file(f) for f in files}
        pinned = _pin_problem(entry, path, digests)
        if pinned:
            return LogResult(entry=entry, status="refused", problems=[f"{where}: {pinned}"])
        hashes = {str(f.relative_to(manifest.root)) if f.is_relative_to(manifest.root)
                  else str(f): digest for f, digest in digests.items()}
        key = _key(manifest, entry, hashes, rate_hz)
        existing = find_key(dataset, key)
        if existing is not None:
            return _present(entry, reader.form, key, existing, dataset)
        ctx = ReadContext(rig=manifest.rig, topics=asdict(manifest.topics), decode=decode,
                          channels=channels, types=manifest.types,
                          onset_force_n=manifest.thresholds.onset_force_n,
                          chunk_messages=chunk_messages)
        raw = reader.read(path, ctx)
        raw = replace(raw, notes={**raw.notes,
                                  "integrity": _integrity_note(entry, raw.form,
                                                               reader.files(path))})
        form = raw.form
        done = process(raw, rig=manifest.rig, profile=entry.profile, eta=entry.eta,
                       damping_nms_per_rad=entry.damping_nms_per_rad,
                       thresholds=manifest.thresholds, rate_hz=rate_hz, where=where,
                       chunk_samples=chunk_samples)
        del raw  # what the rows still need, ``done`` holds; the rest is freed before writing
    except LogRefusedError as err:
        return LogResult(entry=entry, status="refused",
                         problems=[f"{where}: {p}" for p in err.problems])
    except OSError as err:
        return LogResult(entry=entry, status="refused",
                         problems=[f"{where}: cannot read ({err}); check the file's permissions"])
    except Exception as err:  # a reader's bug must not cost the batch its good logs
        frame = traceback.extract_tb(err.__traceback__)[-1]
        return LogResult(entry=entry, status="refused", problems=[
            f"{where}: unexpected {type(err).__name__} while reading it ({err}) at "
            f"{Path(frame.filename).name}:{frame.lineno}; nothing of it was written. This is "
            "a form or a defect rigtwin does not handle yet: please report it with the log"])
    meta = LogMeta(
        source="hardware", campaign=manifest.name, log=entry.path, profile=entry.profile,
        eta=entry.eta, damping_nms_per_rad=entry.damping_nms_per_rad,
        params=manifest.rig.as_flat_dict(), key=key, software_version=__version__,
        inputs=hashes, manifest_entry={**entry.as_dict(), "line": entry.line,
                                       "manifest": str(manifest.path)},
        clock_offset_s=done.clock_offset_s, quality=done.quality,
        thresholds=asdict(manifest.thresholds))
    replaced: list[str] = []
    out, written = write_log_chunks(dataset, meta, done.batches(), replaced=replaced)
    return LogResult(entry=entry, status="written" if written else "present", form=form,
                     replaced=replaced,
                     key=key, path=str(out), collisions=len(done.collisions),
                     complete=sum(c.complete for c in done.collisions), flags=done.flags,
                     clock_offset_s=done.clock_offset_s,
                     channels=dict(done.quality.get("channels", {})),
                     unprotected="unprotected" in done.quality["notes"]["integrity"])


def ingest(manifest: Manifest, dataset: Path, *, rate_hz: float = 1000.0, decode: str = "bulk",
           progress: bool | None = None) -> list[LogResult]:
    """Ingest every log of ``manifest`` into ``dataset``; one result per log, in manifest order.

    Temporary files and working copies a killed earlier run left in the dataset's temporary
    folder are removed first; another ingest's live ones stay, so two ingests may run into one
    dataset at once (each log lands once: see
    :func:`~rigtwin.pipeline.storage.dataset.write_log_chunks`).
    Working copies of bags are made in that folder too.
    """
    if not RATE_MIN_HZ <= rate_hz <= RATE_MAX_HZ:
        raise IngestError(f"rate_hz = {rate_hz!r} (--rate-hz) is outside the allowed range, "
                          f"{RATE_MIN_HZ:g} to {RATE_MAX_HZ:g} Hz")
    dataset = make_folder(Path(dataset))
    remove_stale_partials(dataset)
    results = []
    disable = None if progress is None else not progress  # None: only on a terminal
    with scratch_in(dataset_temp_dir(dataset)):
        for i, entry in enumerate(tqdm(manifest.logs, desc="ingest", unit="log",
                                       disable=disable, file=sys.stderr)):
            try:
                results.append(ingest_log(manifest, entry, dataset, rate_hz=rate_hz,
                                          decode=decode))
            except OutputError as err:
                raise _stopped(err, manifest, entry, i, results, dataset) from err
    return results


def _stopped(err: OutputError, manifest: Manifest, entry: LogEntry, index: int,
             results: Sequence[LogResult], dataset: Path) -> OutputError:
    """The error that ends a batch whose dataset refused a write (docs/logs.md): a full disk, a
    read-only file system or a permission is the destination's, not the log's, so the batch
    stops there; what landed before stays, nothing of this log was written."""
    landed = sum(r.status in ("written", "present") for r in results)
    rest = len(manifest.logs) - index - 1
    return OutputError(
        f"{err}\ningest stopped at log {entry.path!r} ({index + 1} of {len(manifest.logs)}): "
        f"nothing of it was written; {landed} log(s) before it are in {dataset} and stay, "
        f"{rest} log(s) after it were not read. Once the remedy above is applied, run the same "
        "rigtwin ingest again: the logs already in the dataset are not written twice")


def summary(results: Sequence[LogResult]) -> str:
    """The end-of-run summary: one line per log, totals, then every refused log and why."""
    lines = []
    for r in results:
        offset = "" if r.clock_offset_s is None else f" clock_offset={r.clock_offset_s:+.4f}s"
        flags = f" flags={','.join(r.flags)}" if r.flags else ""
        detail = "" if r.status == "refused" else (
            f" {r.form} collisions={r.collisions} complete={r.complete}{offset}{flags}")
        lines.append(f"{r.status:8s} {r.entry.path}{detail}")
        if r.replaced:
            lines.append(f"         replaced its earlier version {', '.join(r.replaced)} by "
                         f"{r.key} (its inputs or settings changed; docs/logs.md)")
        lines.extend(f"         {describe(name, m)}" for name, m in r.channels.items())
    n = {s: sum(r.status == s for r in results) for s in ("written", "present", "refused")}
    lines.append(f"logs: {len(results)} ({n['written']} written, {n['present']} already in the "
                 f"dataset, {n['refused']} refused); collisions: "
                 f"{sum(r.collisions for r in results)}; flagged logs: "
                 f"{sum(bool(r.flags) for r in results)}")
    bare = sum(r.unprotected for r in results)
    if bare:
        lines.append(f"unprotected: {bare} log{'s' if bare > 1 else ''} in a format without a "
                     "checksum (sqlite3, ROS 1, CSV, TDMS, MCAP with CRC 0) and no [[log]] "
                     "sha256: a changed byte would land unnoticed (docs/logs.md, \"Pinning a "
                     "log\")")
    return "\n".join(lines)
