"""The sweep driver: split the grid into content-keyed chunks, evaluate the missing ones, page.

The chunks are a fixed partition of the grid's candidates in grid order (``chunk_size`` each),
so the same sweep always forms the same chunks with the same keys: a re-run after an
interruption finds the chunks already written and computes only the rest, and a run on a Dask
cluster writes exactly the files a local run would.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from rigtwin.pipeline import __version__
from rigtwin.pipeline.errors import SweepError
from rigtwin.pipeline.progress import progress_bar
from rigtwin.pipeline.storage.atomic import write_json
from rigtwin.pipeline.sweep.analysis import argmin_cvr, pareto_front
from rigtwin.pipeline.sweep.evaluate import SweepConfig
from rigtwin.pipeline.sweep.executors import Executor, InProcess
from rigtwin.pipeline.sweep.grid import Candidate, GridSpec
from rigtwin.pipeline.sweep.page import write_page
from rigtwin.pipeline.sweep.settings import DEFAULT_CHUNK_SIZE
from rigtwin.pipeline.sweep.store import (
    chunk_key,
    done_keys,
    read_chunks,
    remove_partials,
    write_chunk,
)

__all__ = ["SweepOutcome", "plan_chunks", "run_sweep"]

PROFILES_PER_CANDIDATE = 3


@dataclass(frozen=True, kw_only=True)
class SweepOutcome:
    """What a sweep run did and found."""

    results: pd.DataFrame
    """Every row of the grid (candidate × profile), sorted by candidate and profile."""
    chunks: tuple[str, ...]
    computed: tuple[str, ...]
    """Keys of the chunks this run evaluated (the others were already in the store)."""
    elapsed_s: float
    strikes_computed: int
    optimum: pd.Series
    best_overall: pd.Series
    front: pd.DataFrame
    page: Path | None


def plan_chunks(
    config: SweepConfig, candidates: Sequence[Candidate], chunk_size: int
) -> list[tuple[str, list[Candidate]]]:
    """``(key, candidates)`` of every chunk, in grid order."""
    if chunk_size < 1:
        raise SweepError(f"--chunk-size {chunk_size}: need at least 1")
    fingerprint = config.fingerprint()
    out = []
    for start in range(0, len(candidates), chunk_size):
        chunk = list(candidates[start:start + chunk_size])
        out.append((chunk_key(fingerprint, chunk), chunk))
    return out


def run_sweep(
    spec: GridSpec,
    config: SweepConfig,
    out: Path,
    *,
    executor: Executor | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
    page: bool = True,
    settings: dict[str, object] | None = None,
) -> SweepOutcome:
    """Evaluate every chunk of ``spec`` not yet in ``out``, then write the page.

    ``executor`` defaults to :class:`~rigtwin.pipeline.sweep.executors.InProcess`; it is not closed
    here. Progress (``rigtwin.pipeline.progress``: on a terminal) counts simulated strikes:
    candidates × strikes × 3 profiles.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    remove_partials(out)
    executor = executor or InProcess()
    size = chunk_size or DEFAULT_CHUNK_SIZE[config.model]
    candidates = spec.candidates()
    chunks = plan_chunks(config, candidates, size)
    done = done_keys(out)
    todo = [(key, config, chunk) for key, chunk in chunks if key not in done]
    per_candidate = config.strikes * PROFILES_PER_CANDIDATE
    sizes = {key: len(chunk) for key, chunk in chunks}
    info: dict[str, object] = {
        "grid": spec.text,
        "candidates": len(candidates),
        "model": config.model,
        "strikes": config.strikes,
        "seed": config.seed,
        "chunk_size": size,
        "chunks": len(chunks),
        "backend": f"{executor.name} ({executor.workers} worker(s))",
        "software_version": __version__,
        **(settings or {}),
    }
    write_json(out / "sweep.json", {**info, "fingerprint": config.fingerprint(),
                                    "chunk_keys": [k for k, _ in chunks]},
               sort_keys=True, default=str)

    started = time.perf_counter()
    computed: list[str] = []
    total = len(candidates) * per_candidate
    initial = sum(sizes[k] for k, _ in chunks if k in done) * per_candidate
    with progress_bar(total=total, initial=initial, unit="strike", show=progress,
                      desc=f"sweep ({config.model}, {executor.name})", smoothing=0.1) as bar:
        for key, table in executor.run(todo):
            write_chunk(out, key, table)
            computed.append(key)
            bar.update(sizes[key] * per_candidate)
    elapsed = time.perf_counter() - started

    results = read_chunks(out, [k for k, _ in chunks])
    optimum = argmin_cvr(results)
    best = argmin_cvr(results, profile=None)
    front = pareto_front(results)
    path = None
    if page:
        info["elapsed_s (this run)"] = f"{elapsed:.1f}"
        info["chunks computed (this run)"] = len(computed)
        path = write_page(out, results, spec=spec, optimum=optimum, best_overall=best,
                          front=front, settings=info)
    return SweepOutcome(
        results=results,
        chunks=tuple(k for k, _ in chunks),
        computed=tuple(computed),
        elapsed_s=elapsed,
        strikes_computed=sum(sizes[k] for k in computed) * per_candidate,
        optimum=optimum,
        best_overall=best,
        front=front,
        page=path,
    )
