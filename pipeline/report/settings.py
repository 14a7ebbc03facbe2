"""The report stage's settings that its command line shows as defaults (no heavy imports)."""

from __future__ import annotations

__all__ = ["DEFAULT_BOOTSTRAP", "DEFAULT_SEED"]

DEFAULT_BOOTSTRAP = 2000
"""Bootstrap resamples per condition for the 95 % intervals of α and β."""
DEFAULT_SEED = 0
"""Seed of the bootstrap."""
