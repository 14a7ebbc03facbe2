"""Simulated runs → dataset entries, and the paper's protocol (§VI, Table I).

A *run* is one simulated log: one condition ``(profile, eta, damping)``, ``N`` strikes, one model
(``rigtwin.twin.get_simulator``: ``twin``, ``physical``, ``paper``). :class:`RunSpec` says
everything that determines it; its content key names the dataset file, so a run already in the
dataset is read back instead of simulated again, and re-running adds nothing.

- :func:`run_conditions` runs a list of conditions (a campaign manifest's, or any);
- :func:`run_protocol` runs the paper's protocol: the hyperbolic profile at
  η ∈ {0, 0.5, 1, 1.5} first, then the peak and medium constants ``cp(η)``, ``cm(η)`` derived from
  those runs by the Table I procedure (:func:`rigtwin.pipeline.analysis.metrics.derive_constants`).

Each condition gets its own strike variation (``twin/variation.py``) with a sub-seed derived
from the run's seed and the condition, so conditions differ but every run is reproducible.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import as_completed
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rigtwin import twin
from rigtwin.pipeline import __version__
from rigtwin.pipeline.analysis.metrics import (
    CONSTANT_DECIMALS,
    PAPER_TABLE_I,
    derive_constants,
    summary_table,
    trials_table,
)
from rigtwin.pipeline.analysis.segment import SegmentThresholds
from rigtwin.pipeline.errors import SimulateError
from rigtwin.pipeline.pool import process_pool
from rigtwin.pipeline.progress import progress_bar
from rigtwin.pipeline.storage.dataset import find_key, read_log, write_log
from rigtwin.pipeline.storage.schema import LogMeta, content_key, derive_seed, table_from_signals
from rigtwin.twin.damping import make_profile
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import Signals, Simulator
from rigtwin.twin.variation import StrikeVariation

__all__ = [
    "CONSTANT_DECIMALS",
    "PROTOCOL_CAMPAIGN",
    "PROTOCOL_ETAS",
    "Condition",
    "ProtocolResult",
    "RunResult",
    "RunSpec",
    "condition_seed",
    "format_constants",
    "format_summary",
    "get_simulator",
    "run_conditions",
    "run_protocol",
    "run_spec",
]

PROTOCOL_ETAS: tuple[float, ...] = (0.0, 0.5, 1.0, 1.5)
"""The paper's η values (§VI)."""

PROTOCOL_CAMPAIGN = "paper-protocol"
"""``campaign`` of protocol runs (no manifest)."""


def get_simulator(model: str) -> Simulator:
    """The simulator registered as ``model`` (``rigtwin.twin.SIMULATORS``)."""
    try:
        return twin.get_simulator(model)
    except twin.UnknownSimulatorError as err:
        raise SimulateError(f"{err}; rigtwin knows {', '.join(twin.SIMULATORS)}") from err


@dataclass(frozen=True, kw_only=True)
class Condition:
    """A condition as a manifest states it: profile, η, the constant damping (None: hyperbolic)."""

    profile: str
    eta: float
    damping_nms_per_rad: float | None = None

    @classmethod
    def of(cls, value: Condition | tuple[str, float, float | None] | Any) -> Condition:
        if isinstance(value, Condition):
            return value
        if isinstance(value, tuple):
            profile, eta, damping = value
            return cls(profile=profile, eta=float(eta),
                       damping_nms_per_rad=None if damping is None else float(damping))
        return cls(profile=value.profile, eta=float(value.eta),
                   damping_nms_per_rad=value.damping_nms_per_rad)

    def name(self) -> str:
        """``hyperbolic_eta0.5``, ``peak_constant_eta0.5_c1.0132``."""
        text = f"{self.profile}_eta{self.eta:g}"
        if self.damping_nms_per_rad is not None:
            text += f"_c{self.damping_nms_per_rad:g}"
        return text


def condition_seed(seed: int, condition: Condition, *, common_strikes: bool = False) -> int:
    """A sub-seed for ``condition``: different per ``(profile, eta)``, fixed by ``seed``.

    The constant damping is left out on purpose: it is *derived* (Table I), so two models that
    agree to within a rounding step still draw the same strikes, and constant runs at one
    ``(profile, eta)`` that differ only in damping see the same strikes.

    ``common_strikes``: every profile at one η gets the same sub-seed, so the hyperbolic, medium
    and peak runs meet the same strike-to-strike variation (common random numbers) and their
    differences are the profiles', not the draws'.
    """
    profile = "*" if common_strikes else condition.profile
    return derive_seed("condition-seed/1", int(seed), profile, float(condition.eta), bits=32)


