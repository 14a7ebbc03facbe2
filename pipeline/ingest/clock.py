"""The DAQ clock's offset to the PC clock, estimated from the signals (docs/logs.md Form 3).

The encoders see contact begin when the plate's angle crosses the robot's (``δ = r·(θr − θe)``
turns positive, docs/rig.md); the load cell sees the force rise at the same instant. Each strike
gives one pair: the contact time on the PC clock (interpolated zero crossing of ``θr − θe``) and the
force onset on the DAQ clock. The offset ``PC = DAQ + offset`` is the one that pairs the most
onsets with a contact (within ``pair_tolerance_s``), the candidate nearest the start-aligned
guess winning ties (strikes are periodic, so whole periods are ambiguous otherwise), refined to
the median of the paired differences.

The search is a cross-correlation of the two event trains, binned at a fraction of the tolerance
and computed by FFT: the number of pairs within the tolerance at every lag at once, in
``O(N log N)`` for ``N`` bins of the recording's length (trying every contact–onset difference
as a candidate, as a direct search does, costs ``O(n³)`` in the number of strikes).

Force onset times: the force jumps at impact (``F = dc·δ̇`` at ``δ = 0``), so where the first
sample above the level is a step (≥ 4× the level) the onset is put half a sample before it (the
expected instant within the sample interval), else at the linear crossing of the level.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["ClockFit", "contact_times", "estimate_offset", "force_onsets"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class ClockFit:
    """``offset_s``: add to DAQ times to get PC times; ``pairs``: strikes paired;
    residuals of the pairs about the offset [s]."""

    offset_s: float
    pairs: int
    contacts: int
    onsets: int
    residual_std_s: float
    residual_max_s: float


def _rising(mask: npt.NDArray[np.bool_], t: FloatArray, before_s: float,
            after_s: float) -> npt.NDArray[np.intp]:
    """Indices ``i`` where ``mask`` turns True, held False ``before_s`` and True ``after_s``."""
    edges = np.flatnonzero(mask[1:] & ~mask[:-1]) + 1
    if len(edges) == 0:
        return edges
    last_true = np.maximum.accumulate(np.where(mask, np.arange(len(mask)), -1))
    falls = np.flatnonzero(~mask[1:] & mask[:-1]) + 1
    prev = last_true[edges - 1]
    held_false = ~((prev >= 0) & (t[edges] - t[np.maximum(prev, 0)] < before_s))
    k = np.searchsorted(falls, edges)
    end = (np.where(k < len(falls), t[falls[np.minimum(k, len(falls) - 1)]], t[-1])
           if len(falls) else np.full(len(edges), t[-1]))
    held_true = ~(end - t[edges] < after_s)
    return np.asarray(edges[held_false & held_true], dtype=np.intp)


def contact_times(t_s: FloatArray, theta_r_rad: FloatArray, t_e_s: FloatArray,
                  theta_e_rad: FloatArray) -> FloatArray:
    """Times [s] where ``θr − θe`` turns positive and stays so ≥ 5 ms after ≥ 50 ms of not."""
    theta_e = np.interp(t_s, t_e_s, theta_e_rad)
    delta = theta_r_rad - theta_e
    idx = _rising(delta > 0, t_s, 0.05, 0.005)
    d0, d1 = delta[idx - 1], delta[idx]
    frac = np.where(d1 > d0, -d0 / np.where(d1 > d0, d1 - d0, 1.0), 0.0)
    return np.asarray(t_s[idx - 1] + frac * (t_s[idx] - t_s[idx - 1]), dtype=np.float64)


def force_onsets(t_s: FloatArray, force_n: FloatArray, level_n: float) -> FloatArray:
    """Times [s] where the force first exceeds ``level_n`` after ≥ 50 ms below it."""
    f = np.where(np.isfinite(force_n), force_n, 0.0)
    idx = _rising(f > level_n, t_s, 0.05, 0.002)
    f0, f1 = f[idx - 1], f[idx]
    step = f1 >= 4.0 * level_n
    frac = np.where(step, 0.5, (level_n - f0) / np.maximum(f1 - f0, 1e-12))
    return np.asarray(t_s[idx - 1] + frac * (t_s[idx] - t_s[idx - 1]), dtype=np.float64)


def _pair(contacts_s: FloatArray, onsets_s: FloatArray, offset_s: float,
          tolerance_s: float) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Each onset's difference to its nearest contact under ``offset_s``, and which pair."""
    shifted = onsets_s + offset_s
    k = np.clip(np.searchsorted(contacts_s, shifted), 1, max(len(contacts_s) - 1, 1))
    if len(contacts_s) == 1:
        nearest = np.zeros(len(onsets_s), dtype=np.intp)
    else:
        left_closer = np.abs(contacts_s[k - 1] - shifted) <= np.abs(contacts_s[k] - shifted)
        nearest = np.where(left_closer, k - 1, k)
    diff = contacts_s[nearest] - onsets_s
    return diff, np.abs(diff - offset_s) <= tolerance_s


