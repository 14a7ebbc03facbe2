"""``rigtwin report DATASET [DATASET ...] --out DIR``: the tables, figures and HTML page.

Reads every dataset (``rigtwin.pipeline.storage.dataset.read_logs``), computes the metrics tables
with ``rigtwin.pipeline.analysis.metrics`` (one set of tables for all datasets, so every dataset's
sources stand side by side), adds seeded bootstrap 95 % confidence intervals to every α and β, and
writes::

    DIR/trials.csv      DIR/trials.parquet       one row per collision (docs/metrics.md)
    DIR/summary.csv     DIR/summary.parquet      one row per source, profile, η
    DIR/comparison.csv  DIR/comparison.parquet   α, β per source, η, quantity, statistic + CIs
    DIR/constants.csv   DIR/constants.parquet    Table I: cp(η), cm(η) per source, and the
                                                 constants the source's constant runs used
    DIR/figures/*.png                            paper Figs. 3–8, overlays, distributions
    DIR/index.html                               the page a person opens first

Every file is written atomically, into a new folder that then replaces ``DIR`` whole; ``DIR``
must be new, empty or an earlier report (``rigtwin.pipeline.storage.outputs``).

Bootstrap (not in the paper): for each condition ``(source, profile, η)`` the complete
collisions are resampled with replacement ``N`` times (``--bootstrap``, default 2000), the
statistic (mean, sample std, ``cvr``) recomputed per resample, and α, β computed per resample from
the three conditions' resampled statistics (conditions are resampled independently: they are
different collisions). The 95 % interval is the 2.5th–97.5th percentile of those α (β).
``significant`` names the ratios whose interval excludes 0. Each condition's random stream is
seeded from ``--seed`` and the condition's name, so adding a dataset does not change the others'
intervals.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
import shlex
import sys
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from rigtwin.pipeline import __version__
from rigtwin.pipeline.analysis import metrics
from rigtwin.pipeline.errors import PipelineError, ReportError
from rigtwin.pipeline.progress import progress_bar
from rigtwin.pipeline.report import figures as fig
from rigtwin.pipeline.report.constants_used import constants_used
from rigtwin.pipeline.report.html import DatasetInfo, PageContent, write_index
from rigtwin.pipeline.report.settings import DEFAULT_BOOTSTRAP, DEFAULT_SEED
from rigtwin.pipeline.storage.atomic import atomic_output
from rigtwin.pipeline.storage.dataset import LogRecord, read_datasets
from rigtwin.pipeline.storage.outputs import check_output, owned_output
from rigtwin.twin.damping import PROFILE_KINDS, ProfileKind
from rigtwin.twin.params import RigParams

__all__ = [
    "CI_COLUMNS",
    "DatasetInput",
    "ReportResult",
    "Tables",
    "bootstrap_comparison",
    "build_tables",
    "load_datasets",
    "make_report",
    "pooling_notes",
    "write_tables",
]

FloatArray = npt.NDArray[np.float64]

CI_LEVEL = 0.95
CI_COLUMNS: tuple[str, ...] = (
    "alpha_ci95_low",
    "alpha_ci95_high",
    "beta_ci95_low",
    "beta_ci95_high",
    "alpha_significant",
    "beta_significant",
    "significant",
)
"""Columns the report adds to ``comparison.csv``. ``significant`` is ``"alpha"``, ``"beta"``,
``"alpha;beta"`` or empty: the ratios whose 95 % interval excludes 0."""

PRE_ONSET_S = 0.02
"""How much of the signals before a collision's onset its traces show [s]."""

TABLE_NAMES: tuple[str, ...] = ("trials", "summary", "comparison", "constants")


# ---------------------------------------------------------------- inputs


@dataclass(frozen=True, kw_only=True, eq=False)
class DatasetInput:
    """One dataset folder as read: its logs and their collisions."""

    path: Path
    records: tuple[LogRecord, ...]
    trials: pd.DataFrame
    duplicates: int = 0
    """Logs of this dataset left out because an earlier dataset (or this one) held them."""

    @property
    def n_complete(self) -> int:
        return int(self.trials["complete"].astype(bool).sum()) if len(self.trials) else 0


