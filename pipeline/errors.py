"""The pipeline's one exception family: every error :mod:`rigtwin.pipeline` raises on bad input.

Every message names the file, the field, row or time, and what to do about it. Third-party errors
are caught at the boundary and re-raised as one of these ``from`` the original. The command line
prints any of them as ``rigtwin: error: …`` and exits with status 2.

::

    PipelineError
    ├── ManifestError        the campaign manifest
    ├── ThresholdError       segmentation thresholds ([segmentation], a log's stored ones)
    ├── LogFormatError       a rig log
    │   └── LogRefusedError  one log refused, every problem listed
    ├── IngestError          ingest's own settings
    ├── DatasetError         a Parquet dataset or one of its logs
    ├── AnalysisError        segmentation and metrics of signals or tables
    ├── SimulateError        simulated runs
    ├── IdentifyError        identification
    ├── ReplayError          replay
    ├── ReportError          reports and plans
    ├── SweepError           design sweeps
    │   ├── GridError        --grid, --variation
    │   └── ClusterError     the Dask cluster
    ├── CalibrationError     calibration: the targets file, --params, its settings
    ├── DemoError            the demo
    └── OutputError          an output folder rigtwin does not own, or a write the system refused
"""

from __future__ import annotations

__all__ = [
    "AnalysisError",
    "CalibrationError",
    "ClusterError",
    "DatasetConflictError",
    "DatasetError",
    "DemoError",
    "GridError",
    "IdentifyError",
    "IngestError",
    "LogFormatError",
    "LogRefusedError",
    "ManifestError",
    "OutputError",
    "PipelineError",
    "PredictError",
    "ReplayError",
    "ReportError",
    "SimulateError",
    "SweepError",
    "ThresholdError",
]


class PipelineError(Exception):
    """Base of every error the pipeline raises on bad input."""


class ManifestError(PipelineError):
    """The campaign manifest is malformed: unknown or missing key, wrong type, bad path."""


class ThresholdError(PipelineError):
    """Segmentation thresholds are invalid: not numbers, negative, release above onset, unknown."""


class LogFormatError(PipelineError):
    """A rig log cannot be read as any form of docs/logs.md, or its content is invalid."""


class LogRefusedError(LogFormatError):
    """A log refused for one or more reasons; ``problems`` lists each (file, field/row/time,
    remedy) so that all of them are reported at once."""

    def __init__(self, where: str, problems: list[str]) -> None:
        self.where = where
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{where}: refused ({len(self.problems)} problem"
                         f"{'s' if len(self.problems) > 1 else ''}):\n{lines}")


class IngestError(PipelineError):
    """Ingest cannot run with the settings given (e.g. a non-positive ``--rate-hz``)."""


class DatasetError(PipelineError):
    """A Parquet dataset is missing, unreadable, corrupt, or does not hold what was asked."""


class DatasetConflictError(DatasetError):
    """Two datasets (or one) hold different content for the same log of the same campaign."""


class AnalysisError(PipelineError):
    """Signals or a trials table cannot be segmented or measured as asked."""


class SimulateError(PipelineError):
    """Simulated runs cannot be made: unknown model, no collision asked for, invalid condition."""


class IdentifyError(PipelineError):
    """Identification cannot start: no hardware log, no collision, unknown parameter."""


class ReplayError(PipelineError):
    """A replay cannot be made: no such log or collision, unreadable parameters."""


class ReportError(PipelineError):
    """A report cannot be made from the given datasets (e.g. no complete collision)."""


class SweepError(PipelineError):
    """A design sweep cannot run: bad settings, no candidate with a finite ``Cvr``."""


class GridError(SweepError):
    """A grid spec (``--grid``) or a ``--variation`` setting is malformed or out of range."""


class ClusterError(SweepError):
    """The Dask scheduler cannot be reached, or dask.distributed is not installed."""


class PredictError(PipelineError):
    """A prediction cannot run: no identified twin in the folder, no condition to predict."""


class CalibrationError(PipelineError):
    """A targets file, a ``--params`` setting or a calibration option is malformed."""


class DemoError(PipelineError):
    """The demo cannot run: no shipped campaign, or a stage refused its input."""


class OutputError(PipelineError):
    """An output cannot be written: ``--out`` is not a folder rigtwin owns (a file, a dataset, a
    folder of other files or of another command), or the system refused a write (permission,
    read-only file system, full disk); the message names the path and the remedy."""