@dataclass(frozen=True, kw_only=True)
class RunSpec:
    """Everything that determines one simulated run (and its dataset entry)."""

    model: str
    source: str
    campaign: str
    condition: Condition
    params: RigParams
    n_collisions: int
    seed: int
    """The run's own (sub-)seed, given to its :class:`StrikeVariation`."""
    variation: StrikeVariation
    sample_rate_hz: float = 1000.0
    thresholds: SegmentThresholds = field(default_factory=SegmentThresholds)
    protocol_seed: int | None = None
    """The seed the sub-seed came from (``rigtwin simulate --seed``)."""
    common_strikes: bool = False
    """Whether the sub-seed is shared by every profile at this η (:func:`condition_seed`); stored
    in the run's metadata as ``"paired"``."""

    @property
    def log(self) -> str:
        """The run's name, the ``log`` of its rows: ``<source>/<condition>``."""
        return f"{self.source}/{self.condition.name()}"

    @property
    def duration_s(self) -> float:
        """Long enough for ``n_collisions`` strikes with their full windows."""
        return self.params.trajectory.duration_for(self.n_collisions,
                                                   window_s=self.thresholds.window_s)

    @property
    def key(self) -> str:
        """Content key of every input that determines the run's signals."""
        c = self.condition
        return content_key(
            "simulate/1", self.model, self.source, self.campaign, self.log, c.profile, c.eta,
            c.damping_nms_per_rad, self.params.as_flat_dict(), asdict(self.variation),
            self.n_collisions, self.duration_s, self.sample_rate_hz,
        )

    def meta(self, info: Mapping[str, Any]) -> LogMeta:
        """The run's :class:`LogMeta` (``info``: the simulator's ``Signals.info``)."""
        c = self.condition
        return LogMeta(
            source=self.source,
            campaign=self.campaign,
            log=self.log,
            profile=c.profile,
            eta=c.eta,
            damping_nms_per_rad=c.damping_nms_per_rad,
            params=self.params.as_flat_dict(),
            key=self.key,
            manifest_entry={},
            run={
                "model": self.model,
                "simulator": self.source,
                "seed": self.seed,
                "protocol_seed": self.protocol_seed,
                "paired": self.common_strikes,
                "variation": asdict(self.variation),
                "n_collisions": self.n_collisions,
                "duration_s": self.duration_s,
                "sample_rate_hz": self.sample_rate_hz,
                "info": _jsonable(info),
            },
            thresholds=self.thresholds.as_dict(),
        )


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


def run_spec(
    condition: Condition | tuple[str, float, float | None],
    params: RigParams,
    *,
    model: str = "twin",
    source: str | None = None,
    campaign: str = PROTOCOL_CAMPAIGN,
    n_collisions: int = 10,
    seed: int = 0,
    variation: StrikeVariation | None = None,
    sample_rate_hz: float = 1000.0,
    thresholds: SegmentThresholds | None = None,
    common_strikes: bool = False,
) -> RunSpec:
    """The :class:`RunSpec` of one condition; ``variation`` (default: ``StrikeVariation()``)
    gets the condition's sub-seed (:func:`condition_seed`, ``common_strikes`` passed on)."""
    if n_collisions < 1:
        raise SimulateError(f"n_collisions = {n_collisions} must be >= 1")
    cond = Condition.of(condition)
    sub = condition_seed(seed, cond, common_strikes=common_strikes)
    return RunSpec(
        model=model,
        source=source if source is not None else get_simulator(model).name,
        campaign=campaign,
        condition=cond,
        params=params,
        n_collisions=n_collisions,
        seed=sub,
        variation=replace(variation if variation is not None else StrikeVariation(), seed=sub),
        sample_rate_hz=sample_rate_hz,
        thresholds=thresholds or SegmentThresholds(),
        protocol_seed=seed,
        common_strikes=common_strikes,
    )


def simulate_spec(spec: RunSpec, simulator: Simulator | None = None) -> Signals:
    """Run ``spec`` (no I/O). Top level so a process pool can call it."""
    sim = simulator if simulator is not None else get_simulator(spec.model)
    c = spec.condition
    try:
        profile = make_profile(c.profile, eta=c.eta, params=spec.params,
                               damping_nms_per_rad=c.damping_nms_per_rad)
        return sim(spec.params, profile, duration_s=spec.duration_s, variation=spec.variation,
                   sample_rate_hz=spec.sample_rate_hz)
    except ParameterError as err:
        raise SimulateError(f"run {spec.log!r} ({spec.campaign}): {err}") from err


