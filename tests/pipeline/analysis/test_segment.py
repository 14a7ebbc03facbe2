"""Collision splitting (docs/metrics.md, "Splitting a log into collisions") on hand-built traces."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rigtwin.pipeline.analysis.segment import SegmentThresholds, split_collisions
from rigtwin.pipeline.errors import PipelineError

RATE_HZ = 1000.0


def trace(duration_s: float, *pulses: tuple[int, int, float], rate_hz: float = RATE_HZ):
    """Time axis and a force that is 0 except ``value`` on samples ``[start, stop)``."""
    n = round(duration_s * rate_hz)
    t = np.arange(n) / rate_hz
    f = np.zeros(n)
    for start, stop, value in pulses:
        f[start:stop] = value
    return t, f


def test_single_rectangle_pulse():
    t, f = trace(2.0, (500, 550, 5.0))
    (c,) = split_collisions(t, f)
    assert (c.number, c.i_on, c.i_off, c.i_end) == (1, 500, 550, 1000)
    assert c.t_on_s == pytest.approx(0.5)
    assert c.t_off_s == pytest.approx(0.55)
    assert c.t_end_s == pytest.approx(1.0)
    assert c.complete
    assert (c.window, c.contact) == (slice(500, 1000), slice(500, 551))


def test_no_force_no_collision():
    t, f = trace(1.0)
    assert split_collisions(t, f) == []
    assert split_collisions([], []) == []


@pytest.mark.parametrize(("gap_samples", "expected"), [(50, 1), (90, 1), (110, 2), (300, 2)])
def test_onset_needs_a_quiet_tenth_of_a_second(gap_samples, expected):
    t, f = trace(3.0, (500, 550, 5.0), (550 + gap_samples, 600 + gap_samples, 5.0))
    collisions = split_collisions(t, f)
    assert len(collisions) == expected
    assert collisions[0].i_off == 550  # the 20 ms release still ends the first collision
    if expected == 2:
        assert collisions[1].i_on == 550 + gap_samples


def test_quiet_period_counts_from_first_to_last_quiet_sample():
    # 0.1 s at 1 kHz: quiet samples whose stamps are 0.1 s apart, i.e. 101 of them
    t, f = trace(3.0, (500, 550, 5.0), (651, 700, 5.0))
    assert len(split_collisions(t, f)) == 2
    t, f = trace(3.0, (500, 550, 5.0), (650, 700, 5.0))
    assert len(split_collisions(t, f)) == 1


@pytest.mark.parametrize("start", [0, 10])
def test_log_beginning_arms_the_detector(start):
    t, f = trace(1.0, (start, start + 30, 5.0))
    (c,) = split_collisions(t, f)
    assert c.i_on == start


def test_hysteresis_band_between_quiet_and_onset():
    # a slow rise through F_off ≤ F < F_on does not disarm: the onset is the first F ≥ F_on
    t, f = trace(2.0, (470, 500, 0.7), (500, 540, 5.0))
    (c,) = split_collisions(t, f)
    assert c.i_on == 500
    # ... but force that never drops below F_off after a collision never re-arms it
    t, f = trace(3.0, (500, 540, 5.0), (540, 900, 0.7), (900, 950, 5.0))
    (c,) = split_collisions(t, f)
    assert c.i_on == 500
    assert c.i_off == 950  # it released only once the force fell below F_off


def test_release_needs_twenty_milliseconds_below_f_off():
    # a 15 ms dip does not end the collision, a 25 ms dip does
    t, f = trace(2.0, (500, 530, 5.0), (545, 560, 5.0))
    (c,) = split_collisions(t, f)
    assert c.i_off == 560
    t, f = trace(2.0, (500, 530, 5.0), (555, 570, 5.0))
    (c,) = split_collisions(t, f)
    assert c.i_off == 530
    # exactly 20 ms: samples 530 … 550 (21 samples) below F_off
    t, f = trace(2.0, (500, 530, 5.0), (551, 560, 5.0))
    assert split_collisions(t, f)[0].i_off == 530
    t, f = trace(2.0, (500, 530, 5.0), (550, 560, 5.0))
    assert split_collisions(t, f)[0].i_off == 560


def test_window_is_cut_by_next_onset():
    t, f = trace(3.0, (500, 550, 5.0), (800, 850, 5.0))
    first, second = split_collisions(t, f)
    assert first.i_end == 800
    assert first.t_end_s == pytest.approx(0.8)
    assert first.complete
    assert second.i_end == 1300
    assert second.complete


def test_window_cut_by_end_of_log_is_incomplete():
    t, f = trace(1.2, (300, 350, 5.0), (900, 950, 5.0))
    first, second = split_collisions(t, f)
    assert first.complete
    assert first.i_end == 800
    assert not second.complete
    assert second.i_end == len(t)
    assert second.t_end_s == pytest.approx(1.4)


def test_window_ending_on_the_last_sample_is_complete():
    t, f = trace(1.001, (500, 520, 5.0))  # last sample at t = 1.000 = t_on + W
    (c,) = split_collisions(t, f)
    assert c.complete
    assert c.i_end == 1000


def test_no_release_before_the_log_ends():
    t, f = trace(2.0, (1500, 2000, 5.0))
    (c,) = split_collisions(t, f)
    assert c.i_off == len(t) - 1
    assert not c.complete


def test_nan_is_neither_high_nor_quiet():
    # NaN in the quiet gap splits it into two short quiet runs: no second onset
    t, f = trace(3.0, (500, 550, 5.0), (700, 750, 5.0))
    assert len(split_collisions(t, f)) == 2
    f[625] = math.nan
    assert len(split_collisions(t, f)) == 1
    # NaN never starts a collision
    t, f = trace(2.0)
    f[500:510] = math.nan
    assert split_collisions(t, f) == []
    # NaN interrupts a release hold: the release starts after it
    t, f = trace(2.0, (500, 530, 5.0))
    f[540] = math.nan
    assert split_collisions(t, f)[0].i_off == 541


def test_rules_use_time_not_sample_count():
    # at 2 kHz, 0.1 s quiet is 201 samples and the 20 ms hold 41
    t, f = trace(2.0, (1000, 1100, 5.0), (1115, 1130, 5.0), rate_hz=2000.0)
    (c,) = split_collisions(t, f)  # the 15-sample dip (7.5 ms) does not release
    assert c.i_off == 1130
    assert c.i_end == 2000


def test_thresholds_are_used():
    t, f = trace(2.0, (500, 550, 1.5))
    assert len(split_collisions(t, f)) == 1
    assert split_collisions(t, f, SegmentThresholds(onset_force_n=2.0)) == []
    (c,) = split_collisions(t, f, SegmentThresholds(window_s=0.2))
    assert c.i_end == 700


def test_threshold_validation():
    with pytest.raises(PipelineError, match="release_force_n"):
        SegmentThresholds(onset_force_n=1.0, release_force_n=2.0)
    with pytest.raises(PipelineError, match="window_s"):
        SegmentThresholds(window_s=0.0)
    with pytest.raises(PipelineError, match="unknown key"):
        SegmentThresholds.from_mapping({"onset": 1.0})
    assert SegmentThresholds.from_mapping({}) == SegmentThresholds()
    assert SegmentThresholds.from_mapping({"window_s": 0.3}).window_s == 0.3


def test_bad_time_axis():
    with pytest.raises(PipelineError, match="does not increase at sample 2"):
        split_collisions([0.0, 0.1, 0.1], [0.0, 0.0, 0.0])
    with pytest.raises(PipelineError, match="equal length"):
        split_collisions([0.0, 0.1], [0.0])


# ------------------------------------------------------------------ against a per-sample reference


def reference_split(t, f, th):
    """The rules of docs/metrics.md as a plain per-sample state machine."""
    tol = 1e-9
    n = len(t)
    quiet = [x < th.release_force_n for x in f]  # NaN: False
    high = [x >= th.onset_force_n for x in f]
    armed, run_start, onsets = True, None, []
    for i in range(n):
        if quiet[i]:
            run_start = i if run_start is None else run_start
            if t[i] - t[run_start] >= th.quiet_s - tol:
                armed = True
        else:
            run_start = None
        if high[i] and armed:
            onsets.append(i)
            armed = False
    out = []
    for k, i_on in enumerate(onsets):
        i_off, released = n - 1, False
        for j in range(i_on + 1, n):
            m = j
            while m < n and quiet[m] and t[m] - t[j] < th.release_hold_s - tol:
                m += 1
            if m < n and quiet[j] and all(quiet[j : m + 1]):
                i_off, released = j, True
                break
        t_end = t[i_on] + th.window_s
        if k + 1 < len(onsets):
            t_end = min(t_end, t[onsets[k + 1]])
        complete = released and t[-1] >= t_end - tol
        out.append((i_on, i_off, complete))
    return out


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(min_value=1, max_value=150),
            st.sampled_from([0.0, 0.2, 0.7, 1.0, 3.0, math.nan]),
        ),
        min_size=1,
        max_size=25,
    )
)
def test_matches_per_sample_reference(segments):
    f = np.concatenate([np.full(length, value) for length, value in segments])
    t = np.arange(len(f)) / RATE_HZ
    th = SegmentThresholds()
    got = [(c.i_on, c.i_off, c.complete) for c in split_collisions(t, f, th)]
    assert got == reference_split(t, f, th)
