"""The sweep's result store: one Parquet file per chunk of candidates, keyed by content.

Layout of ``--out DIR``::

    DIR/sweep.json                       what was asked (grid, model, strikes, seed, parameters)
    DIR/results/chunk-<key>.parquet      rows of one chunk (``RESULT_SCHEMA``)
    DIR/optimum.json                     what the analysis found, for scripts
    DIR/designs.csv                      one row per design: feasibility, Cvr interval, verdicts
    DIR/index.html, DIR/figures/*.png    the page (``rigtwin.pipeline.sweep.page``)
    DIR/.rigtwin-output                  the folder's marker (``rigtwin.pipeline.storage.outputs``)
    DIR/.rigtwin-work/results/           chunks of a run not finished yet (hidden)

``<key>`` is :func:`chunk_key`: a hash of the sweep's fingerprint (model, strikes, seed,
parameters, variation, thresholds) and the candidates of the chunk. A run writes the chunks it
computes into the hidden work folder; at its end the whole folder is replaced in one swap
(:func:`rigtwin.pipeline.storage.outputs.owned_output`) by a new one whose ``results`` holds
exactly the run's chunks (links to the files, not copies), so ``DIR/results`` never mixes two
grids and the page never describes other rows than its own. A chunk already written (in
``results`` or in the work folder) is done: a re-run after an interruption computes only the
missing chunks, and a changed setting computes new chunks rather than mixing old rows in.
``DIR/results`` is a plain Parquet dataset (``pandas.read_parquet(DIR / "results")``).

Each chunk is written atomically (``rigtwin.pipeline.storage.atomic``): a hidden temporary file
in the same folder, fsync'ed, renamed into place, then the folder fsync'ed; a killed writer
leaves at most a ``.partial`` file, which the next run removes.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from rigtwin.pipeline.errors import DatasetError
from rigtwin.pipeline.storage.atomic import (
    atomic_write,
    make_folder,
    remove_stale_partials,
    write_failure,
)
from rigtwin.pipeline.storage.outputs import WORK_NAME
from rigtwin.pipeline.storage.schema import content_key
from rigtwin.pipeline.sweep.evaluate import RESULT_SCHEMA
from rigtwin.pipeline.sweep.grid import Candidate

__all__ = [
    "chunk_key",
    "chunk_path",
    "done_keys",
    "read_chunks",
    "remove_partials",
    "stage_chunks",
    "write_chunk",
    "write_csv",
]


def chunk_key(fingerprint: dict[str, Any], candidates: Sequence[Candidate]) -> str:
    """The content key of a chunk: the sweep's fingerprint and the designs it holds."""
    return content_key("rigtwin.sweep.chunk", fingerprint, [c.key for c in candidates])


def results_dir(out: Path) -> Path:
    return Path(out) / "results"


def work_dir(out: Path) -> Path:
    """Where a run writes the chunks it computes, until its outputs are swapped in."""
    return Path(out) / WORK_NAME / "results"


def chunk_path(out: Path, key: str) -> Path:
    """Where the chunk ``key`` is in ``out``: its published results, else the work folder
    (where a new chunk is written)."""
    published = results_dir(out) / f"chunk-{key}.parquet"
    return published if published.is_file() else work_dir(out) / f"chunk-{key}.parquet"


def done_keys(out: Path) -> set[str]:
    """Keys of the chunks already written in ``out`` (published or in the work folder)."""
    keys: set[str] = set()
    for folder in (results_dir(out), work_dir(out)):
        if folder.is_dir():
            keys |= {p.stem.removeprefix("chunk-") for p in folder.glob("chunk-*.parquet")}
    return keys


def write_chunk(out: Path, key: str, table: pa.Table) -> Path:
    """Write one chunk's rows atomically into the work folder (schema checked first); return
    its path."""
    if not table.schema.equals(RESULT_SCHEMA, check_metadata=False):
        raise DatasetError(f"chunk {key}: rows do not match the sweep result schema")
    final = work_dir(out) / f"chunk-{key}.parquet"
    atomic_write(final, lambda handle: pq.write_table(
        table, handle, compression="zstd", write_page_checksum=True))
    return final


def stage_chunks(out: Path, stage: Path, keys: Iterable[str]) -> None:
    """Put the chunks ``keys`` of ``out`` into ``stage/results`` (the new folder that replaces
    ``out``): hard links where the file system has them, else copies."""
    folder = make_folder(results_dir(stage))
    for key in keys:
        source = chunk_path(out, key)
        target = folder / source.name
        try:
            try:
                os.link(source, target)
            except OSError:  # no hard links here (or across these folders): a copy
                shutil.copyfile(source, target)
        except FileNotFoundError:
            raise DatasetError(f"{source}: chunk missing; re-run the same command to compute "
                               "it") from None
        except OSError as err:
            raise write_failure(target, err) from err


def write_csv(path: Path, frame: pd.DataFrame) -> None:
    """Write a table as CSV atomically (no index; floats in full precision)."""
    text = frame.to_csv(index=False, float_format="%.10g")
    atomic_write(Path(path), lambda handle: handle.write(text.encode()))


def remove_partials(out: Path) -> int:
    """Delete temporary files a killed run left in ``out``; return how many."""
    return remove_stale_partials(out) if Path(out).is_dir() else 0


def read_chunks(out: Path, keys: Iterable[str]) -> pd.DataFrame:
    """The rows of the chunks ``keys``, sorted by candidate and profile (scheduling-free order)."""
    frames = []
    for key in keys:
        path = chunk_path(out, key)
        try:
            table = pq.read_table(path, page_checksum_verification=True)
        except FileNotFoundError:
            raise DatasetError(f"{path}: chunk missing; re-run the same rigtwin sweep to compute "
                               "it") from None
        except (OSError, pa.ArrowException) as err:
            raise DatasetError(f"{path}: unreadable chunk ({err}); delete it and re-run the same "
                               "rigtwin sweep (only that chunk is recomputed)") from err
        if not table.schema.equals(RESULT_SCHEMA, check_metadata=False):
            raise DatasetError(f"{path}: not a rigtwin sweep chunk (schema differs); delete it "
                               "and re-run")
        frames.append(table.to_pandas())
    if not frames:
        return RESULT_SCHEMA.empty_table().to_pandas()
    frame = pd.concat(frames, ignore_index=True)
    return frame.sort_values(["candidate", "profile"], kind="stable").reset_index(drop=True)
