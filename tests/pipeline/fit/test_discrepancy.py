"""The twin's structural misfit on its training conditions, and the prediction intervals it
widens: constructed numbers with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from rigtwin.pipeline.fit.discrepancy import combined_interval, discrepancy_term, misfit


def test_the_misfit_is_relative_for_means_and_a_log_ratio_for_spreads() -> None:
    assert misfit("peak_force_mean_n", 25.0, 26.5) == pytest.approx(0.06)
    assert misfit("rms_power_mean_w", 0.2, 0.19) == pytest.approx(-0.05)
    assert misfit("cvr", 0.4, 0.5) == pytest.approx(math.log(1.25))
    assert math.isnan(misfit("cvr", 0.4, 0.0))
    assert math.isnan(misfit("peak_force_mean_n", 0.0, 1.0))
    assert math.isnan(misfit("peak_force_mean_n", math.nan, 1.0))


def test_a_common_bias_and_the_scatter_beyond_the_twins_own_are_told_apart() -> None:
    # six conditions, the twin 6 % low on all, ±3 % between them, its own error 2 %
    d = [0.03, 0.09, 0.06, 0.02, 0.10, 0.06]
    v = [0.02 ** 2] * 6
    term = discrepancy_term(d, v)
    spread = float(np.var(d, ddof=1))
    assert term["bias"] == pytest.approx(0.06)
    assert term["bias_se"] == pytest.approx(math.sqrt(spread / 6))
    assert term["rel_std"] == pytest.approx(math.sqrt(spread - 0.02 ** 2))
    assert term["df"] == 5
    assert term["n_conditions"] == 6
    assert term["rms_misfit"] == pytest.approx(math.sqrt(np.mean(np.square(d))))
    assert term["rms_twin_std"] == pytest.approx(0.02)


def test_misfits_the_twins_own_uncertainty_explains_leave_no_scatter() -> None:
    term = discrepancy_term([0.01, -0.01, 0.012, -0.008], [0.05 ** 2] * 4)
    assert term["rel_std"] == 0.0
    assert term["bias"] == pytest.approx(0.001)
    # nothing measured, or nothing usable: no term at all
    for empty in (discrepancy_term([], []), discrepancy_term([math.nan], [0.01])):
        assert (empty["bias"], empty["rel_std"], empty["bias_se"], empty["df"]) == (0, 0, 0, 0)


def test_one_condition_gives_no_bias_only_a_scatter_with_one_degree_of_freedom() -> None:
    term = discrepancy_term([0.05], [0.03 ** 2])
    assert term["bias"] == 0.0
    assert term["rel_std"] == pytest.approx(0.04)
    assert term["df"] == 1


def test_without_a_term_the_interval_is_the_twins_own() -> None:
    t19 = float(stats.t.ppf(0.975, 19))
    centre, lo, hi = combined_interval(25.0, 0.5 ** 2, 19, None, log=False)
    assert (centre, lo, hi) == pytest.approx((25.0, 25.0 - t19 * 0.5, 25.0 + t19 * 0.5))
    centre, lo, hi = combined_interval(math.log(0.4), 0.15 ** 2, 19, {}, log=True)
    assert centre == pytest.approx(0.4)
    assert (lo, hi) == pytest.approx((0.4 * math.exp(-t19 * 0.15), 0.4 * math.exp(t19 * 0.15)))


def test_a_mean_is_corrected_by_the_bias_and_widened_by_the_scatter_and_its_error() -> None:
    term = {"bias": 0.06, "bias_se": 0.012, "rel_std": 0.025, "df": 5}
    centre, lo, hi = combined_interval(25.0, 0.5 ** 2, 19, term, log=False)
    assert centre == pytest.approx(26.5)
    twin = (0.5 * 1.06) ** 2
    added = (0.025 ** 2 + 0.012 ** 2) * 26.5 ** 2
    df = (twin + added) ** 2 / (twin ** 2 / 19 + added ** 2 / 5)
    half = float(stats.t.ppf(0.975, df)) * math.sqrt(twin + added)
    assert (lo, hi) == pytest.approx((26.5 - half, 26.5 + half))
    assert 5 < df < 19 + 5  # between the two parts' own degrees of freedom and their sum
    own = combined_interval(25.0, 0.5 ** 2, 19, None, log=False)
    assert hi - lo > own[2] - own[1]


def test_a_spread_is_corrected_and_widened_on_the_log_scale() -> None:
    term = {"bias": math.log(1.1), "bias_se": 0.05, "rel_std": 0.1, "df": 8}
    centre, lo, hi = combined_interval(math.log(0.4), 0.15 ** 2, 19, term, log=True)
    assert centre == pytest.approx(0.44)
    assert math.log(hi / centre) == pytest.approx(math.log(centre / lo))  # symmetric in the log
    total = 0.15 ** 2 + 0.1 ** 2 + 0.05 ** 2
    df = total ** 2 / (0.15 ** 4 / 19 + (0.1 ** 2 + 0.05 ** 2) ** 2 / 8)
    assert math.log(hi / centre) == pytest.approx(float(stats.t.ppf(0.975, df))
                                                  * math.sqrt(total))


def test_the_interval_covers_a_biased_twin_at_about_the_nominal_rate() -> None:
    # a twin whose structure puts each condition off by a common 5 % and ±3 % of its own,
    # its own predictive error 2 %: the training conditions' misfit predicts a new one's
    rng = np.random.default_rng(3)
    inside_with, inside_without, trials = 0, 0, 400
    for _ in range(trials):
        k = 6
        delta = 0.05 + rng.normal(0.0, 0.03, k + 1)
        own = 0.02
        d = delta + rng.normal(0.0, own, k + 1)
        term = discrepancy_term(d[:k].tolist(), [own ** 2] * k)
        measured = 20.0 * (1.0 + d[k])
        _, lo, hi = combined_interval(20.0, (own * 20.0) ** 2, 19, term, log=False)
        inside_with += lo <= measured <= hi
        _, lo, hi = combined_interval(20.0, (own * 20.0) ** 2, 19, None, log=False)
        inside_without += lo <= measured <= hi
    assert inside_with / trials == pytest.approx(0.95, abs=0.035)
    assert inside_without / trials < 0.5


def test_a_term_never_narrows_the_twins_own_interval() -> None:
    # four draws (t(0.975, 3) = 3.18) and a small, well-determined term: the sum's degrees of
    # freedom would give a smaller t than the twin's own, and the interval would shrink
    term = {"bias": 0.0, "bias_se": 0.0, "rel_std": 0.02, "df": 200}
    _, lo, hi = combined_interval(math.log(0.4), 0.3 ** 2, 3, term, log=True)
    _, own_lo, own_hi = combined_interval(math.log(0.4), 0.3 ** 2, 3, None, log=True)
    assert (lo, hi) == pytest.approx((own_lo, own_hi))
    df = (0.3 ** 2 + 0.02 ** 2) ** 2 / (0.3 ** 4 / 3 + 0.02 ** 4 / 200)
    assert float(stats.t.ppf(0.975, df)) * math.hypot(0.3, 0.02) < math.log(own_hi / 0.4)
