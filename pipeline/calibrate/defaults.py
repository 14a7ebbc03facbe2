"""The calibration's defaults, in a module light enough for the command line to import.

``DEFAULT_BUDGET``: with the twin, 10 strikes and the paper's three η, one evaluation is 90
simulated strikes (≈ 2 s on one core), so the whole default calibration of
``data/paper/targets.toml`` (7 free parameters, 5 groups: at most 1 + 54 + 2·2·9 + 7 + 2·5 + 8 = 116
evaluations) takes a few minutes on the default 2 workers (docs/calibration.md gives the measured
time).
"""

from __future__ import annotations

__all__ = [
    "DEFAULT_BOOTSTRAP",
    "DEFAULT_BUDGET",
    "DEFAULT_MODEL",
    "DEFAULT_POLISH",
    "DEFAULT_RESTARTS",
    "DEFAULT_STRIKES",
]
DEFAULT_MODEL = "twin"
DEFAULT_BUDGET = 54
"""CMA-ES evaluations, over all restarts (3 generations of 9 per restart for 7 parameters)."""
DEFAULT_RESTARTS = 2
DEFAULT_POLISH = 2
"""Levenberg–Marquardt iterations after each CMA-ES run."""
DEFAULT_BOOTSTRAP = 8
DEFAULT_STRIKES = 10
"""Strikes per condition: the paper's statistics are over 10 trials (§VI)."""
