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
from tqdm import tqdm

from rigtwin.pipeline import __version__
from rigtwin.pipeline.errors import PipelineError
from rigtwin.pipeline.sweep import store
from rigtwin.pipeline.sweep.analysis import (
    DEFAULT_BOOTSTRAP,
    SweepAnalysis,
    analyse,
    force_limit,
)
from rigtwin.pipeline.sweep.evaluate import SweepConfig
from rigtwin.pipeline.sweep.executors import Executor, InProcess
from rigtwin.pipeline.sweep.grid import Candidate, GridSpec
from rigtwin.pipeline.sweep.page import on_edge, write_page

__all__ = ["DEFAULT_CHUNK_SIZE", "DESIGN_COLUMNS", "SweepOutcome", "design_table", "plan_chunks",
           "run_sweep"]

DEFAULT_CHUNK_SIZE: dict[str, int] = {"paper": 50, "physical": 2, "twin": 4}
"""Candidates per chunk by model. The paper model's batched integrator costs little more for 50
trials than for one (it is vectorised over them), so its chunks are large; the ODE and PyBullet
run one series at a time, so small chunks balance the workers and lose little on interruption."""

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
    analysis: SweepAnalysis
    """Feasibility, intervals, the indistinguishable set and the front
    (``rigtwin.pipeline.sweep.analysis``)."""
    spec: GridSpec
    page: Path | None

    @property
    def optimum(self) -> pd.Series | None:
        """The feasible design of smallest ``Cvr``; ``None`` where no design is feasible."""
        return self.analysis.optimum

    @property
    def best_overall(self) -> pd.Series | None:
        """The row of smallest ``Cvr`` of the feasible designs, the constants included."""
        return self.analysis.best_including_constants

    @property
    def front(self) -> pd.DataFrame:
        return self.analysis.front

    def summary(self) -> list[str]:
        """What the sweep found, in a few lines for the terminal (the page's first screen)."""
        a = self.analysis
        lines = [f"feasible: {a.n_feasible} of {a.n_designs} designs, {a.n_infeasible} "
                 "infeasible" + (f", {a.n_unmeasured} unmeasured" if a.n_unmeasured else "")
                 + f" (peak force of any strike and profile above {a.limit.describe()})"]
        best = a.optimum
        if best is None:
            lines.append(f"argmin Cvr: none: {a.note}")
        else:
            params = ", ".join(f"{x.name}={float(best[x.column]):.4g}" for x in self.spec.axes)
            lines.append(
                f"argmin Cvr: {params}: Cvr = {float(best['cvr']):.4g} (95 % CI "
                f"{float(best['cvr_ci95_low']):.4g} to {float(best['cvr_ci95_high']):.4g}), "
                f"peak force {float(best['peak_force_mean']):.4g} N (max "
                f"{float(best['design_peak_force_max']):.4g} N), RMS power "
                f"{float(best['rms_power_mean']):.4g} W")
            lines.append(f"indistinguishable from it: {len(a.indistinguishable)} of "
                         f"{a.n_feasible} feasible designs, the best included (paired bootstrap "
                         f"of the Cvr difference, 95 %); {len(a.overlapping)} have a Cvr "
                         "interval overlapping its")
            if a.margin_note:
                lines.append(f"note: {a.margin_note}")
            edges = on_edge(self.spec, best)
            if edges:
                lines.append(f"note: the optimum is on the grid's edge ({', '.join(edges)}); "
                             "widen that range")
        dropped = ", ".join(o.objective for o in a.dropped_objectives)
        over = ", ".join(a.kept_objectives) or "no objective"
        front = (f"Pareto front: {len(a.front)} designs over {over}"
                 + (f" (dropped, spread below their noise: {dropped})" if dropped else "")
                 if a.n_feasible else "Pareto front: none (no feasible design)")
        lines.append(front + (f"; page: {self.page}" if self.page is not None else ""))
        return lines


DESIGN_COLUMNS: tuple[str, ...] = (
    "candidate", "status", "design_peak_force_max", "cvr", "cvr_ci95_low", "cvr_ci95_high",
    "cvr_diff_ci95_low", "cvr_diff_ci95_high", "indistinguishable", "ci_overlaps_best",
    "on_front", "n",
    "peak_force_mean", "peak_force_mean_se", "peak_force_max", "rms_power_mean",
    "rms_power_mean_se", "cvr_se",
)
"""``designs.csv`` after the swept parameters: one row per design (its hyperbolic profile;
``design_peak_force_max`` over all three profiles), the analysis' verdicts beside it."""


