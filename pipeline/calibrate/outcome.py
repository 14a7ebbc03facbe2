"""What a calibration found: :class:`CalibrationOutcome`, which the page and ``calibration.json``
show (:mod:`~rigtwin.pipeline.calibrate.page`) and the driver returns
(:mod:`~rigtwin.pipeline.calibrate.runner`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.calibrate import analysis
from rigtwin.pipeline.calibrate.objective import Evaluation, Settings
from rigtwin.pipeline.calibrate.search import SearchResult
from rigtwin.pipeline.calibrate.space import ParameterSpace
from rigtwin.pipeline.calibrate.targets import TargetSet

__all__ = ["CalibrationOutcome"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, kw_only=True, eq=False)
class CalibrationOutcome:
    """Everything a calibration found (what the page and ``calibration.json`` show)."""

    targets: TargetSet
    space: ParameterSpace
    settings: Settings
    start: Evaluation
    search: SearchResult
    best: Evaluation
    jacobian: FloatArray
    identifiability: analysis.Identifiability
    gradients: FloatArray
    cosines: FloatArray
    refits: tuple[analysis.GroupFit, ...]
    closest: tuple[analysis.GroupFit, ...]
    bootstrap: analysis.Bootstrap
    history: tuple[Evaluation, ...]
    computed: int
    cached: int
    elapsed_s: float
    info: Mapping[str, Any] = field(default_factory=dict)
    page: Path | None = None
