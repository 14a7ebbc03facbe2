"""The canonical trial table: one schema for a recorded log or a simulated run.

Per sample (time as float seconds from the log's first encoder sample, SI units in the names):

``t_s, theta_r_rad, omega_r_rad_s, theta_e_rad, omega_e_rad_s, force_n, tau_r_nm,
damping_nms_per_rad``

``force_n``, ``tau_r_nm`` and ``damping_nms_per_rad`` are nullable: *null* means "no reading at
this sample" (a gap, an empty ``effort``), while NaN is kept as NaN, a reading the sensor itself
reported as not-a-number. The two are never conflated.

Per log, a :class:`LogMeta` stored as JSON in the Parquet file's schema metadata (key
``rigtwin.log``): source, campaign, log, profile, η, the constant damping, every parameter used,
software version, the content key, input hashes, clock offset, quality flags.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pyarrow as pa

from rigtwin.pipeline import __version__
from rigtwin.pipeline.errors import DatasetError
from rigtwin.twin.signals import SIGNAL_COLUMNS, Signals

__all__ = [
    "META_KEY",
    "META_SHA256_KEY",
    "NULLABLE_COLUMNS",
    "TRIAL_SCHEMA",
    "LogMeta",
    "content_key",
    "derive_seed",
    "signals_from_table",
    "table_from_signals",
    "validate_table",
]

META_KEY = b"rigtwin.log"
META_SHA256_KEY = b"rigtwin.log.sha256"
"""SHA-256 (hex) of the ``rigtwin.log`` metadata: Parquet's page checksums cover the data pages,
not the footer where the metadata lives, so a flipped footer byte would otherwise pass unseen."""
NULLABLE_COLUMNS = frozenset({"force_n", "tau_r_nm", "damping_nms_per_rad"})

_UNITS = {
    "t_s": "s",
    "theta_r_rad": "rad",
    "omega_r_rad_s": "rad/s",
    "theta_e_rad": "rad",
    "omega_e_rad_s": "rad/s",
    "force_n": "N",
    "tau_r_nm": "N*m",
    "damping_nms_per_rad": "N*m*s/rad",
}

TRIAL_SCHEMA = pa.schema(
    [
        pa.field(
            name,
            pa.float64(),
            nullable=name in NULLABLE_COLUMNS,
            metadata={b"unit": _UNITS[name].encode()},
        )
        for name in SIGNAL_COLUMNS
    ],
    metadata={b"rigtwin.schema": b"trial/1", b"rigtwin.time": b"float seconds from first sample"},
)
"""The per-sample schema, explicit (never inferred), checked on write and on read."""


@dataclass(frozen=True, kw_only=True)
class LogMeta:
    """What one log (or run) is: condition, provenance, parameters, quality.

    ``log`` is the manifest's ``path`` for hardware or the run's name for a simulation; ``key``
    identifies the content (see :func:`content_key`) and names the file in the dataset.
    """

    source: str
    campaign: str
    log: str
    profile: str
    eta: float
    damping_nms_per_rad: float | None
    params: Mapping[str, Any]
    key: str
    software_version: str = __version__
    inputs: Mapping[str, str] = field(default_factory=dict)
    """Input file (relative path) → SHA-256."""
    manifest_entry: Mapping[str, Any] = field(default_factory=dict)
    clock_offset_s: float | None = None
    quality: Mapping[str, Any] = field(default_factory=dict)
    """Quality flags, e.g. gaps, saturated samples, NaN readings, clock-offset fit residual."""
    run: Mapping[str, Any] = field(default_factory=dict)
    """How a simulated run was made (model, time step, seed, variation); empty for hardware."""
    thresholds: Mapping[str, float] = field(default_factory=dict)
    """Segmentation thresholds of the campaign (``onset_force_n``, …); empty: docs/metrics.md's."""

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True, default=_json_default)

    @classmethod
    def from_json(cls, text: str | bytes, *, where: str = "") -> LogMeta:
        try:
            raw = json.loads(text)
            return cls(**raw)
        except (ValueError, TypeError) as err:
            raise DatasetError(
                f"{where}: the rigtwin.log metadata is unreadable ({err}); the file was not "
                "written by rigtwin or is corrupt: re-create it with rigtwin ingest/simulate"
            ) from err

    @property
    def condition(self) -> tuple[str, float]:
        """``(profile, eta)`` (docs/logs.md: several logs may share a condition)."""
        return (self.profile, self.eta)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    raise TypeError(f"cannot store {type(value).__name__} in log metadata")


