"""The strike-to-strike variation separated from the per-strike estimates' own error."""

from __future__ import annotations

import numpy as np
import pytest

from rigtwin.pipeline.fit.variation import deconvolved_std, strike_variation


def _sample(sigma: float, se: np.ndarray, seed: int, n_logs: int = 6) -> tuple[list, list, list]:
    rng = np.random.default_rng(seed)
    n = len(se)
    groups = [i % n_logs for i in range(n)]
    means = rng.normal(0.0, 1.0, n_logs)
    x = means[groups] + rng.normal(0.0, sigma, n) + rng.normal(0.0, 1.0, n) * se
    return x.tolist(), se.tolist(), groups


def test_the_estimation_error_is_taken_out_of_the_spread() -> None:
    se = np.full(300, 0.04)
    found = deconvolved_std(*_sample(0.03, se, seed=1))
    assert found["raw_std"] == pytest.approx(0.05, rel=0.15)  # √(0.03² + 0.04²)
    assert found["value"] == pytest.approx(0.03, rel=0.25)
    lo, hi = found["ci95"]
    assert lo < 0.03 < hi
    assert found["n"] == 300


def test_the_interval_covers_the_truth_at_about_the_nominal_rate() -> None:
    rng = np.random.default_rng(7)
    inside = 0
    for seed in range(60):
        se = rng.uniform(0.005, 0.03, 80)
        lo, hi = deconvolved_std(*_sample(0.02, se, seed=100 + seed))["ci95"]
        inside += lo <= 0.02 <= hi
    assert inside >= 51  # 95 % of 60 is 57; binomial 1st percentile about 52


def test_no_variation_beyond_the_error_gives_an_interval_from_zero() -> None:
    se = np.full(120, 0.05)
    found = deconvolved_std(*_sample(0.0, se, seed=3))
    assert found["ci95"][0] == 0.0
    assert found["value"] < 0.03


def test_too_few_strikes_give_no_estimate() -> None:
    found = deconvolved_std([1.0, 1.1], [0.01, 0.01], ["a", "b"])
    assert found["ci95"] is None
    assert np.isnan(found["value"])


def test_identified_terms_make_the_twins_variation() -> None:
    terms = {"contact_stiffness_rel_std": {"value": 0.07}, "friction_rel_std": {"value": None},
             "contact_offset_std_rad": {"value": 0.025}}
    v = strike_variation(terms, seed=5)
    assert (v.contact_stiffness_rel_std, v.friction_rel_std, v.contact_offset_std_rad,
            v.seed) == (0.07, 0.0, 0.025, 5)