def _convolve_counts(a: FloatArray, b: FloatArray) -> FloatArray:
    """The full convolution of two histograms of whole counts, by real FFT (numpy's: the
    ingest needs nothing of scipy), rounded to the whole counts it holds (round-off ~1e-12)."""
    size = len(a) + len(b) - 1
    n = 1 << (size - 1).bit_length()  # a power of two: the FFT's fast size
    spectrum = np.fft.rfft(a, n)
    spectrum *= np.fft.rfft(b, n)
    return np.rint(np.fft.irfft(spectrum, n)[:size])


def _pair_counts(contacts_s: FloatArray, onsets_s: FloatArray, bin_s: float,
                 half_width: int) -> tuple[FloatArray, FloatArray]:
    """``(lags_s, counts)``: how many (contact, onset) pairs lie within ``half_width`` bins of
    each lag ``contact − onset``, for every lag the two trains can have (binned, by FFT)."""
    c0, o0 = float(contacts_s.min()), float(onsets_s.min())
    ci = np.floor((contacts_s - c0) / bin_s).astype(np.intp)
    oi = np.floor((onsets_s - o0) / bin_s).astype(np.intp)
    c_hist = np.bincount(ci).astype(np.float64)
    o_hist = np.bincount(oi).astype(np.float64)
    corr = _convolve_counts(c_hist, o_hist[::-1])  # index m ↔ lag bin m − (len(o_hist) − 1)
    padded = np.concatenate([np.zeros(half_width + 1), corr, np.zeros(half_width)])
    running = np.cumsum(padded)
    counts = running[2 * half_width + 1:] - running[:len(corr)]  # sum over ±half_width bins
    lags = c0 - o0 + (np.arange(len(corr), dtype=np.float64) - (len(o_hist) - 1)) * bin_s
    return lags, np.asarray(counts, dtype=np.float64)


def estimate_offset(contacts_s: FloatArray, onsets_s: FloatArray, *, prior_s: float = 0.0,
                    pair_tolerance_s: float = 0.02) -> ClockFit | None:
    """The offset pairing force onsets with contacts (see the module docstring); ``None`` when
    no onset can be paired with any contact."""
    contacts_s = np.sort(np.asarray(contacts_s, dtype=np.float64))
    onsets_s = np.sort(np.asarray(onsets_s, dtype=np.float64))
    if len(contacts_s) == 0 or len(onsets_s) == 0:
        return None
    bin_s = pair_tolerance_s / 8.0
    lags, counts = _pair_counts(contacts_s, onsets_s, bin_s, half_width=8)
    top = counts.max()
    if top < 1:
        return None
    # Each run of lags near the best binned count is one candidate alignment (strike periods
    # make several); binning can miscount pairs at the tolerance's edge, so several are kept.
    # Within a run the exact criterion decides: the candidate offsets are the contact–onset
    # differences themselves, each scored by how many differences lie within the tolerance of
    # it; then nearness to the start-aligned guess.
    best: tuple[int, float] | None = None
    best_offset = 0.0
    for lo, hi in _candidate_runs(lags, counts, prior_s=prior_s, keep=_CANDIDATE_RUNS):
        diff, _ = _pair(contacts_s, onsets_s, 0.5 * (lo + hi), 0.0)
        d = np.sort(diff[(diff >= lo - pair_tolerance_s) & (diff <= hi + pair_tolerance_s)])
        if len(d) == 0:
            continue
        scores = (np.searchsorted(d, d + pair_tolerance_s, side="right")
                  - np.searchsorted(d, d - pair_tolerance_s, side="left"))
        order = np.lexsort((np.abs(d - prior_s), -scores))
        key = (int(scores[order[0]]), -abs(float(d[order[0]]) - prior_s))
        if best is None or key > best:
            best, best_offset = key, float(d[order[0]])
    if best is None:
        return None
    diff, paired = _pair(contacts_s, onsets_s, best_offset, pair_tolerance_s)
    if not paired.any():
        return None
    median = float(np.median(diff[paired]))
    res = diff[paired] - median
    return ClockFit(offset_s=median, pairs=int(paired.sum()), contacts=len(contacts_s),
                    onsets=len(onsets_s), residual_std_s=float(np.std(res)),
                    residual_max_s=float(np.max(np.abs(res))))


_CANDIDATE_RUNS = 16
"""How many runs of high binned counts the exact criterion examines."""


def _candidate_runs(lags_s: FloatArray, counts: FloatArray, *, prior_s: float,
                    keep: int) -> list[tuple[float, float]]:
    """The first and last lag of the ``keep`` runs of consecutive lags with the highest binned
    counts (of equal counts, those nearest ``prior_s``)."""
    nonzero = np.flatnonzero(counts >= 1.0)
    if len(nonzero) == 0:
        return []
    starts = np.concatenate([[0], np.flatnonzero(np.diff(nonzero) > 1) + 1])
    ends = np.concatenate([starts[1:], [len(nonzero)]]) - 1
    peak = np.maximum.reduceat(counts[nonzero], starts)
    first, last = lags_s[nonzero[starts]], lags_s[nonzero[ends]]
    best = np.lexsort((np.abs(0.5 * (first + last) - prior_s), -peak))[:keep]
    return [(float(first[i]), float(last[i])) for i in best]
