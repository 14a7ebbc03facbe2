"""The clock-offset search against a direct search over every contact–onset difference."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from hypothesis import given
from hypothesis import strategies as st

from rigtwin.pipeline.ingest.clock import estimate_offset

FloatArray = npt.NDArray[np.float64]


def direct_offset(contacts: FloatArray, onsets: FloatArray, *, prior: float = 0.0,
                  tol: float = 0.02) -> tuple[float, int] | None:
    """Every difference is a candidate; most onsets paired with a contact within ``tol`` wins,
    then nearness to ``prior``; the answer is the median of the paired differences."""
    if len(contacts) == 0 or len(onsets) == 0:
        return None
    best: tuple[int, float, float] | None = None
    for candidate in (contacts[:, None] - onsets[None, :]).ravel():
        near = np.abs(contacts[None, :] - (onsets[:, None] + candidate)).min(axis=1)
        key = (int(np.count_nonzero(near <= tol)), -abs(candidate - prior), float(candidate))
        if best is None or key[:2] > best[:2]:
            best = key
    assert best is not None
    j = np.abs(contacts[None, :] - (onsets[:, None] + best[2])).argmin(axis=1)
    diff = contacts[j] - onsets
    paired = np.abs(diff - best[2]) <= tol
    return float(np.median(diff[paired])), int(paired.sum())


@given(
    n=st.integers(1, 30),
    period=st.floats(0.8, 1.2),
    offset=st.floats(-3.0, 3.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_the_offset_is_that_of_the_direct_search(n: int, period: float, offset: float,
                                                  seed: int) -> None:
    rng = np.random.default_rng(seed)
    contacts = np.cumsum(period + rng.normal(0.0, 0.01, n)) + rng.uniform(0.0, 1.0)
    onsets = contacts - offset + rng.normal(0.0, 0.002, n)
    onsets = onsets[rng.random(n) > 0.1]  # some strikes the load cell missed
    spurious = rng.uniform(0.0, contacts[-1] + 1.0, rng.integers(0, 3)) - offset
    onsets = np.sort(np.concatenate([onsets, spurious]))
    expected = direct_offset(contacts, onsets)
    fit = estimate_offset(contacts, onsets)
    if expected is None:
        assert fit is None
        return
    assert fit is not None
    assert fit.pairs == expected[1]
    assert abs(fit.offset_s - expected[0]) < 1e-9


def test_a_long_recording_is_aligned() -> None:
    rng = np.random.default_rng(7)
    contacts = np.arange(3600) * 1.0 + 0.3 + rng.normal(0.0, 0.002, 3600)  # an hour of strikes
    onsets = contacts - 0.7 + rng.normal(0.0, 0.001, 3600)
    fit = estimate_offset(contacts, onsets)
    assert fit is not None
    assert fit.pairs == 3600
    assert abs(fit.offset_s - 0.7) < 1e-3