@dataclass(frozen=True, kw_only=True, eq=False)
class RunResult:
    """One run: its spec, metadata and signals, and where it is in the dataset (if anywhere)."""

    spec: RunSpec
    meta: LogMeta
    signals: Signals
    path: Path | None
    written: bool
    """False when the run was already in the dataset (read back, not simulated)."""


def run_conditions(
    conditions: Iterable[Condition | tuple[str, float, float | None]],
    params: RigParams,
    *,
    model: str = "twin",
    campaign: str = PROTOCOL_CAMPAIGN,
    n_collisions: int = 10,
    seed: int = 0,
    dataset: Path | None = None,
    variation: StrikeVariation | None = None,
    sample_rate_hz: float = 1000.0,
    thresholds: SegmentThresholds | None = None,
    workers: int = 1,
    progress: bool = False,
    simulator: Simulator | None = None,
    desc: str = "simulate",
    common_strikes: bool = False,
) -> list[RunResult]:
    """Run each condition (``(profile, eta, damping)`` or a manifest ``LogEntry``-like) once.

    With ``dataset``, a run whose key is already there is read back, the others are written
    (``rigtwin.pipeline.storage.dataset.write_log``, atomic) as they finish. ``workers > 1`` runs
    conditions in a process pool (``rigtwin.pipeline.pool``; the simulator is made in each worker
    from ``model``).
    ``simulator`` replaces the registry's (tests); its ``name`` is the ``source``.
    ``common_strikes``: see :func:`condition_seed`. Results keep the order of ``conditions``.
    """
    source = simulator.name if simulator is not None else None
    specs = [
        run_spec(c, params, model=model, source=source, campaign=campaign,
                 n_collisions=n_collisions, seed=seed, variation=variation,
                 sample_rate_hz=sample_rate_hz, thresholds=thresholds,
                 common_strikes=common_strikes)
        for c in conditions
    ]
    results: list[RunResult | None] = [None] * len(specs)
    todo: list[int] = []
    for i, spec in enumerate(specs):
        existing = find_key(dataset, spec.key) if dataset is not None else None
        if existing is None:
            todo.append(i)
            continue
        record = read_log(existing)
        if record.meta.software_version != __version__:
            warnings.warn(
                f"{existing}: re-using a run made by rigtwin {record.meta.software_version} "
                f"(this is {__version__}); use a new dataset to recompute it",
                stacklevel=2,
            )
        results[i] = RunResult(spec=spec, meta=record.meta, signals=record.signals(),
                               path=existing, written=False)

    def finish(i: int, signals: Signals) -> None:
        spec = specs[i]
        meta = spec.meta(signals.info)
        path, written = None, True
        if dataset is not None:
            path, written = write_log(dataset, meta, table_from_signals(signals, meta))
        results[i] = RunResult(spec=spec, meta=meta, signals=signals, path=path, written=written)

    with progress_bar(total=len(specs), initial=len(specs) - len(todo), desc=desc, unit="run",
                      show=progress, leave=False) as bar:
        if workers > 1 and len(todo) > 1 and simulator is None:
            with process_pool(min(workers, len(todo)), preload=(__name__,)) as pool:
                futures = {pool.submit(simulate_spec, specs[i]): i for i in todo}
                for future in as_completed(futures):
                    finish(futures[future], future.result())
                    bar.update()
        else:
            for i in todo:
                finish(i, simulate_spec(specs[i], simulator))
                bar.update()
    return [r for r in results if r is not None]


@dataclass(frozen=True, kw_only=True, eq=False)
class ProtocolResult:
    """The protocol's runs (hyperbolic first) and the derived constants (Table I)."""

    runs: list[RunResult]
    constants: pd.DataFrame
    """:data:`rigtwin.pipeline.analysis.metrics.CONSTANTS_COLUMNS`, with the paper's Table I
    beside."""

    @property
    def written(self) -> int:
        return sum(r.written for r in self.runs)

    def trials(self) -> pd.DataFrame:
        """The trials of every run (:func:`rigtwin.pipeline.analysis.metrics.trials_table`)."""
        return trials_table((r.signals, r.meta) for r in self.runs)


