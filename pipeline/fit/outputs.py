"""The files a fit leaves: ``identification.json``, ``identified.toml`` and the fit page.

``identified.toml`` is a ``[rig]`` table (docs/logs.md keys) to reuse as a manifest override:
the campaign's nominal parameters with the identified ones put in (:func:`identified_params`).
:func:`load_identified` reads it back (``rigtwin replay --params``), with the load-cell values
of the ``identification.json`` beside it.
"""

from __future__ import annotations

import json
import math
import tomllib
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import tomli_w

from rigtwin.pipeline.errors import ReplayError
from rigtwin.pipeline.fit.page import Figures, write_fit_page
from rigtwin.pipeline.fit.parameters import rig_overrides
from rigtwin.pipeline.fit.result import FitResult
from rigtwin.pipeline.storage.atomic import atomic_output, remove_stale_partials, write_json
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams

__all__ = ["identified_params", "load_identified", "write_outputs"]


def identified_params(result: FitResult) -> RigParams:
    """The campaign's nominal parameters with the identified rig values put in (only those
    flagged identifiable), the nuisance ones too: they are part of the fitted twin.

    A law's parameters go in together when one of them alone would make a rig the twin cannot
    run (a Stribeck hump identified but not its velocity): then every fitted value of the law's
    structure goes in, the twin as it was fitted."""
    base = result.problem.logs[0].params
    entries = result.entries()
    changes = rig_overrides({s.key: result.values[s.key] for s in result.problem.fitted
                             if entries[s.key]["identifiable"]})
    try:
        return base.with_overrides(**changes)
    except ParameterError:
        fitted = rig_overrides({s.key: result.values[s.key] for s in result.problem.fitted})
        return base.with_overrides(**fitted)


def _toml(result: FitResult) -> str:
    lines = ["# rigtwin identify: the twin's parameters fitted to the hardware logs of",
             f"# {result.problem.dataset or 'the dataset'} ({result.problem.n_train} collisions,"
             f" converged = {str(result.converged).lower()}).",
             "# A [rig] table to reuse as a manifest override (docs/logs.md keys).", "#"]
    if result.adequacy and not result.adequacy.get("adequate", True):
        lines[-1:-1] = ["# WARNING: the twin does not explain these logs (identification.json's",
                        "# \"adequacy\": its reasons); the values below may be biased."]
    for key, entry in result.entries().items():
        ci = entry["ci95"]
        interval = (f"95 % CI [{ci[0]:.6g}, {ci[1]:.6g}]" if ci else
                    f"NOT identifiable ({entry.get('reason', '')}); nominal kept")
        role = " (nuisance)" if key in result.nuisance else ""
        lines.append(f"# {key}{role} = {entry['value']:.6g} {entry['unit']}, initial "
                     f"{entry['initial']:.6g}, {interval}")
    body = tomli_w.dumps({"rig": {**identified_params(result).to_manifest(),
                                  **_variation_table(result)}})
    return "\n".join(lines) + "\n\n" + body


def _variation_table(result: FitResult) -> dict[str, Any]:
    """``[rig.variation]``: the identified strike-to-strike variation (docs/logs.md), the terms
    with a finite value."""
    terms = result.predictive.get("variation", {})
    table = {name: float(f"{t['value']:.6g}") for name, t in terms.items()
             if t.get("value") is not None and math.isfinite(float(t["value"]))}
    return {"variation": table} if table else {}


def write_outputs(result: FitResult, out: Path, *, page: bool = True,
                  executor: Executor | None = None, figures: Figures | None = None
                  ) -> dict[str, Path]:
    """``identification.json``, ``identified.toml`` and (``page``) the fit page in ``out``, its
    ``figures`` those started already (:func:`rigtwin.pipeline.fit.page.draw_figures`), else
    drawn in ``executor``'s workers when one is given (a local pool).

    Each file is written atomically, so a killed run leaves no partial file, and
    ``identification.json``, the result the other commands read, comes last: once it is there
    the rest of its run is too. Temporary files a killed earlier run left in ``out`` are removed
    first (only rigtwin's own, of processes that are gone)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_partials(out)
    paths: dict[str, Path] = {}
    with atomic_output(out / "identified.toml") as tmp:
        tmp.write_text(_toml(result), encoding="utf-8")
    paths["toml"] = out / "identified.toml"
    if page:
        paths["page"] = write_fit_page(result, out, executor=executor, figures=figures)
    paths["json"] = write_json(out / "identification.json", result.as_json(), default=float)
    return paths


def load_identified(path: Path) -> tuple[dict[str, Any], dict[str, float]]:
    """``([rig] table, load-cell values)`` of an ``identified.toml`` (and the
    ``identification.json`` beside it, for the load-cell delay, gain and offset if fitted)."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise ReplayError(f"{path}: cannot read the parameters ({err}); pass the "
                            "identified.toml that rigtwin identify wrote") from err
    rig = doc.get("rig")
    if not isinstance(rig, dict):
        raise ReplayError(f"{path}: no [rig] table; pass the identified.toml that rigtwin "
                            "identify wrote (or any TOML file with a [rig] table)")
    rig = {k: v for k, v in rig.items() if k != "variation"}  # the strikes', not the rig's
    sensor: dict[str, float] = {}
    beside = path.parent / "identification.json"
    if beside.is_file():
        try:
            fitted = json.loads(beside.read_text(encoding="utf-8"))
            params = {**fitted.get("nuisance", {}), **fitted.get("parameters", {})}
        except (ValueError, AttributeError):
            params = {}
        for key in ("load_cell_delay_s", "force_gain", "force_offset_n"):
            if key in params and params[key].get("identifiable"):
                sensor[key] = float(params[key]["value"])
    return rig, sensor
