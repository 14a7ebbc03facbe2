"""The pipeline's one exception family.

Every message names the file, the field, row or time, and what to do about it. Third-party errors
are caught at the boundary and re-raised as one of these ``from`` the original.
"""

from __future__ import annotations

__all__ = [
    "ClusterError",
    "DatasetError",
    "DemoError",
    "GridError",
    "IdentifyError",
    "LogFormatError",
    "ManifestError",
    "PipelineError",
    "ReplayError",
    "ReportError",
    "SweepError",
]


class PipelineError(Exception):
    """Base of every error the pipeline raises on bad input."""


class ManifestError(PipelineError):
    """The campaign manifest is malformed: unknown or missing key, wrong type, bad path."""


class LogFormatError(PipelineError):
    """A rig log cannot be read as any form of docs/logs.md, or its content is invalid."""


class DatasetError(PipelineError):
    """A Parquet dataset is missing, unreadable, corrupt, or does not hold what was asked."""


class ReportError(PipelineError):
    """A report cannot be made from the given datasets (e.g. no complete collision)."""


class IdentifyError(PipelineError):
    """Identification cannot start: no hardware log, no collision, unknown parameter."""


class ReplayError(PipelineError):
    """A replay cannot be made: no such log or collision, unreadable parameters."""


class DemoError(PipelineError):
    """The demo cannot run: no shipped campaign, or a stage refused its input."""


class SweepError(PipelineError):
    """A design sweep cannot run: bad settings, no candidate with a finite ``Cvr``."""


class GridError(SweepError):
    """A grid spec (``--grid``) or a ``--variation`` setting is malformed or out of range."""


class ClusterError(SweepError):
    """The Dask scheduler cannot be reached, or dask.distributed is not installed."""