def _digest(parts: tuple[Any, ...]) -> bytes:
    """SHA-256 of the canonical JSON of ``parts`` (sorted keys; NumPy scalars as numbers)."""
    blob = json.dumps(parts, sort_keys=True, default=_json_default).encode()
    return hashlib.sha256(blob).digest()


def content_key(*parts: Any) -> str:
    """A stable 20-hex-digit key from JSON-serialisable parts (input hashes, entry, params)."""
    return _digest(parts).hex()[:20]


def derive_seed(*parts: Any, bits: int = 63) -> int:
    """rigtwin's one seed derivation: a ``bits``-bit seed (1 to 64) from JSON-serialisable
    ``parts``, the leading bits of the SHA-256 of their canonical JSON (as :func:`content_key`).

    A seed derived this way depends on its parts only (the user's seed and what names the
    thing seeded, e.g. a condition or a design), never on an order of draws or a process, so the
    same thing gets the same strikes wherever and whenever it is simulated.
    """
    return int.from_bytes(_digest(parts)[:8], "big") >> (64 - bits)


def table_from_signals(signals: Signals, meta: LogMeta) -> pa.Table:
    """The canonical table of ``signals`` with ``meta`` attached (NaN stays NaN, not null)."""
    arrays = [pa.array(np.asarray(col, dtype=np.float64), type=pa.float64(),
                       from_pandas=False) for col in signals.columns().values()]
    table = pa.Table.from_arrays(arrays, schema=TRIAL_SCHEMA)
    return with_meta(table, meta)


def with_meta(table: pa.Table, meta: LogMeta) -> pa.Table:
    """``table`` with ``meta`` in its schema metadata (replacing any earlier one)."""
    metadata = dict(TRIAL_SCHEMA.metadata or {})
    text = meta.to_json().encode()
    metadata[META_KEY] = text
    metadata[META_SHA256_KEY] = hashlib.sha256(text).hexdigest().encode()
    return table.replace_schema_metadata(metadata)


def validate_table(table: pa.Table, *, where: str) -> None:
    """Raise ``DatasetError`` unless ``table`` has exactly the canonical columns and types.

    Non-nullable columns must hold no nulls, and ``t_s`` must increase strictly.
    """
    names = table.schema.names
    if names != list(SIGNAL_COLUMNS):
        raise DatasetError(
            f"{where}: columns {names} differ from the canonical {list(SIGNAL_COLUMNS)}"
        )
    for name in SIGNAL_COLUMNS:
        column = table.column(name)
        if column.type != pa.float64():
            raise DatasetError(f"{where}: column {name!r} is {column.type}, expected double")
        if name not in NULLABLE_COLUMNS and column.null_count:
            raise DatasetError(f"{where}: column {name!r} has {column.null_count} nulls")
    t = table.column("t_s").to_numpy()
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        bad = int(np.argmax(np.diff(t) <= 0))
        raise DatasetError(f"{where}: t_s does not increase at row {bad + 1} (t = {t[bad + 1]})")


def signals_from_table(table: pa.Table) -> Signals:
    """The table's columns as :class:`Signals` (nulls become NaN, so check ``table`` for nulls
    where the distinction matters)."""
    columns = {
        name: table.column(name).to_numpy(zero_copy_only=False).astype(np.float64)
        for name in SIGNAL_COLUMNS
    }
    return Signals(**columns)
