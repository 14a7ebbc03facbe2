"""A campaign's segmentation thresholds: the numbers that decide where a collision starts and ends.

They are campaign settings (the manifest's ``[segmentation]`` table) stored with every log
(``LogMeta.thresholds``), so they live with the storage layer;
:mod:`rigtwin.pipeline.analysis.segment`
applies them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

from rigtwin.pipeline.errors import ThresholdError

__all__ = ["SegmentThresholds"]


@dataclass(frozen=True, kw_only=True)
class SegmentThresholds:
    """A campaign's segmentation thresholds (docs/metrics.md defaults).

    ``onset_force_n`` = ``F_on``, ``release_force_n`` = ``F_off``, ``window_s`` = ``W``;
    ``quiet_s`` is the quiet time that must precede an onset and ``release_hold_s`` the time
    ``F < F_off`` must hold to end a collision.
    """

    onset_force_n: float = 1.0
    release_force_n: float = 0.5
    window_s: float = 0.5
    quiet_s: float = 0.1
    release_hold_s: float = 0.02

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ThresholdError(
                    f"segmentation threshold {f.name} = {value!r} must be a number")
            if not (math.isfinite(value) and value >= 0):
                raise ThresholdError(
                    f"segmentation threshold {f.name} = {value!r} must be finite and >= 0"
                )
        if self.window_s <= 0:
            raise ThresholdError(f"segmentation threshold window_s = {self.window_s!r} must be > 0")
        if self.release_force_n > self.onset_force_n:
            raise ThresholdError(
                f"segmentation thresholds: release_force_n ({self.release_force_n}) is above "
                f"onset_force_n ({self.onset_force_n}); the release threshold must not exceed "
                "the onset threshold"
            )

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | None) -> SegmentThresholds:
        """Thresholds from a mapping such as ``LogMeta.thresholds`` (empty → the defaults).

        Unknown keys raise, naming the key and the known ones.
        """
        if not values:
            return cls()
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ThresholdError(
                f"segmentation thresholds: unknown key(s) {', '.join(map(repr, unknown))}; "
                f"known keys are {', '.join(sorted(known))}"
            )
        return cls(**{k: float(v) for k, v in values.items()})

    def as_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}
