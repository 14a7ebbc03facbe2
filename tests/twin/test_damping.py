"""Damping profiles: paper eq. 1 and the constants of Table I."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rigtwin.twin.damping import Constant, Hyperbolic, make_profile
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams


def test_hyperbolic_is_eq_1() -> None:
    h = Hyperbolic(c0_nms_per_rad=0.2, cmax_nms_per_rad=5.0, eta=1.5)
    assert h.damping(0.0) == pytest.approx(0.2)
    assert h.damping(0.3) == pytest.approx(0.2 + 4.8 * (1 - math.exp(-0.45)))
    assert h.damping(-0.3) == h.damping(0.3)
    assert h.damping(0.5, theta0_rad=0.5) == pytest.approx(0.2)  # latched θ0
    assert h.damping(1e6) == pytest.approx(5.0)


def test_eta_zero_is_constant_c0() -> None:
    h = Hyperbolic(eta=0.0)
    assert h.damping(3.0) == pytest.approx(0.2)


@given(theta=st.lists(st.floats(-20, 20), min_size=1, max_size=20),
       theta0=st.floats(-1, 1), eta=st.floats(0, 5))
def test_vectorised_matches_scalar_and_stays_in_bounds(
    theta: list[float], theta0: float, eta: float
) -> None:
    h = Hyperbolic(eta=eta)
    values = h.damping_array(np.array(theta), theta0)
    assert np.allclose(values, [h.damping(x, theta0) for x in theta])
    assert np.all(values >= 0.2 - 1e-12)
    assert np.all(values <= 5.0 + 1e-12)


def test_constant() -> None:
    c = Constant(c_nms_per_rad=1.6)
    assert c.damping(0.7) == 1.6
    assert np.all(c.damping_array(np.zeros(3)) == 1.6)
    assert not c.latches


def test_make_profile() -> None:
    p = RigParams()
    assert isinstance(make_profile("hyperbolic", eta=1.0, params=p), Hyperbolic)
    assert make_profile("peak_constant", eta=1.0, params=p, damping_nms_per_rad=1.6) == Constant(
        c_nms_per_rad=1.6
    )
    with pytest.raises(ParameterError, match="needs damping_nms_per_rad"):
        make_profile("medium_constant", eta=1.0, params=p)
    with pytest.raises(ParameterError, match="unknown profile 'linear'"):
        make_profile("linear", eta=1.0, params=p)
    with pytest.raises(ParameterError, match="eta"):
        Hyperbolic(eta=-1.0)