def design_table(analysis: SweepAnalysis, spec: GridSpec) -> pd.DataFrame:
    """``designs.csv``: the swept parameters, then :data:`DESIGN_COLUMNS`, by candidate."""
    return analysis.designs[[*(a.column for a in spec.swept), *DESIGN_COLUMNS]]


def plan_chunks(
    config: SweepConfig, candidates: Sequence[Candidate], chunk_size: int
) -> list[tuple[str, list[Candidate]]]:
    """``(key, candidates)`` of every chunk, in grid order."""
    if chunk_size < 1:
        raise PipelineError(f"--chunk-size {chunk_size}: need at least 1")
    fingerprint = config.fingerprint()
    out = []
    for start in range(0, len(candidates), chunk_size):
        chunk = list(candidates[start:start + chunk_size])
        out.append((store.chunk_key(fingerprint, chunk), chunk))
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
    max_force_n: float | None = None,
    n_boot: int = DEFAULT_BOOTSTRAP,
) -> SweepOutcome:
    """Evaluate every chunk of ``spec`` not yet in ``out``, analyse the rows, write the page.

    ``executor`` defaults to :class:`~rigtwin.pipeline.sweep.executors.InProcess`; it is not closed
    here. Progress (tqdm, on stderr) counts simulated strikes: candidates × strikes × 3
    profiles. Designs whose peak force exceeds the rig's ``load_cell_range_n`` (or
    ``max_force_n``, where lower) are infeasible; ``n_boot`` bootstrap resamples, seeded by the
    sweep's seed, give the intervals (``rigtwin.pipeline.sweep.analysis``). The force limit and
    the bootstrap do not enter the chunk keys: changing them re-analyses without re-simulating.
    """
    limit = force_limit(config.rig.load_cell_range_n, max_force_n)  # bad input fails first
    if n_boot < 1:
        raise PipelineError(f"bootstrap resamples {n_boot}: need at least 1")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    store.remove_partials(out)
    executor = executor or InProcess()
    size = chunk_size or DEFAULT_CHUNK_SIZE[config.model]
    candidates = spec.candidates()
    chunks = plan_chunks(config, candidates, size)
    done = store.done_keys(out)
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
        "force limit [N]": limit.describe(),
        "bootstrap": f"{n_boot} resamples, seed {config.seed}",
        "backend": f"{executor.name} ({executor.workers} worker(s))",
        "software_version": __version__,
        **(settings or {}),
    }
    store.write_json(out / "sweep.json", {**info, "fingerprint": config.fingerprint(),
                                          "chunk_keys": [k for k, _ in chunks]})

    started = time.perf_counter()
    computed: list[str] = []
    total = len(candidates) * per_candidate
    initial = sum(sizes[k] for k, _ in chunks if k in done) * per_candidate
    with tqdm(total=total, initial=initial, unit="strike", disable=not progress,
              desc=f"sweep ({config.model}, {executor.name})", smoothing=0.1) as bar:
        for key, table in executor.run(todo):
            store.write_chunk(out, key, table)
            computed.append(key)
            bar.update(sizes[key] * per_candidate)
    elapsed = time.perf_counter() - started

    results = store.read_chunks(out, [k for k, _ in chunks])
    analysis = analyse(results, limit=limit, n_boot=n_boot, seed=config.seed)
    store.write_json(out / "optimum.json", analysis.document(spec))
    store.write_csv(out / "designs.csv", design_table(analysis, spec))
    path = None
    if page:
        info["elapsed_s (this run)"] = f"{elapsed:.1f}"
        info["chunks computed (this run)"] = len(computed)
        path = write_page(out, analysis, spec=spec, settings=info)
    return SweepOutcome(
        results=results,
        chunks=tuple(k for k, _ in chunks),
        computed=tuple(computed),
        elapsed_s=elapsed,
        strikes_computed=sum(sizes[k] for k in computed) * per_candidate,
        analysis=analysis,
        spec=spec,
        page=path,
    )
