"""The cluster-robust covariance and the small-sample quantile of the fit's 95 % intervals."""

from __future__ import annotations

import numpy as np
import pytest

from rigtwin.pipeline.fit.intervals import Z95, cluster_covariance, cluster_quantile


def test_the_sandwich_is_the_hand_computed_one() -> None:
    """One parameter, two clusters: ``A = JᵀJ = 4``, the scores 2 and −1, so
    ``A⁻¹·(2² + 1²)·A⁻¹·G/(G − 1) = 5/16·2``."""
    J = np.ones((4, 1))
    r = np.array([1.0, 1.0, -1.0, 0.0])
    cov, g = cluster_covariance(J, r, np.array([0.0, 0.0, 1.0, 1.0]))
    assert g == 2
    assert cov[0, 0] == pytest.approx(5.0 / 16.0 * 2.0, rel=1e-12)


def test_the_quantile_is_students_t_with_one_degree_fewer_than_the_clusters() -> None:
    assert cluster_quantile(12) == pytest.approx(2.2010, abs=1e-4)
    assert cluster_quantile(31) == pytest.approx(2.0423, abs=1e-4)
    assert cluster_quantile(10**7) == pytest.approx(Z95, abs=1e-5)


def test_with_few_clusters_t_covers_more_nearly_95_percent_than_the_normal_quantile() -> None:
    """A line fitted to eight clusters whose errors share a cluster effect: the CR1 standard
    error is estimated from eight scores, so ±1.96 of it covers the slope too rarely (87 % of
    400 seeded campaigns); Student's t(7) covers it more often (89 %: the rest of the shortfall
    is the sandwich's own bias with this few clusters)."""
    rng = np.random.default_rng(3)
    clusters, per, trials = 8, 30, 400
    groups = np.repeat(np.arange(clusters), per).astype(float)
    hits_t = hits_z = 0
    for _ in range(trials):
        x = rng.normal(size=(clusters, per)) + rng.normal(size=(clusters, 1))
        e = rng.normal(size=(clusters, per)) + 2.0 * rng.normal(size=(clusters, 1)) * (1 + x)
        y = 1.0 + 0.5 * x + e
        J = np.column_stack([np.ones(clusters * per), x.ravel()])
        beta = np.linalg.lstsq(J, y.ravel(), rcond=None)[0]
        cov, g = cluster_covariance(J, y.ravel() - J @ beta, groups)
        se = float(np.sqrt(cov[1, 1]))
        hits_t += bool(abs(beta[1] - 0.5) <= cluster_quantile(g) * se)
        hits_z += bool(abs(beta[1] - 0.5) <= Z95 * se)
    assert hits_z / trials < 0.88
    assert hits_t / trials >= 0.88
    assert hits_t > hits_z