def load_datasets(paths: Sequence[Path], *, progress: bool = False,
                  notes: list[str] | None = None) -> list[DatasetInput]:
    """Read and segment every dataset; raise :class:`ReportError` naming every dataset that is
    missing, empty or without a complete collision (all are checked before raising).

    Each log is counted once (:func:`~rigtwin.pipeline.storage.dataset.read_datasets`): a
    dataset given twice, or one beside a re-ingest of the same logs, adds no collision; what was
    left out is said in ``notes`` (when given, the notes are appended to it).
    """
    missing = [str(p) for p in paths if not Path(p).is_dir()]
    if missing:
        raise ReportError(
            f"dataset folder(s) not found: {', '.join(missing)}; give the folders that "
            "rigtwin ingest or rigtwin simulate wrote (--dataset DIR)"
        )
    union = read_datasets([Path(p) for p in paths])
    loaded: list[DatasetInput] = []
    problems: list[str] = []
    bar = progress_bar(union.by_dataset, desc="datasets", unit="dataset", show=progress,
                       leave=False)
    for (path, records), (_, duplicates) in zip(bar, union.duplicates, strict=True):
        bar.set_postfix_str(path.name)
        if not records and duplicates:  # every log already read from an earlier dataset
            continue
        if not records:
            problems.append(f"{path}: holds no log (no source=*/campaign=*/…/*.parquet file)")
            continue
        try:
            trials = metrics.trials_table(records)
        except PipelineError as err:
            problems.append(f"{path}: {err}")
            continue
        item = DatasetInput(path=path, records=records, trials=trials, duplicates=duplicates)
        if item.n_complete == 0:
            problems.append(
                f"{path}: holds no complete collision ({len(trials)} collision(s) in "
                f"{len(records)} log(s), none with its full window); record or simulate longer "
                "logs, or lower [segmentation] onset_force_n / window_s"
            )
            continue
        loaded.append(item)
    bar.close()
    if problems:
        raise ReportError("cannot report:\n  " + "\n  ".join(problems))
    if notes is not None:
        notes.extend(union.notes)
    return loaded


# ---------------------------------------------------------------- bootstrap


def _condition_seed(seed: int, key: tuple[Any, ...]) -> list[int]:
    """Entropy for one condition's stream: the user's seed and a hash of the condition."""
    text = "|".join(f"{k:.9g}" if isinstance(k, float) else str(k) for k in key)
    digest = hashlib.sha256(text.encode()).digest()
    return [int(seed), *(int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4))]


