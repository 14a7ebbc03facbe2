"""The range of ingest's grid rate (``--rate-hz``), in a module of its own so that the command
line checks it without importing the ingest itself."""

from __future__ import annotations

__all__ = ["RATE_MAX_HZ", "RATE_MIN_HZ"]

RATE_MIN_HZ = 50.0
"""The lowest grid rate [Hz]: below it a 20 ms release hold is a single sample and a strike a
handful of samples."""
RATE_MAX_HZ = 100_000.0
"""The highest grid rate [Hz]: beyond it the grid outgrows any rig's sensors many times over."""
