"""Splitting a log into collisions (``docs/metrics.md``, "Splitting a log into collisions").

The rig strikes once per cycle, so a log holds a series of collisions. With the campaign's
thresholds ``F_on`` (onset), ``F_off`` (release) and window ``W``:

- onset ``t_on``: the first sample with ``F ≥ F_on`` after at least ``quiet_s`` (0.1 s) with
  ``F < F_off``, or since the log began;
- end ``t_off``: the first sample after ``t_on`` from which ``F < F_off`` holds for
  ``release_hold_s`` (20 ms);
- window ``[t_on, min(t_on + W, next onset))``;
- a collision whose window is cut short by the end of the log is ``complete = False`` (reported,
  left out of the statistics).

How the rules are read, exactly (the spec leaves these open):

- *Hysteresis.* The quiet period arms the detector; once armed, the first sample with
  ``F ≥ F_on`` is the onset, even when samples between ``F_off`` and ``F_on`` lie between the
  quiet period and it (a rising edge normally passes through that band). The onset disarms the
  detector until the next quiet period. The log's beginning arms it too.
- *Durations.* "``F < F_off`` for ``D``" means consecutive samples below ``F_off`` whose first
  and last time stamps are at least ``D`` apart (1 ns tolerance for the floating-point sample
  times), so 20 ms at 1 kHz takes 21 samples. A hold that the end of the log cuts short does
  not count.
- *NaN force samples* are neither ``≥ F_on`` nor ``< F_off``: a NaN never starts a collision,
  and it interrupts a quiet period or a release hold (a sensor that reports nothing is not
  known to read zero).
- *No release.* A collision whose force never releases before the log ends has
  ``i_off``/``t_off_s`` at the last sample and is ``complete = False`` as well.

Everything is vectorised over samples (numpy run-length logic and ``searchsorted``); Python
loops run only over collisions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.errors import AnalysisError
from rigtwin.pipeline.storage.thresholds import SegmentThresholds

__all__ = ["Collision", "SegmentThresholds", "split_collisions"]

_TIME_TOL_S = 1e-9
"""Tolerance on time comparisons (sample times are sums of floating-point periods)."""


@dataclass(frozen=True, kw_only=True)
class Collision:
    """One collision of a log.

    ``number`` is 1-based within the log. ``i_on`` is the onset sample, ``i_off`` the release
    sample (inclusive: the peak force is taken over ``i_on … i_off``), ``i_end`` the end of the
    window as an *exclusive* index (the window's samples are ``i_on … i_end - 1``). ``t_end_s``
    is the window's (exclusive) end time ``min(t_on + W, next onset)``.
    """

    number: int
    i_on: int
    i_off: int
    i_end: int
    t_on_s: float
    t_off_s: float
    t_end_s: float
    complete: bool

    @property
    def window(self) -> slice:
        """The window's samples as a slice."""
        return slice(self.i_on, self.i_end)

    @property
    def contact(self) -> slice:
        """The samples ``t_on … t_off`` (inclusive) as a slice."""
        return slice(self.i_on, self.i_off + 1)


def _runs(mask: npt.NDArray[np.bool_]) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """Start and last index (inclusive) of every run of True in ``mask``."""
    padded = np.concatenate(([False], mask, [False])).astype(np.int8)
    edges = np.diff(padded)
    starts = np.flatnonzero(edges == 1)
    lasts = np.flatnonzero(edges == -1) - 1
    return starts, lasts


def split_collisions(
    t_s: npt.ArrayLike,
    force_n: npt.ArrayLike,
    thresholds: SegmentThresholds | None = None,
) -> list[Collision]:
    """The collisions in a force trace, by the rules of docs/metrics.md (see the module docstring).

    ``t_s`` must increase strictly; ``force_n`` may hold NaN. Returns the collisions in time
    order, numbered from 1.
    """
    th = thresholds or SegmentThresholds()
    t = np.asarray(t_s, dtype=np.float64)
    f = np.asarray(force_n, dtype=np.float64)
    if t.ndim != 1 or f.shape != t.shape:
        raise AnalysisError(
            f"split_collisions: t_s {t.shape} and force_n {f.shape} must be 1-D of equal length"
        )
    n = len(t)
    if n == 0:
        return []
    if n > 1 and not np.all(np.diff(t) > 0):
        bad = int(np.argmax(np.diff(t) <= 0)) + 1
        raise AnalysisError(f"split_collisions: t_s does not increase at sample {bad}")

    with np.errstate(invalid="ignore"):
        high = f >= th.onset_force_n  # NaN → False
        quiet = f < th.release_force_n  # NaN → False
    high_idx = np.flatnonzero(high)
    if len(high_idx) == 0:
        return []

    q_start, q_last = _runs(quiet)
    # Arming: the sample at which a quiet run has lasted quiet_s (first and last stamps apart).
    arm_at = np.searchsorted(t, t[q_start] + th.quiet_s - _TIME_TOL_S, side="left")
    arms = arm_at[arm_at <= q_last]
    arms = np.concatenate(([-1], arms))  # the log's beginning arms the detector
    nxt = np.searchsorted(high_idx, arms, side="right")  # first high sample after each arm
    nxt = nxt[nxt < len(high_idx)]
    onsets = np.unique(high_idx[nxt])

    # Release candidates: starts of quiet runs that last release_hold_s before the run ends.
    holds = t[q_last] - t[q_start] >= th.release_hold_s - _TIME_TOL_S
    rel_starts = np.append(q_start[holds], n - 1)  # sentinel: no release → the last sample
    k = np.searchsorted(rel_starts[:-1], onsets, side="right")
    released = k < len(rel_starts) - 1
    i_off = rel_starts[k]

    t_on = t[onsets]
    t_next = np.append(t_on[1:], np.inf)
    t_end = np.minimum(t_on + th.window_s, t_next)
    i_end = np.searchsorted(t, t_end - _TIME_TOL_S, side="left")
    fits = t[-1] >= t_end - _TIME_TOL_S
    complete = fits & released

    return [
        Collision(
            number=j + 1,
            i_on=int(onsets[j]),
            i_off=int(i_off[j]),
            i_end=int(i_end[j]),
            t_on_s=float(t_on[j]),
            t_off_s=float(t[i_off[j]]),
            t_end_s=float(t_end[j]),
            complete=bool(complete[j]),
        )
        for j in range(len(onsets))
    ]
