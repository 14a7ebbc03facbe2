"""The identified twin of a ``rigtwin identify --out`` folder, for the commands that run it.

``identified.toml``'s ``[rig]`` gives the identified parameters, ``identification.json`` their
covariance (``parameter_covariance``) and the strike-to-strike ``variation``
(docs/rig.md, "The variation identified") and the twin's structural misfit on the conditions it
was fitted to (``discrepancy``: it corrects every prediction and widens its interval; a folder
without it, from an older rigtwin identify, predicts with the twin's own uncertainty only); a
test run on the identified rig takes from the campaign's manifest what is the test's rather than
the rig's (the trajectory, ``c0``, ``cmax``), the controller's feed-forward, and the nominal
``kr``, ``cir`` of the RMS power.
``rigtwin predict`` and ``rigtwin sweep --identified`` read the folder here.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.errors import PredictError
from rigtwin.pipeline.fit.prediction import IdentifiedTwin, with_nominal_feedforward
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams

__all__ = ["load_twin"]


def _read_json(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise PredictError(f"{path}: cannot read it ({err}); pass --identified the folder "
                           "rigtwin identify --out wrote") from err
    if not isinstance(doc, dict):
        raise PredictError(f"{path}: not an identification.json (not a JSON object)")
    return doc


def load_twin(identified: Path, rig: RigParams, thresholds: Any) -> tuple[IdentifiedTwin,
                                                                          dict[str, Any]]:
    """The identified twin of the folder ``identified`` (module docstring), for a test run
    with the manifest's ``rig`` settings (trajectory, ``c0``, ``cmax``; nominal ``kr``, ``cir``
    for the metrics) and segmentation ``thresholds``; and its identification.json."""
    import tomllib

    folder = Path(identified)
    doc = _read_json(folder / "identification.json")
    for key in ("variation", "parameter_covariance"):
        if key not in doc:
            raise PredictError(f"{folder / 'identification.json'}: no {key!r}; it was written "
                               "by an older rigtwin identify: run rigtwin identify again")
    toml_path = folder / "identified.toml"
    try:
        table = tomllib.loads(toml_path.read_text(encoding="utf-8")).get("rig")
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise PredictError(f"{toml_path}: cannot read it ({err}); pass --identified the folder "
                           "rigtwin identify --out wrote") from err
    if not isinstance(table, dict):
        raise PredictError(f"{toml_path}: no [rig] table, so not the identified.toml rigtwin "
                           "identify writes; pass --identified the folder rigtwin identify "
                           "--out wrote")
    table = {k: v for k, v in table.items() if k != "variation"}
    try:
        params = RigParams.from_manifest(table, where=f"{toml_path}: [rig]")
    except ParameterError as err:
        raise PredictError(f"{err}; pass the identified.toml rigtwin identify wrote") from err
    params = with_nominal_feedforward(
        replace(params, trajectory=rig.trajectory, c0_nms_per_rad=rig.c0_nms_per_rad,
                cmax_nms_per_rad=rig.cmax_nms_per_rad), rig)
    keys, matrix = _covariance(doc, folder / "identification.json", params)
    if not isinstance(doc["variation"], dict):
        raise PredictError(f"{folder / 'identification.json'}: \"variation\" is not an object "
                           "of terms; run rigtwin identify again")
    discrepancy = doc.get("discrepancy") or {}
    if not isinstance(discrepancy, dict) or not isinstance(discrepancy.get("statistics", {}),
                                                           dict):
        raise PredictError(f"{folder / 'identification.json'}: \"discrepancy\" is not the "
                           "object rigtwin identify writes; run rigtwin identify again")
    twin = IdentifiedTwin(params=params, keys=keys, covariance=matrix,
                          variation=doc["variation"],
                          discrepancy=discrepancy.get("statistics", {}),
                          metric_kr_nm_per_rad=rig.kr_nm_per_rad,
                          metric_cir_nms_per_rad=rig.cir_nms_per_rad, thresholds=thresholds)
    return twin, doc


def _covariance(doc: dict[str, Any], path: Path,
                params: RigParams) -> tuple[tuple[str, ...], npt.NDArray[np.float64]]:
    """``parameter_covariance``'s keys (rig parameters) and its square, finite matrix."""
    cov = doc["parameter_covariance"]
    remedy = "run rigtwin identify again"
    if not isinstance(cov, dict):
        raise PredictError(f"{path}: \"parameter_covariance\" is not an object; {remedy}")
    keys = tuple(cov.get("keys", ()))
    unknown = [k for k in keys if not isinstance(k, str) or not hasattr(params, k)]
    if unknown:
        raise PredictError(f"{path}: \"parameter_covariance\" names {unknown!r}, not rig "
                           f"parameters; {remedy}")
    try:
        matrix = np.asarray(cov.get("matrix", []), dtype=float).reshape(len(keys), len(keys))
    except (TypeError, ValueError) as err:
        raise PredictError(f"{path}: \"parameter_covariance\" matrix is not {len(keys)} x "
                           f"{len(keys)} numbers ({err}); {remedy}") from err
    if not np.isfinite(matrix).all():
        raise PredictError(f"{path}: \"parameter_covariance\" matrix holds a value that is not "
                           f"finite; {remedy}")
    return keys, matrix
