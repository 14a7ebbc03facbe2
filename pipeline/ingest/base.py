"""What every log reader returns, the reader Protocol, and the registry of log forms.

A reader turns one log (docs/logs.md Form 1, 2 or 3, or any of them mapped by Form 4's channels)
into a :class:`RawLog`: three streams in SI units at the pinion, each on its own sample times,
nothing resampled or dropped. Everything after that (checks, clock offset, resampling,
collisions) is common to all forms (``process.py``).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.errors import LogRefusedError
from rigtwin.pipeline.storage.manifest import Channel
from rigtwin.twin.params import RigParams

__all__ = [
    "CHUNK_MESSAGES",
    "Index",
    "JointSamples",
    "LogReader",
    "LogRefusedError",
    "RawLog",
    "ReadContext",
    "WrenchSamples",
    "index_take",
    "number_of",
    "sha256_file",
]

FloatArray = npt.NDArray[np.float64]
CHUNK_MESSAGES = 100_000
"""Default of :attr:`ReadContext.chunk_messages`."""
Index = npt.NDArray[np.int64] | None
"""Each sample's number in its log, for messages (message index, file line, …); ``None`` when
sample ``k`` is number ``k`` (every message kept, in order): a long bag then holds no array of
numbers that only an error message would read."""


def number_of(index: Index, k: int) -> int:
    """The number in its log of sample ``k``."""
    return k if index is None else int(index[k])


def index_take(index: Index, which: npt.NDArray[Any]) -> npt.NDArray[np.int64]:
    """The numbers of the samples ``which`` selects (a boolean mask, or positions)."""
    if index is not None:
        return np.asarray(index[which], dtype=np.int64)
    if which.dtype == np.bool_:
        return np.flatnonzero(which).astype(np.int64, copy=False)
    return which.astype(np.int64, copy=False)


@dataclass(frozen=True, kw_only=True, eq=False)
class JointSamples:
    """One joint as recorded: times [s, relative to the log's reference], θ [rad] at the pinion,
    θ̇ [rad/s], torque [N·m] (``None``: not recorded). ``where`` names each sample for messages
    (``"message"`` or ``"row"``), ``index`` its number there (message index or file line;
    :data:`Index`)."""

    source: str
    t_s: FloatArray
    theta_rad: FloatArray
    omega_rad_s: FloatArray | None
    effort_nm: FloatArray | None
    index: Index
    where: str = "message"


@dataclass(frozen=True, kw_only=True, eq=False)
class WrenchSamples:
    """The load cell as recorded: times [s], force [N]; ``missing`` marks samples without a
    reading (an empty CSV field), distinct from a NaN the sensor reported."""

    source: str
    t_s: FloatArray
    force_n: FloatArray
    missing: npt.NDArray[np.bool_]
    index: Index
    where: str = "message"


@dataclass(frozen=True, kw_only=True, eq=False)
class RawLog:
    """One log as its reader found it.

    ``force_clock`` is ``"shared"`` when the load cell's times are on the encoders' clock (bags)
    and ``"own"`` when they are not (CSV: the DAQ clock, offset to be estimated).
    """

    form: str
    robot: JointSamples
    environment: JointSamples
    load_cell: WrenchSamples
    files: tuple[Path, ...]
    force_clock: str = "shared"
    notes: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class ReadContext:
    """What a reader needs from the manifest: topic names, the channel of each signal (docs/logs.md
    Form 4; a signal without one takes its form's default), message definitions and the rig's
    motor parameters."""

    rig: RigParams
    topics: Mapping[str, str]
    decode: str = "bulk"
    """``"bulk"``: decode only the fields used, vectorised over messages of one layout;
    ``"rosbags"``: rosbags' deserializer for every message (slower; same result)."""
    channels: Mapping[str, Channel] = field(default_factory=dict)
    types: tuple[Path, ...] = ()
    """``[types] definitions``: ``.msg`` files for bags that carry no definitions."""
    onset_force_n: float = 1.0
    """F_on of the campaign (docs/metrics.md): what counts as a collision for ``tare = auto``
    and the sign check."""
    chunk_messages: int = CHUNK_MESSAGES
    """How many messages of a topic a bag reader holds as bytes at once (decoded chunk by
    chunk, so memory does not grow with the bag's size in bytes; the result is the same for
    any chunk size)."""


class LogReader(Protocol):
    """One log form. ``form`` is its registry name."""

    form: str

    def detect(self, path: Path) -> bool:
        """Whether ``path`` is a log of this form (by its shape on disk, not its content)."""
        ...

    def files(self, path: Path) -> tuple[Path, ...]:
        """The files that make up the log (hashed into its provenance)."""
        ...

    def read(self, path: Path, ctx: ReadContext) -> RawLog:
        """Read the log; raise :class:`LogRefusedError` naming every problem found."""
        ...


def sha256_file(path: Path) -> str:
    """SHA-256 of a file's bytes, read in 1 MiB blocks (opened read-only)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(1 << 20):
            digest.update(block)
    return digest.hexdigest()