def _bootstrap_condition(values: FloatArray, *, n_boot: int, rng: np.random.Generator) -> dict[
        str, FloatArray]:
    """Resampled statistics of one condition: ``values`` is collisions × quantities (in
    ``fig.QUANTITIES`` order); returns summary column → ``n_boot`` resampled values."""
    n = values.shape[0]
    idx = rng.integers(0, n, size=(n_boot, n))
    sample = values[idx]  # n_boot × n × quantities, one gather for all resamples
    with warnings.catch_warnings(), np.errstate(invalid="ignore", divide="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        if np.isnan(values).any():
            mean = np.nanmean(sample, axis=1)
            std = np.nanstd(sample, axis=1, ddof=1)
        else:
            mean = sample.mean(axis=1)
            std = sample.std(axis=1, ddof=1) if n > 1 else np.full_like(mean, np.nan)
        cv = std / mean
    out: dict[str, FloatArray] = {}
    for i, quantity in enumerate(fig.QUANTITIES):
        out[f"{quantity.name}_mean"] = mean[:, i]
        out[f"{quantity.name}_std"] = std[:, i]
        out[f"{quantity.name}_cv"] = cv[:, i]
    out["cvr"] = out["peak_force_cv"] + out["peak_velocity_cv"] + out["peak_displacement_cv"]
    return out


def _interval(samples: FloatArray) -> tuple[float, float]:
    finite = samples[np.isfinite(samples)]
    if finite.size < max(2, samples.size // 2):  # mostly undefined: no honest interval
        return (math.nan, math.nan)
    tail = 100.0 * (1.0 - CI_LEVEL) / 2.0
    low, high = np.percentile(finite, [tail, 100.0 - tail])
    return (float(low), float(high))


def _eta_key(eta: float) -> float:
    return round(float(eta), 9)


def bootstrap_comparison(
    trials: pd.DataFrame,
    comparison: pd.DataFrame,
    *,
    n_boot: int = DEFAULT_BOOTSTRAP,
    seed: int = DEFAULT_SEED,
) -> pd.DataFrame:
    """``comparison`` with the bootstrap columns :data:`CI_COLUMNS` added (see module doc).

    ``n_boot = 0`` adds the columns empty.
    """
    out = comparison.copy()
    for name in CI_COLUMNS[:4]:
        out[name] = np.nan
    done = trials[trials["complete"].astype(bool)]
    columns = [q.column for q in fig.QUANTITIES]
    boot: dict[tuple[str, str, float], dict[str, FloatArray]] = {}
    if n_boot > 0:
        for (source, profile, eta), group in done.groupby(["source", "profile", "eta"]):
            key = (str(source), str(profile), _eta_key(float(eta)))
            rng = np.random.default_rng(_condition_seed(seed, key))
            boot[key] = _bootstrap_condition(group[columns].to_numpy(np.float64),
                                             n_boot=n_boot, rng=rng)
    lows_highs: dict[str, list[float]] = {name: [] for name in CI_COLUMNS[:4]}
    for source, eta, quantity, statistic in zip(out["source"], out["eta"], out["quantity"],
                                                out["statistic"], strict=True):
        column = "cvr" if quantity == "cvr" else f"{quantity}_{statistic}"
        parts = [boot.get((str(source), profile, _eta_key(eta)), {}).get(column)
                 for profile in PROFILE_KINDS]
        h, cm, cp = parts
        for ratio, ref in (("alpha", cm), ("beta", cp)):
            if h is None or ref is None:
                low = high = math.nan
            else:
                with np.errstate(invalid="ignore", divide="ignore"):
                    low, high = _interval(100.0 * (h - ref) / ref)
            lows_highs[f"{ratio}_ci95_low"].append(low)
            lows_highs[f"{ratio}_ci95_high"].append(high)
    for name, values in lows_highs.items():
        out[name] = np.asarray(values, dtype=np.float64)
    for ratio in ("alpha", "beta"):
        low, high = out[f"{ratio}_ci95_low"], out[f"{ratio}_ci95_high"]
        out[f"{ratio}_significant"] = ((low > 0) | (high < 0)).astype(bool)
    out["significant"] = [
        ";".join(r for r, flag in (("alpha", a), ("beta", b)) if flag)
        for a, b in zip(out["alpha_significant"], out["beta_significant"], strict=True)
    ]
    return out


# ---------------------------------------------------------------- tables


@dataclass(frozen=True, kw_only=True, eq=False)
class Tables:
    """The report's tables (docs/metrics.md columns; comparison with :data:`CI_COLUMNS`)."""

    trials: pd.DataFrame
    summary: pd.DataFrame
    comparison: pd.DataFrame
    constants: pd.DataFrame

    def as_dict(self) -> dict[str, pd.DataFrame]:
        return {name: getattr(self, name) for name in TABLE_NAMES}


def _c0_of(records: Iterable[LogRecord]) -> float:
    """The ``c0`` of Table I's ``cm = (cp + c0)/2``: that of the hyperbolic logs (docs/rig.md's
    default where none says); where they disagree, their mean, with a note on stderr naming the
    values."""
    values = sorted({float(r.meta.params["c0_nms_per_rad"]) for r in records
                     if r.meta.profile == "hyperbolic"
                     and r.meta.params.get("c0_nms_per_rad") is not None})
    if not values:
        return RigParams().c0_nms_per_rad
    if len(values) > 1:
        print(f"rigtwin report: note: the hyperbolic logs disagree on c0 ({values}); Table I's "
              f"cm uses their mean, {sum(values) / len(values):g}; report such campaigns "
              "separately for exact constants", file=sys.stderr)
    return sum(values) / len(values)


def build_tables(datasets: Sequence[DatasetInput], *, n_boot: int = DEFAULT_BOOTSTRAP,
                 seed: int = DEFAULT_SEED) -> Tables:
    """Trials of all datasets in one table, then summary, comparison (+ CIs) and Table I."""
    trials = pd.concat([d.trials for d in datasets], ignore_index=True)
    summary = metrics.summary_table(trials)
    comparison = bootstrap_comparison(trials, metrics.comparison_table(summary),
                                      n_boot=n_boot, seed=seed)
    frames = []
    for source in sorted(set(trials["source"])):
        mine = trials[trials["source"] == source]
        records = [r for d in datasets for r in d.records if r.meta.source == source]
        hyper = mine[(mine["profile"] == "hyperbolic") & mine["complete"].astype(bool)]
        if hyper.empty:
            continue
        frames.append(metrics.derive_constants(mine, c0_nms_per_rad=_c0_of(records)))
    constants = (pd.concat(frames, ignore_index=True) if frames
                 else pd.DataFrame(columns=list(metrics.CONSTANTS_COLUMNS)))
    constants = constants_used(constants, trials)
    used = {(str(r.source), float(r.eta)): str(r.constants_used)
            for r in constants.itertuples(index=False)}
    comparison["constants_used"] = pd.Series(
        [used.get((str(s), float(e)), "none")
         for s, e in zip(comparison["source"], comparison["eta"], strict=True)],
        index=comparison.index, dtype=object)
    return Tables(trials=trials, summary=summary, comparison=comparison, constants=constants)


def write_tables(tables: Tables, out: Path) -> list[Path]:
    """Write every table as CSV and Parquet into ``out``, atomically; return the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for name, frame in tables.as_dict().items():
        csv_path = out / f"{name}.csv"
        with atomic_output(csv_path) as tmp:
            frame.to_csv(tmp, index=False, float_format="%.10g")
        parquet_path = out / f"{name}.parquet"
        with atomic_output(parquet_path) as tmp:
            frame.to_parquet(tmp, index=False, engine="pyarrow")
        written += [csv_path, parquet_path]
    return written


# ---------------------------------------------------------------- traces for figures


def _record_index(datasets: Sequence[DatasetInput]) -> dict[tuple[str, str, str], LogRecord]:
    index: dict[tuple[str, str, str], LogRecord] = {}
    for dataset in datasets:
        for record in dataset.records:
            index.setdefault((record.meta.source, record.meta.campaign, record.meta.log), record)
    return index


def _representative(rows: pd.DataFrame) -> pd.Series | None:
    """The complete collision whose peak force is nearest the condition's median."""
    done = rows[rows["complete"].astype(bool) & np.isfinite(rows["peak_force_n"].astype(float))]
    if done.empty:
        return None
    force = done["peak_force_n"].astype(float)
    position = int(np.argmin(np.abs(force.to_numpy() - float(force.median()))))
    return done.iloc[position]


def _trace(row: pd.Series, trials: pd.DataFrame, record: LogRecord) -> fig.Trace:
    """The window of one collision with :data:`PRE_ONSET_S` before it, time from onset, angle
    from its onset value."""
    signals = record.signals()
    window = metrics.thresholds_of(record.meta).window_s
    onset = float(row["onset_s"])
    same_log = trials[(trials["source"] == row["source"]) & (trials["campaign"] == row["campaign"])
                      & (trials["log"] == row["log"])]
    later = same_log["onset_s"].astype(float)
    later = later[later > onset + 1e-12]
    end = min(onset + window, float(later.min()) if len(later) else math.inf)
    earlier = same_log["onset_s"].astype(float)
    earlier = earlier[earlier < onset - 1e-12]
    start = onset - PRE_ONSET_S
    if len(earlier):  # never reach back into the previous collision's window
        start = max(start, min(float(earlier.max()) + window, onset))
    t = signals.t_s
    i_start = int(np.searchsorted(t, start - 1e-9))
    i_on = int(np.searchsorted(t, onset - 1e-9))
    i_end = int(np.searchsorted(t, end - 1e-9))
    sl = slice(i_start, max(i_end, i_on + 1))
    return fig.Trace(
        source=str(row["source"]),
        label=f"{row['source']} ({row['log']} #{int(row['collision'])})",
        t_s=t[sl] - onset,
        force_n=signals.force_n[sl],
        theta_r_rad=signals.theta_r_rad[sl] - signals.theta_r_rad[i_on],
        omega_r_rad_s=signals.omega_r_rad_s[sl],
        omega_e_rad_s=signals.omega_e_rad_s[sl],
        damping_nms_per_rad=signals.damping_nms_per_rad[sl],
    )


def _condition_name(profile: str, eta: float) -> str:
    return f"{profile}_eta{eta:g}".replace(".", "p")


def _primary_source(sources: Iterable[str]) -> str:
    ordered = fig.sorted_sources(sources)
    return ordered[0]


@dataclass(frozen=True, kw_only=True)
class Figures:
    """Paths of the figures, relative names as keys (``figures/<name>.png``)."""

    main: Mapping[str, Path] = field(default_factory=dict)
    """``damping_profiles``, ``means``, ``force_trace``, ``std``, ``cvr``, ``distributions``."""
    overlays: Mapping[tuple[str, float], Path] = field(default_factory=dict)
    """``(profile, η)`` → overlay of that condition's representative collisions."""


def make_figures(datasets: Sequence[DatasetInput], tables: Tables, out: Path, *,
                 progress: bool = False) -> Figures:
    """Draw every figure into ``out/figures``."""
    folder = Path(out) / "figures"
    trials, summary = tables.trials, tables.summary
    summary = summary[summary["n"] > 0]
    index = _record_index(datasets)
    primary = _primary_source(trials["source"])
    conditions = sorted({(str(p), float(e)) for p, e in zip(trials["profile"], trials["eta"],
                                                           strict=True)},
                        key=lambda c: (c[1], PROFILE_KINDS.index(ProfileKind(c[0]))
                                       if c[0] in PROFILE_KINDS else 9, c[0]))
    jobs: list[tuple[str, Any]] = [
        ("means", lambda: fig.means_figure(summary, folder / "fig4_6_means.png")),
        ("std", lambda: fig.std_figure(summary, folder / "fig7_std.png")),
        ("cvr", lambda: fig.cvr_figure(summary, folder / "fig8_cvr.png")),
        ("distributions", lambda: fig.distribution_figure(trials, folder / "distributions.png")),
    ]

    def representative_trace(source: str, profile: str, eta: float) -> fig.Trace | None:
        rows = trials[(trials["source"] == source) & (trials["profile"] == profile)
                      & np.isclose(trials["eta"].astype(float), eta)]
        row = _representative(rows)
        if row is None:
            return None
        record = index.get((str(row["source"]), str(row["campaign"]), str(row["log"])))
        return None if record is None else _trace(row, trials, record)

    constants = tables.constants[tables.constants["source"] == primary]
    if not constants.empty:
        def damping() -> Path:
            hyper = trials[(trials["source"] == primary) & (trials["profile"] == "hyperbolic")
                           & trials["complete"].astype(bool)]
            theta_max = hyper.groupby("eta")["peak_displacement_rad"].mean().to_dict()
            samples = {}
            for eta in theta_max:
                trace = representative_trace(primary, "hyperbolic", float(eta))
                drawn = None if trace is None else _damping_samples(trace)
                if drawn is not None:
                    samples[float(eta)] = drawn
            params, nominal = _params_of(datasets, primary), RigParams()
            return fig.damping_profiles_figure(
                constants,
                c0_nms_per_rad=float(params.get("c0_nms_per_rad", nominal.c0_nms_per_rad)),
                cmax_nms_per_rad=float(params.get("cmax_nms_per_rad", nominal.cmax_nms_per_rad)),
                theta_max_rad={float(k): float(v) for k, v in theta_max.items()},
                samples=samples,
                path=folder / "fig3_damping_profiles.png",
            )
        jobs.insert(0, ("damping_profiles", damping))

    fig5_condition = ("hyperbolic", 0.0) if ("hyperbolic", 0.0) in conditions else conditions[0]

    def force_trace() -> Path | None:
        trace = representative_trace(primary, *fig5_condition)
        if trace is None:
            return None
        profile, eta = fig5_condition
        return fig.force_trace_figure(
            trace, folder / "fig5_force_trace.png",
            title=f"Raw force and relative velocity θ̇r − θ̇e: {primary}, "
                  f"{fig.PROFILE_LABELS.get(profile, profile)}, η = {eta:g} (paper Fig. 5)")
    jobs.insert(3, ("force_trace", force_trace))

    sources = fig.sorted_sources(trials["source"])
    overlay_jobs = []
    for profile, eta in conditions:
        def overlay(profile: str = profile, eta: float = eta) -> Path | None:
            traces = [t for s in sources if (t := representative_trace(s, profile, eta))]
            if not traces:
                return None
            return fig.overlay_figure(
                traces, folder / f"overlay_{_condition_name(profile, eta)}.png",
                title=f"{fig.PROFILE_LABELS.get(profile, profile)}, η = {eta:g}: "
                      "representative collisions")
        overlay_jobs.append(((profile, eta), overlay))

    main: dict[str, Path] = {}
    overlays: dict[tuple[str, float], Path] = {}
    total = len(jobs) + len(overlay_jobs)
    with progress_bar(total=total, desc="figures", unit="fig", show=progress,
                      leave=False) as bar:
        for name, job in jobs:
            path = job()
            if path is not None:
                main[name] = path
            bar.update()
        for condition, job in overlay_jobs:
            path = job()
            if path is not None:
                overlays[condition] = path
            bar.update()
    return Figures(main=main, overlays=overlays)


def _damping_samples(trace: fig.Trace) -> tuple[FloatArray, FloatArray] | None:
    """The damping the controller logged against ``|θr − θ0|``, from onset to the peak angle
    (the part of the profile the collision climbed)."""
    after = trace.t_s >= -1e-9
    x = np.abs(trace.theta_r_rad[after])
    if trace.damping_nms_per_rad is None or not np.isfinite(x).any():
        return None
    stop = int(np.nanargmax(x)) + 1
    x, damping = x[:stop], trace.damping_nms_per_rad[after][:stop]
    keep = np.isfinite(x) & np.isfinite(damping)
    if keep.sum() < 2:
        return None
    return x[keep], damping[keep]


def _params_of(datasets: Sequence[DatasetInput], source: str) -> Mapping[str, Any]:
    for dataset in datasets:
        for record in dataset.records:
            if record.meta.source == source:
                return record.meta.params
    return {}


# ---------------------------------------------------------------- the command


@dataclass(frozen=True, kw_only=True, eq=False)
class ReportResult:
    """What one ``rigtwin report`` call wrote."""

    out: Path
    tables: Tables
    table_paths: tuple[Path, ...]
    figures: Figures
    index_html: Path | None
    notes: tuple[str, ...] = ()
    """What the reader should know about the inputs: logs counted once though given twice."""


def make_report(
    datasets: Sequence[Path],
    out: Path,
    *,
    n_boot: int = DEFAULT_BOOTSTRAP,
    seed: int = DEFAULT_SEED,
    figures: bool = True,
    html: bool = True,
    command: str | None = None,
    progress: bool = False,
    identified: Path | None = None,
) -> ReportResult:
    """Tables, figures and ``index.html`` of ``datasets`` into ``out`` (see module doc).

    ``identified``: an ``identification.json`` (``rigtwin identify``) whose parameters the page
    shows first; by default one found inside a dataset, in its parent folder or in any sibling
    folder of it (:func:`find_identification`; when there are several, ``notes`` says which).
    """
    if n_boot < 0:
        raise ReportError(f"--bootstrap {n_boot}: the number of resamples must be >= 0")
    out = Path(out)
    inputs = [Path(d) for d in datasets] + ([Path(identified)] if identified else [])
    check_output(out, "report", inputs=inputs)  # before any work: a folder not ours is refused
    # read first, so that a bad --identified file fails before anything is written
    identification = _identification_content(identified, datasets, out) if html else {}
    input_notes: list[str] = []
    if "found_note" in identification:
        input_notes.append(identification.pop("found_note"))
    loaded = load_datasets(datasets, progress=progress, notes=input_notes)
    tables = build_tables(loaded, n_boot=n_boot, seed=seed)
    # written beside, then swapped in whole: never an index.html contradicting its tables
    with owned_output(out, "report", inputs=inputs) as stage:
        table_paths, drawn, index_html = _write_report(
            loaded, tables, stage, datasets=datasets, n_boot=n_boot, seed=seed, figures=figures,
            html=html, command=command, progress=progress, notes=tuple(input_notes),
            identification=identification)

    def moved(path: Path) -> Path:
        return out / path.relative_to(stage)

    return ReportResult(
        out=out, tables=tables, table_paths=tuple(moved(p) for p in table_paths),
        figures=Figures(main={k: moved(v) for k, v in drawn.main.items()},
                        overlays={k: moved(v) for k, v in drawn.overlays.items()}),
        index_html=None if index_html is None else moved(index_html), notes=tuple(input_notes))


def _write_report(
    loaded: Sequence[DatasetInput], tables: Tables, out: Path, *, datasets: Sequence[Path],
    n_boot: int, seed: int, figures: bool, html: bool, command: str | None, progress: bool,
    notes: tuple[str, ...], identification: Mapping[str, Any],
) -> tuple[list[Path], Figures, Path | None]:
    """Write the tables, figures and page of a report into ``out``; return their paths."""
    table_paths = write_tables(tables, out)
    drawn = make_figures(loaded, tables, out, progress=progress) if figures else Figures()
    index_html = None
    if html:
        content = PageContent(
            datasets=tuple(DatasetInfo.of(d.path, d.records) for d in loaded),
            trials=tables.trials,
            summary=tables.summary,
            comparison=tables.comparison,
            constants=tables.constants,
            figures=drawn.main,
            overlays=drawn.overlays,
            command=command or "rigtwin report " + " ".join(shlex.quote(str(d))
                                                            for d in datasets),
            created_utc=_dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat(),
            software_version=__version__,
            n_boot=n_boot,
            seed=seed,
            notes=notes,
            **identification,
        )
        index_html = write_index(content, out)
    return table_paths, drawn, index_html


IDENTIFICATION = "identification.json"


def find_identifications(datasets: Sequence[Path]) -> list[Path]:
    """Every ``identification.json`` beside the ``datasets``, each once, in the order a report
    prefers them: inside a dataset folder, in its parent folder, in the parent's ``identify/``
    (where ``rigtwin demo`` writes it), then in any other sibling folder of the dataset (by
    name)."""
    found: list[Path] = []

    def add(path: Path) -> None:
        if path.is_file() and all(not path.samefile(p) for p in found):
            found.append(path)

    for d in (Path(d) for d in datasets):
        add(d / IDENTIFICATION)
        add(d.parent / IDENTIFICATION)
        add(d.parent / "identify" / IDENTIFICATION)
        try:
            siblings = sorted(p for p in d.parent.iterdir() if p.is_dir())
        except OSError:
            siblings = []
        for sibling in siblings:
            add(sibling / IDENTIFICATION)
    return found


def find_identification(datasets: Sequence[Path]) -> Path | None:
    """The identification a report shows when none is given: of
    :func:`find_identifications`, the first whose ``dataset`` is one of ``datasets``, else the
    first; ``None`` when there is none."""
    found = find_identifications(datasets)
    for path in found:
        if _names_dataset(path, datasets):
            return path
    return found[0] if found else None


def _names_dataset(path: Path, datasets: Sequence[Path]) -> bool:
    """Whether the identification at ``path`` was fitted to one of ``datasets`` (its
    ``dataset`` entry, as given to rigtwin identify: resolved from the working folder, or from
    the identification's parent folder)."""
    try:
        named = json.loads(path.read_text(encoding="utf-8")).get("dataset")
    except (OSError, ValueError, AttributeError):
        return False
    if not isinstance(named, str) or not named:
        return False
    wanted = {Path(d).resolve() for d in datasets}
    return any(candidate.resolve() in wanted
               for candidate in (Path(named), path.parent.parent / Path(named).name))


def _identification_content(identified: Path | None, datasets: Sequence[Path],
                            out: Path) -> dict[str, Any]:
    """The page's ``identification`` and ``fit_page`` (relative to ``out``) fields, and
    ``found_note``: which identification was shown when several were found beside the
    datasets."""
    note = None
    if identified is not None:
        path: Path | None = Path(identified)
        if path is not None and path.is_dir():  # the identify folder: its identification.json
            path = path / "identification.json"
    else:
        path = find_identification(datasets)
        others = [p for p in find_identifications(datasets) if p != path]
        if path is not None and others:
            note = (f"{len(others) + 1} identifications found beside the dataset(s): showing "
                    f"{path}; not shown: {', '.join(str(p) for p in others)} (choose one with "
                    "--identified)")
    if path is None:
        return {}
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ReportError(f"{path}: cannot read the identification ({err}); give the "
                          "identification.json that rigtwin identify wrote (--identified)"
                          ) from err
    if not isinstance(doc, dict) or not isinstance(doc.get("parameters"), dict):
        raise ReportError(f"{path}: no 'parameters' table; not an identification.json of "
                          "rigtwin identify (--identified)")
    page = path.parent / "index.html"
    fit_page = os.path.relpath(page.resolve(), Path(out).resolve()) if page.is_file() else None
    content: dict[str, Any] = {"identification": doc, "fit_page": fit_page}
    if note is not None:
        content["found_note"] = note
    return content


def pooling_notes(trials: pd.DataFrame) -> list[str]:
    """One note per source whose collisions come from several campaigns: docs/metrics.md groups
    the summary by ``source, profile, η``, so those campaigns are pooled in one row."""
    notes = []
    for source, group in trials.groupby("source"):
        campaigns = sorted(set(group["campaign"]))
        if len(campaigns) > 1:
            notes.append(f"source {source!r} pools {len(campaigns)} campaigns "
                         f"({', '.join(campaigns)}) into one summary row per condition "
                         "(summary.csv groups by source, profile, eta)")
    return notes
