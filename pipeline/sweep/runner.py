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
from typing import TYPE_CHECKING

import pandas as pd

from rigtwin.pipeline import __version__
from rigtwin.pipeline.errors import SweepError
from rigtwin.pipeline.progress import progress_bar
from rigtwin.pipeline.storage.atomic import write_json
from rigtwin.pipeline.storage.outputs import claim_work_folder, owned_output
from rigtwin.pipeline.storage.schema import content_key
from rigtwin.pipeline.sweep.analysis import (
    DEFAULT_BOOTSTRAP,
    ForceLimit,
    SweepAnalysis,
    analyse,
    force_limit,
)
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
    stage_chunks,
    write_chunk,
    write_csv,
)
from rigtwin.twin.params import RigParams

if TYPE_CHECKING:
    from rigtwin.pipeline.sweep.identified import IdentifiedRig

__all__ = ["DESIGN_COLUMNS", "SweepOutcome", "design_table", "plan_chunks", "run_sweep"]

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
    base: RigParams | None = None
    """The rig the designs were set on (their test condition is compared with its)."""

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


DESIGN_COLUMNS: tuple[str, ...] = (
    "candidate", "status", "design_peak_force_max", "cvr", "cvr_ci95_low", "cvr_ci95_high",
    "cvr_diff_ci95_low", "cvr_diff_ci95_high", "indistinguishable", "ci_overlaps_best",
    "on_front", "n",
    "peak_force_mean", "peak_force_mean_se", "peak_force_max", "rms_power_mean",
    "rms_power_mean_se", "cvr_se", "knife_edges",
)
"""``designs.csv`` after the swept parameters: one row per design (its hyperbolic profile;
``design_peak_force_max`` over all three profiles), the analysis' verdicts beside it."""


