"""The Python API: the pipeline's commands as functions, for identification scripts and batch
report generation (re-exported at the package root, ``rigtwin.ingest`` …).

Each function does what its command does (``rigtwin ingest``, ``identify``, ``report``,
``replay``, ``simulate``; docs/architecture.md) and returns the result object instead of
printing; none of them shows a progress bar unless asked (``progress=True``). Errors are the
commands' own :class:`~rigtwin.pipeline.errors.PipelineError` subclasses, naming the file and
the remedy.

Example (a two-log dataset of the shipped campaign, a short identification)::

    import rigtwin

    rigtwin.ingest("data/campaign/campaign.toml", "ds", logs=["logs/h_eta0", "logs/h_eta1.bag"])
    fit = rigtwin.identify("ds", params=("kr",), nuisance=(), max_nfev=2)
    print(fit.values["kr_nm_per_rad"], fit.parameters["kr_nm_per_rad"]["ci95"])
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Literal, overload

import pandas as pd

from rigtwin.pipeline.analysis.metrics import trials_table
from rigtwin.pipeline.errors import ManifestError
from rigtwin.pipeline.fit.identify import identify as fit_identify
from rigtwin.pipeline.fit.parameters import DEFAULT_NUISANCE
from rigtwin.pipeline.fit.replay import ReplayResult
from rigtwin.pipeline.fit.replay import replay as _replay
from rigtwin.pipeline.fit.result import FitResult
from rigtwin.pipeline.ingest.batch import LogResult
from rigtwin.pipeline.ingest.batch import ingest as _ingest
from rigtwin.pipeline.predict.run import PredictOutcome
from rigtwin.pipeline.predict.run import predict as _predict
from rigtwin.pipeline.report.build import ReportResult, make_report
from rigtwin.pipeline.report.settings import DEFAULT_BOOTSTRAP, DEFAULT_SEED
from rigtwin.pipeline.simulation.runs import RunResult, run_conditions, run_protocol
from rigtwin.pipeline.storage.dataset import LogRecord, read_logs
from rigtwin.pipeline.storage.manifest import Manifest, load_manifest

__all__ = ["identify", "ingest", "load", "predict", "replay", "report", "simulate"]


def _manifest(manifest: str | Path | Manifest) -> Manifest:
    return manifest if isinstance(manifest, Manifest) else load_manifest(manifest)


def ingest(manifest: str | Path | Manifest, dataset: str | Path, *, logs: Sequence[str] = (),
           rate_hz: float = 1000.0, progress: bool = False) -> list[LogResult]:
    """Ingest the rig logs of a campaign manifest into the Parquet dataset ``dataset``
    (``rigtwin ingest MANIFEST --dataset DIR``; docs/logs.md).

    ``logs`` restricts the run to those ``[[log]] path`` entries (as written in the manifest).
    Returns one :class:`~rigtwin.pipeline.ingest.batch.LogResult` per log, in manifest order:
    ``status`` (``written``, ``present``, ``refused``), ``collisions``, ``problems``. A refused
    log is a result, not an exception; logs already in the dataset are not read again.

    Example::

        results = rigtwin.ingest("data/campaign/campaign.toml", "ds")
        print(sum(r.collisions for r in results), "collisions")
    """
    m = _manifest(manifest)
    if logs:
        unknown = sorted(set(logs) - {e.path for e in m.logs})
        if unknown:
            raise ManifestError(f"{m.path}: no [[log]] with path {', '.join(unknown)}; the "
                                f"manifest's logs are {', '.join(e.path for e in m.logs)}")
        m = replace(m, logs=tuple(e for e in m.logs if e.path in set(logs)))
    return _ingest(m, Path(dataset), rate_hz=rate_hz, progress=progress)


@overload
def load(dataset: str | Path, *, trials: Literal[False] = False) -> list[LogRecord]: ...
@overload
def load(dataset: str | Path, *, trials: Literal[True]) -> pd.DataFrame: ...
def load(dataset: str | Path, *, trials: bool = False) -> list[LogRecord] | pd.DataFrame:
    """The logs of ``dataset``: a list of :class:`~rigtwin.pipeline.storage.dataset.LogRecord`
    (``meta``, the canonical ``table``, ``signals()`` in SI units), or with ``trials=True`` the
    per-collision metrics table (``trials.csv`` of ``rigtwin report``: peak force in N, peak
    displacement in rad, peak velocity in rad/s, RMS power in W; docs/metrics.md).

    Example::

        records = rigtwin.load("ds")
        table = rigtwin.load("ds", trials=True)
        print(table.groupby(["profile", "eta"])["peak_force_n"].mean())
    """
    records = read_logs(Path(dataset))
    return trials_table(records) if trials else records


def identify(
    dataset: str | Path,
    params: str | Sequence[str] = ("kr", "cir", "cie"),
    out: str | Path | None = None,
    *,
    nuisance: str | Sequence[str] = DEFAULT_NUISANCE,
    structure: str = "auto",
    holdout: float = 0.2,
    logs: Sequence[str] = (),
    workers: int = 2,
    cluster: str | None = None,
    seed: int = 0,
    model: str = "twin",
    max_nfev: int | None = None,
    progress: bool = False,
    page: bool = True,
    holdout_conditions: str | None = None,
) -> FitResult:
    """Fit the twin's parameters (``kr`` in N·m/rad, ``cir``, ``cie`` in N·m·s/rad, …) to the
    hardware logs of ``dataset`` by bounded least squares (``rigtwin identify``; docs/rig.md,
    Model 2), with the contact's ``kc``, ``dc`` as nuisance parameters by default.

    Returns the :class:`~rigtwin.pipeline.fit.result.FitResult`: ``values`` (every parameter by
    its key, e.g. ``kr_nm_per_rad``), ``parameters`` and ``nuisance`` (per entry
    ``value``, ``ci95`` — the 95 % interval or ``None`` where not identifiable — ``initial``,
    ``identifiable``), ``validation`` (held-out NRMSE and peak-force error), ``converged``,
    ``warnings``. Nothing is written unless ``out`` is given; then ``identification.json``,
    ``identified.toml`` and (``page=True``) the fit page go there. ``max_nfev`` caps the solver's
    evaluations (a quick look rather than a converged fit). ``structure`` chooses the actuator
    model as ``rigtwin identify --structure`` does (``"auto"``: every candidate, the simplest
    within noise of the best; or names such as ``"viscous"``). The collision windows are shared
    by ``workers`` local processes, or by the workers of the Dask scheduler at ``cluster``
    (``rigtwin identify --cluster``; docs/rig.md, "Where the work runs").
    ``holdout_conditions`` (``rigtwin identify --holdout-conditions``, e.g. ``"eta=1.5"``) leaves
    whole conditions out and checks the twin's prediction intervals on them
    (``fit.predictive["prediction_check"]``); ``fit.predictive["variation"]`` is the identified
    strike-to-strike variation.

    Example::

        fit = rigtwin.identify("ds", params=("kr", "cir", "cie"))
        for key, entry in fit.parameters.items():
            print(key, entry["value"], entry["ci95"])
    """
    return fit_identify(Path(dataset), None if out is None else Path(out), params=params,
                        nuisance=nuisance, structure=structure, holdout=holdout, logs=logs,
                        workers=workers, cluster=cluster, seed=seed, model=model,
                        max_nfev=max_nfev, progress=progress, page=page,
                        holdout_conditions=holdout_conditions)


def predict(identified: str | Path, campaign: str | Path, out: str | Path | None = None, *,
            collisions: int = 20, grid: str | None = None, workers: int = 2,
            cluster: str | None = None, seed: int = 0, dataset: str | Path | None = None,
            progress: bool = False) -> PredictOutcome:
    """What ``collisions`` new strikes of every condition of ``campaign`` (or every design of
    ``grid``, ``rigtwin sweep``'s grammar) will measure on the rig, predicted on the twin that
    ``rigtwin identify`` left in ``identified`` (``rigtwin predict``): parameters drawn from the
    fit's covariance, strikes from the identified variation.

    Returns the :class:`~rigtwin.pipeline.predict.run.PredictOutcome`: ``rows`` (one per
    condition and statistic: ``predicted``, the 95 % prediction interval ``pi95_low``,
    ``pi95_high`` (the twin's uncertainty and its structural misfit on the conditions it was
    fitted to; ``twin_predicted``, ``twin_pi95_low``, ``twin_pi95_high`` without the misfit),
    and ``measured`` where the identified dataset, or ``dataset``, has the
    condition). ``out``: ``predictions.csv`` and ``index.html`` there. The work runs in
    ``workers`` local processes or on the Dask scheduler at ``cluster``.

    Example::

        made = rigtwin.predict("fit", "data/campaign/campaign.toml", "pred", collisions=20)
        print(made.rows[made.rows["statistic"] == "cvr"])
    """
    out_path = None if out is None else Path(out)
    source = None if dataset is None else Path(dataset)
    if cluster is None:
        return _predict(Path(identified), Path(campaign), collisions=collisions, out=out_path,
                        grid=grid, seed=seed, dataset=source, progress=progress,
                        workers=workers)
    from rigtwin.pipeline.cluster import dask_executor

    with dask_executor(cluster) as (executor, threads):
        return _predict(Path(identified), Path(campaign), collisions=collisions, out=out_path,
                        grid=grid, seed=seed, dataset=source, progress=progress,
                        workers=threads, executor=executor)


def report(datasets: str | Path | Sequence[str | Path], out: str | Path, *,
           n_boot: int = DEFAULT_BOOTSTRAP, seed: int = DEFAULT_SEED, figures: bool = True,
           html: bool = True, progress: bool = False) -> ReportResult:
    """Write the report of one or more datasets into ``out`` (``rigtwin report``): the
    per-collision and per-condition tables (CSV), the paper's Tables III/IV with bootstrap 95 %
    intervals, the figures and ``index.html``. A log present in several datasets is counted once
    (said in ``notes``).

    Returns the :class:`~rigtwin.pipeline.report.build.ReportResult` (``tables``,
    ``table_paths``, ``index_html``, ``notes``).

    Example::

        made = rigtwin.report(["ds-hardware", "ds-twin"], "report")
        print(made.index_html, made.tables.comparison)
    """
    paths = [datasets] if isinstance(datasets, str | Path) else list(datasets)
    return make_report([Path(p) for p in paths], Path(out), n_boot=n_boot, seed=seed,
                       figures=figures, html=html, progress=progress)


def replay(dataset: str | Path, log: str, out: str | Path, *, collision: int | None = None,
           params_file: str | Path | None = None, video: bool = False,
           model: str = "twin") -> ReplayResult:
    """Replay one hardware log (or one collision of it) in the twin with the rig's nominal or
    identified parameters (``params_file``: an identified.toml or identification.json) and write
    the comparison (``rigtwin replay``): the predicted and measured θr and F, the per-collision
    peak-force errors in %, and with ``video=True`` a GIF of the run.

    Example::

        r = rigtwin.replay("ds", "logs/h_eta0", "replay", params_file="fit/identified.toml")
        print(r.summary)
    """
    return _replay(Path(dataset), log, Path(out), collision=collision,
                   params_file=None if params_file is None else Path(params_file), video=video,
                   model=model)


def simulate(campaign: str | Path | Manifest | None = None, dataset: str | Path | None = None,
             *, model: str = "twin", n_collisions: int = 10, seed: int = 0, workers: int = 1,
             common_strikes: bool = True, progress: bool = False) -> list[RunResult]:
    """Simulate trials (``rigtwin simulate``): every condition of a campaign manifest with its
    rig parameters, or without ``campaign`` the paper's protocol (three profiles, η = 0 … 1.5).
    ``model`` is ``twin`` (PyBullet), ``physical`` or ``paper``; ``n_collisions`` strikes per
    condition. With ``dataset`` the runs are written there (keyed by content: a re-run reads them
    back). Returns one :class:`~rigtwin.pipeline.simulation.runs.RunResult` per condition
    (``meta``, ``signals`` in SI units).

    Example::

        runs = rigtwin.simulate("data/campaign/campaign.toml", model="paper", n_collisions=3)
        print([float(r.signals.force_n.max()) for r in runs])
    """
    where = None if dataset is None else Path(dataset)
    if campaign is None:
        return run_protocol(model=model, n_collisions=n_collisions, seed=seed, dataset=where,
                            workers=workers, progress=progress,
                            common_strikes=common_strikes).runs
    m = _manifest(campaign)
    return run_conditions(m.conditions(), m.rig, campaign=m.name, thresholds=m.thresholds,
                          model=model, n_collisions=n_collisions, seed=seed, dataset=where,
                          workers=workers, progress=progress, common_strikes=common_strikes)
