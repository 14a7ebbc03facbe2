"""``rigtwin plan DATASET --out FILE``: the next constant-damping runs (paper §VI, Table I).

From the complete hyperbolic collisions of one source in the dataset (the hardware by
default), the Table I procedure (:func:`rigtwin.pipeline.analysis.metrics.derive_constants`) gives
per η the peak constant ``cp(η)`` (mean damping at the peak angle) and the medium constant
``cm(η) = (cp + c0)/2``. They are written as the campaign manifest's ``[[log]]`` entries of the
constant-damping recordings still to be made (docs/logs.md: ``path``, ``profile``, ``eta``,
``damping_nms_per_rad``), with a placeholder ``path`` to replace by the recording's, and the
paper's Table I beside them as comments. The file is valid TOML (checked before it is written)
and is meant to be pasted into, or appended to, ``campaign.toml``.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import tomllib
from pathlib import Path

import pandas as pd

from rigtwin.pipeline import __version__
from rigtwin.pipeline.analysis import metrics
from rigtwin.pipeline.errors import PipelineError, ReportError
from rigtwin.pipeline.storage.atomic import atomic_output
from rigtwin.pipeline.storage.dataset import read_datasets
from rigtwin.pipeline.storage.outputs import check_output_file
from rigtwin.twin.params import RigParams

__all__ = ["format_value", "plan_constants", "render_plan", "write_plan"]

CONSTANT_PROFILES: tuple[tuple[str, str], ...] = (
    ("peak_constant", "cp_nms_per_rad"),
    ("medium_constant", "cm_nms_per_rad"),
)
DAMPING_DECIMALS = 4
"""Damping is written to 1e-4 N·m·s/rad, far finer than the controller resolves."""


def _choose_source(trials: pd.DataFrame, source: str | None, where: str) -> str:
    hyper = trials[(trials["profile"] == "hyperbolic") & trials["complete"].astype(bool)]
    available = sorted(set(hyper["source"]))
    if source is not None:
        if source not in available:
            raise ReportError(
                f"{where}: no complete hyperbolic collision of source {source!r}; sources with "
                f"some: {', '.join(available) or 'none'}"
            )
        return source
    if not available:
        raise ReportError(
            f"{where}: no complete hyperbolic collision; the constants of Table I are derived "
            "from hyperbolic runs: record (or simulate) the hyperbolic conditions first"
        )
    if "hardware" in available:
        return "hardware"
    if len(available) == 1:
        return str(available[0])
    raise ReportError(f"{where}: several sources ({', '.join(available)}) and no hardware; "
                      "choose one with --source")


def plan_constants(dataset: Path, *, source: str | None = None) -> tuple[pd.DataFrame, str,
                                                                         float, list[str]]:
    """``(constants, source, c0, campaigns)`` of one dataset's hyperbolic collisions."""
    dataset = Path(dataset)
    if not dataset.is_dir():
        raise ReportError(f"{dataset}: no such dataset folder; give the folder that rigtwin "
                          "ingest or rigtwin simulate wrote")
    records = read_datasets([dataset]).records  # a log written twice (two campaigns) counts once
    if not records:
        raise ReportError(f"{dataset}: holds no log")
    trials = metrics.trials_table(records)
    if trials.empty:
        raise ReportError(f"{dataset}: no collision in any of its {len(records)} log(s)")
    chosen = _choose_source(trials, source, str(dataset))
    mine = [r for r in records if r.meta.source == chosen]
    default_c0 = RigParams().c0_nms_per_rad
    c0_values = {float(r.meta.params.get("c0_nms_per_rad", default_c0)) for r in mine}
    if len(c0_values) != 1:
        raise ReportError(f"{dataset}: the logs of {chosen!r} disagree on c0_nms_per_rad "
                          f"({sorted(c0_values)}); cm = (cp + c0)/2 needs one c0")
    c0 = c0_values.pop()
    try:
        constants = metrics.derive_constants(trials[trials["source"] == chosen],
                                             c0_nms_per_rad=c0)
    except PipelineError as err:
        raise ReportError(f"{dataset}: {err}") from err
    campaigns = sorted({r.meta.campaign for r in mine})
    return constants, chosen, c0, campaigns


def _toml_string(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)  # a JSON string is a TOML basic string


def format_value(value: float) -> str:
    """A damping [N·m·s/rad] with three decimals, or an em dash when it is not finite."""
    return "—" if not math.isfinite(value) else f"{value:.3f}"


def render_plan(constants: pd.DataFrame, *, dataset: str, source: str, c0: float,
                campaigns: list[str], prefix: str = "logs") -> str:
    """The plan as TOML text (see module doc)."""
    created = _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()
    lines = [
        "# rigtwin plan: the next constant-damping runs (paper §VI, Table I procedure)",
        f"# dataset {dataset}, source {source}, campaign(s) {', '.join(campaigns)}",
        f"# made {created} by rigtwin {__version__}",
        "# cp(η) = mean damping at the peak angle over the complete hyperbolic collisions;",
        f"# cm(η) = (cp + c0)/2 with c0 = {c0:g} N·m·s/rad. Replace each placeholder path with",
        "# the recording's path, then add these entries to campaign.toml.",
        "#",
        f"#   {'eta':<5}  {'cp derived':>10}  {'cm derived':>10}  {'n':>3}  |  "
        f"{'paper Table I: cp':>18}  {'cm':>6}",
    ]
    for row in constants.itertuples(index=False):
        lines.append(
            f"#   {row.eta:<5g}  {format_value(row.cp_nms_per_rad):>10}  "
            f"{format_value(row.cm_nms_per_rad):>10}"
            f"  {row.n:>3}  |  {format_value(row.paper_cp_nms_per_rad):>18}  "
            f"{format_value(row.paper_cm_nms_per_rad):>6}"
        )
    for row in constants.itertuples(index=False):
        paper = {"cp_nms_per_rad": row.paper_cp_nms_per_rad,
                 "cm_nms_per_rad": row.paper_cm_nms_per_rad}
        for profile, column in CONSTANT_PROFILES:
            damping = round(float(getattr(row, column)), DAMPING_DECIMALS)
            paper_value = paper[column]
            beside = (f"paper Table I: {paper_value:g}" if math.isfinite(paper_value)
                      else "not in the paper's Table I")
            path = f"{prefix.rstrip('/')}/{profile}_eta{row.eta:g}" if prefix else (
                f"{profile}_eta{row.eta:g}")
            lines += [
                "",
                "[[log]]",
                f"path = {_toml_string(path)}  # placeholder: the recording's path",
                f"profile = {_toml_string(profile)}",
                f"eta = {float(row.eta)!r}",
                f"damping_nms_per_rad = {damping!r}  # {beside}; from {row.n} collisions",
            ]
    return "\n".join(lines) + "\n"


def write_plan(text: str, out: Path) -> Path:
    """Check ``text`` parses as TOML, then write it to ``out`` atomically."""
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:  # a bug here, never the user's input
        raise AssertionError(f"rigtwin plan produced invalid TOML: {err}") from err
    check_output_file(Path(out), "plan")
    with atomic_output(Path(out)) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(out)