def design_table(analysis: SweepAnalysis, spec: GridSpec) -> pd.DataFrame:
    """``designs.csv``: the swept parameters, then :data:`DESIGN_COLUMNS`, by candidate (on the
    identified rig, then ``rigtwin.pipeline.sweep.identified.PREDICTED_COLUMNS``)."""
    extra: tuple[str, ...] = ()
    if analysis.predicted is not None:
        from rigtwin.pipeline.sweep.identified import PREDICTED_COLUMNS

        extra = PREDICTED_COLUMNS
    return analysis.designs[[*(a.column for a in spec.swept), *DESIGN_COLUMNS, *extra]]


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
    max_force_n: float | None = None,
    n_boot: int = DEFAULT_BOOTSTRAP,
    replace: bool = False,
    identified: IdentifiedRig | None = None,
    pi_designs: int | None = None,
) -> SweepOutcome:
    """Evaluate every chunk of ``spec`` not yet in ``out``, analyse the rows, write the page.

    ``executor`` defaults to :class:`~rigtwin.pipeline.sweep.executors.InProcess`; it is not closed
    here. Progress (``rigtwin.pipeline.progress``: on a terminal) counts simulated strikes:
    candidates × strikes × 3 profiles. Designs whose peak force exceeds the rig's
    ``load_cell_range_n`` (or ``max_force_n``, where lower) are infeasible; ``n_boot`` bootstrap
    resamples, seeded by the sweep's seed, give the intervals (``rigtwin.pipeline.sweep.analysis``).
    The force limit and the bootstrap do not enter the chunk keys: changing them re-analyses
    without re-simulating.

    ``out`` must be new, empty or a sweep's folder (``rigtwin.pipeline.storage.outputs``); one
    holding a sweep of other chunks (another grid, model, strikes, seed…) is replaced only with
    ``replace`` (``--replace``), else refused before anything is written. The outputs replace
    the folder's in one swap at the end (``rigtwin.pipeline.sweep.store``).

    ``identified`` (``--identified``; ``config`` then runs its rig and variation): the
    recommendation and up to ``pi_designs`` more designs its verdicts name get prediction
    intervals, which decide feasibility too (``rigtwin.pipeline.sweep.identified``).
    """
    limit = force_limit(config.rig.load_cell_range_n, max_force_n)  # bad input fails first
    if n_boot < 1:
        raise SweepError(f"bootstrap resamples {n_boot}: need at least 1")
    out = Path(out)
    size = chunk_size or DEFAULT_CHUNK_SIZE[config.model]
    candidates = spec.candidates()
    chunks = plan_chunks(config, candidates, size)
    plan = content_key("rigtwin.sweep.plan", [k for k, _ in chunks])
    claim_work_folder(out, "sweep", plan=plan, replace=replace,
                      describe=f"grid {spec.text!r}, model {config.model}, "
                               f"{config.strikes} strikes, seed {config.seed}")
    remove_partials(out)
    executor = executor or InProcess()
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
        "force limit [N]": limit.describe(),
        "bootstrap": f"{n_boot} resamples, seed {config.seed}",
        "backend": f"{executor.name} ({executor.workers} worker(s))",
        "software_version": __version__,
        **(settings or {}),
    }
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
    if identified is None:
        analysis = analyse(results, limit=limit, n_boot=n_boot, seed=config.seed)
    else:
        analysis = _predicted_analysis(results, spec, config, identified, executor,
                                       limit=limit, n_boot=n_boot, pi_designs=pi_designs,
                                       progress=progress)
        checked = int(analysis.designs["pi_checked"].sum())
        info["prediction intervals"] = (
            f"95 %, {identified.draws} twins drawn per design from {identified.folder}, "
            f"{config.strikes} strikes each; {checked} designs computed")
    path = None
    # one swap: the run's chunks, sweep.json, the analysis and the page replace the folder whole
    with owned_output(out, "sweep", marker={"plan": plan, "settings": info["grid"]}) as stage:
        stage_chunks(out, stage, [k for k, _ in chunks])
        write_json(stage / "sweep.json", {**info, "fingerprint": config.fingerprint(),
                                          "chunk_keys": [k for k, _ in chunks]},
                   sort_keys=True, default=str)
        write_json(stage / "optimum.json", analysis.document(spec), sort_keys=True,
                   default=str)
        write_csv(stage / "designs.csv", design_table(analysis, spec))
        if page:
            info["elapsed_s (this run)"] = f"{elapsed:.1f}"
            info["chunks computed (this run)"] = len(computed)
            path = out / write_page(stage, analysis, spec=spec, settings=info,
                                    base=config.rig).relative_to(stage)
    return SweepOutcome(
        results=results,
        chunks=tuple(k for k, _ in chunks),
        computed=tuple(computed),
        elapsed_s=elapsed,
        strikes_computed=sum(sizes[k] for k in computed) * per_candidate,
        analysis=analysis,
        spec=spec,
        page=path,
        base=config.rig,
    )


def _predicted_analysis(results: pd.DataFrame, spec: GridSpec, config: SweepConfig,
                        identified: IdentifiedRig, executor: Executor, *, limit: ForceLimit,
                        n_boot: int, pi_designs: int | None, progress: bool) -> SweepAnalysis:
    """The analysis with the prediction intervals (``rigtwin.pipeline.sweep.identified``), on
    the sweep's own back-end where it offers a pool of futures (else here)."""
    from rigtwin.pipeline.sweep.identified import PI_DESIGNS, check_designs

    pool = getattr(executor, "pool", None)
    with progress_bar(unit="series", show=progress,
                      desc="sweep: prediction intervals (designs x profiles x twins)") as bar:
        return check_designs(results, spec, identified, strikes=config.strikes,
                             seed=config.seed, limit=limit, n_boot=n_boot,
                             budget=PI_DESIGNS if pi_designs is None else pi_designs,
                             executor=pool,
                             workers=executor.workers if pool is not None else 1,
                             tick=bar.update)
