"""The DAQ clock's offset to the PC clock, estimated from the signals (docs/logs.md Form 3).

The encoders see contact begin when the plate's angle crosses the robot's (``δ = r·(θr − θe)``
turns positive, docs/rig.md); the load cell sees the force rise at the same instant. Each strike
gives one pair: the contact time on the PC clock (interpolated zero crossing of ``θr − θe``) and the
force onset on the DAQ clock. The offset ``PC = DAQ + offset`` is the one that pairs the most
onsets with a contact (within ``pair_tolerance_s``), the candidate nearest the start-aligned
guess winning ties (strikes are periodic, so whole periods are ambiguous otherwise), refined to
the median of the paired differences.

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
    keep = []
    falls = np.flatnonzero(~mask[1:] & mask[:-1]) + 1
    for i in edges:
        prev = last_true[i - 1]
        if prev >= 0 and t[i] - t[prev] < before_s:
            continue
        k = np.searchsorted(falls, i)
        end = t[falls[k]] if k < len(falls) else t[-1]
        if end - t[i] < after_s:
            continue
        keep.append(i)
    return np.asarray(keep, dtype=np.intp)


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


def estimate_offset(contacts_s: FloatArray, onsets_s: FloatArray, *, prior_s: float = 0.0,
                    pair_tolerance_s: float = 0.02) -> ClockFit | None:
    """The offset pairing force onsets with contacts (see the module docstring); ``None`` when
    no onset can be paired with any contact."""
    if len(contacts_s) == 0 or len(onsets_s) == 0:
        return None
    candidates = (contacts_s[:, None] - onsets_s[None, :]).ravel()
    best: tuple[int, float, float] | None = None
    for candidate in candidates:
        offset = float(candidate)
        shifted = onsets_s + offset
        k = np.clip(np.searchsorted(contacts_s, shifted), 1, len(contacts_s) - 1)
        near = np.minimum(np.abs(contacts_s[k] - shifted), np.abs(contacts_s[k - 1] - shifted))
        if len(contacts_s) == 1:
            near = np.abs(contacts_s[0] - shifted)
        count = int(np.count_nonzero(near <= pair_tolerance_s))
        key = (count, -abs(offset - prior_s), offset)
        if best is None or key[:2] > best[:2]:
            best = key
    assert best is not None
    shifted = onsets_s + best[2]
    j = np.abs(contacts_s[None, :] - shifted[:, None]).argmin(axis=1)
    diff = contacts_s[j] - onsets_s
    paired = np.abs(diff - best[2]) <= pair_tolerance_s
    median = float(np.median(diff[paired]))
    res = diff[paired] - median
    return ClockFit(offset_s=median, pairs=int(paired.sum()), contacts=len(contacts_s),
                    onsets=len(onsets_s), residual_std_s=float(np.std(res)),
                    residual_max_s=float(np.max(np.abs(res))))