def run_protocol(
    params: RigParams | None = None,
    *,
    model: str = "twin",
    n_collisions: int = 10,
    seed: int = 0,
    dataset: Path | None = None,
    etas: Sequence[float] = PROTOCOL_ETAS,
    campaign: str = PROTOCOL_CAMPAIGN,
    variation: StrikeVariation | None = None,
    sample_rate_hz: float = 1000.0,
    thresholds: SegmentThresholds | None = None,
    workers: int = 1,
    progress: bool = False,
    simulator: Simulator | None = None,
    on_constants: Callable[[pd.DataFrame], None] | None = None,
    common_strikes: bool = False,
    published_constants: bool = False,
) -> ProtocolResult:
    """The paper's protocol (§VI, Table I) on one model.

    1. the hyperbolic profile at every η;
    2. ``cp(η)`` = mean damping at the peak displacement over those runs' complete collisions,
       ``cm(η) = (cp + c0)/2`` (rounded to :data:`CONSTANT_DECIMALS`);
    3. the peak- and medium-constant profiles at those dampings.

    ``on_constants`` is called with the constants table between steps 2 and 3;
    ``common_strikes`` gives every profile at one η the same strikes (:func:`condition_seed`).
    ``published_constants`` runs Table I's measured ``cp``, ``cm`` in step 3 instead of the
    derived ones, as the paper did for Table II and Fig. 4 (Fig. 4's caption: "found from the
    first set of experiments"); every η must then be one of Table I's.
    """
    if published_constants:
        missing = [e for e in etas if not any(math.isclose(e, k) for k in PAPER_TABLE_I)]
        if missing:
            raise SimulateError(
                "--constants published: Table I has no constants at η = "
                f"{', '.join(f'{e:g}' for e in missing)}; use --constants derived")
    params = params or RigParams()
    common: dict[str, Any] = {
        "model": model, "campaign": campaign, "n_collisions": n_collisions, "seed": seed,
        "dataset": dataset, "variation": variation, "sample_rate_hz": sample_rate_hz,
        "thresholds": thresholds, "workers": workers, "progress": progress,
        "simulator": simulator, "common_strikes": common_strikes,
    }
    hyper = run_conditions([("hyperbolic", eta, None) for eta in etas], params,
                           desc="hyperbolic", **common)
    trials = trials_table((r.signals, r.meta) for r in hyper)
    constants = derive_constants(trials, c0_nms_per_rad=params.c0_nms_per_rad, etas=etas)
    if on_constants is not None:
        on_constants(constants)
    conditions: list[tuple[str, float, float | None]] = []
    which = ("paper_cp_nms_per_rad", "paper_cm_nms_per_rad") if published_constants else (
        "cp_nms_per_rad", "cm_nms_per_rad")
    for row in constants.itertuples(index=False):
        conditions.append(("peak_constant", float(row.eta),
                           round(float(getattr(row, which[0])), CONSTANT_DECIMALS)))
        conditions.append(("medium_constant", float(row.eta),
                           round(float(getattr(row, which[1])), CONSTANT_DECIMALS)))
    constant_runs = run_conditions(conditions, params, desc="constants", **common)
    return ProtocolResult(runs=[*hyper, *constant_runs], constants=constants)


def format_constants(constants: pd.DataFrame) -> str:
    """Table I as ``rigtwin simulate`` prints it: derived cp, cm beside the paper's."""
    lines = ["   eta   cp (derived)  cp (paper)   cm (derived)  cm (paper)   n  [N·m·s/rad]"]
    for row in constants.itertuples(index=False):
        lines.append(
            f"  {row.eta:4.1f}   {row.cp_nms_per_rad:12.3f}  {row.paper_cp_nms_per_rad:10.2f}"
            f"   {row.cm_nms_per_rad:12.3f}  {row.paper_cm_nms_per_rad:10.2f}  {row.n:2d}"
        )
    return "\n".join(lines)


def format_summary(results: list[RunResult]) -> str:
    """Per condition the mean peak force and Cvr of ``results``, as ``rigtwin simulate`` prints
    them."""
    summary = summary_table(trials_table((r.signals, r.meta) for r in results))
    lines = ["  profile           eta   damping   n   peak force [N]    Cvr"]
    for row in summary.itertuples(index=False):
        damping = "" if pd.isna(row.damping_nms_per_rad) else f"{row.damping_nms_per_rad:.3f}"
        lines.append(
            f"  {row.profile:<16} {row.eta:4.1f}   {damping:>7}  {row.n:2d}   "
            f"{_force_and_cvr(row.n, row.peak_force_mean, row.peak_force_std, row.cvr)}"
        )
    return "\n".join(lines)


def _force_and_cvr(n: int, mean: float, std: float, cvr: float) -> str:
    """``mean ± std   Cvr``, or in words where a spread cannot be measured: one strike has no
    spread, and no strike no force (never ``nan`` in the printed summary)."""
    if n < 1 or not math.isfinite(mean):
        return "no complete strike"
    if n == 1:
        return f"{mean:6.2f}   one strike: no spread"
    if not (math.isfinite(std) and math.isfinite(cvr)):
        return f"{mean:6.2f}   no spread measured"
    return f"{mean:6.2f} ± {std:5.2f}   {cvr:6.3f}"
