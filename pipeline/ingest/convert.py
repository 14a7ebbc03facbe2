"""Unit conversions of docs/logs.md Form 3 and the int32 position counter's exact unwrap.

The conversions themselves are :class:`rigtwin.twin.params.MotorParams` methods (``qc_to_rad``,
``rpm_to_rad_s``, ``ma_to_nm`` and their inverses); this module adds the integer side.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["INT32_MAX", "INT32_MIN", "unwrap_int32", "wrap_difference"]

INT32_MIN = -(2**31)
INT32_MAX = 2**31 - 1
_SPAN = 2**32


def wrap_difference(d: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """Integer differences folded into [−2³¹, 2³¹): a jump near ±2³² is a wrap, not motion."""
    d = np.asarray(d, dtype=np.int64)
    return np.asarray(((d + 2**31) % _SPAN) - 2**31, dtype=np.int64)


def unwrap_int32(counts: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """The int32 counter ``counts`` unwrapped exactly, in int64, starting at ``counts[0]``.

    Each step between samples is taken modulo 2³² into [−2³¹, 2³¹), so the result is exact
    (integer arithmetic throughout) across any number of forward and backward wraps, provided
    the shaft turns by less than 2³¹ counts between two samples.
    """
    c = np.asarray(counts, dtype=np.int64)
    if c.size == 0:
        return c.copy()
    out = np.empty_like(c)
    out[0] = c[0]
    np.cumsum(wrap_difference(np.diff(c)), out=out[1:])
    out[1:] += c[0]
    return out
