"""The batch of free strikes against the scipy ODE of Model 2, strike by strike."""

from __future__ import annotations

import numpy as np
import pytest

from rigtwin.pipeline.analysis.segment import split_collisions
from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical
from rigtwin.twin.strike_batch import Strike, simulate_strikes
from rigtwin.twin.variation import StrikeVariation

RIG = RigParams(kr_nm_per_rad=8.6, cir_nms_per_rad=0.7, cie_nms_per_rad=0.48,
                cie_feedforward_nms_per_rad=0.4, contact_stiffness_n_per_m=2500.0,
                robot_coulomb_nm=0.04)
"""A rig with the gearhead's Coulomb friction: it holds the robot off 0 after a strike."""


def _peaks(t: np.ndarray, force: np.ndarray, omega: np.ndarray) -> list[tuple[float, float]]:
    return [(float(np.nanmax(force[c.contact])), float(np.nanmax(np.abs(omega[c.window]))))
            for c in split_collisions(t, force)]


@pytest.mark.parametrize("profile", [Hyperbolic(eta=1.0), Constant(c_nms_per_rad=0.4)],
                         ids=["hyperbolic", "constant"])
def test_a_series_of_strikes_matches_the_ode_strike_by_strike(profile: object) -> None:
    variation = StrikeVariation(contact_stiffness_rel_std=0.08, friction_rel_std=0.1,
                                contact_offset_std_rad=0.03, seed=4)
    n = 3
    ode = simulate_physical(RIG, profile, duration_s=RIG.trajectory.duration_for(n),  # type: ignore[arg-type]
                            variation=variation)
    want = _peaks(ode.t_s, ode.force_n, ode.omega_r_rad_s)
    draws = variation.draw(n)
    strikes = [Strike(params=RIG, profile=profile,  # type: ignore[arg-type]
                      contact_stiffness_factor=float(draws.contact_stiffness_factor[k]),
                      friction_factor=float(draws.friction_factor[k]),
                      contact_offset_rad=float(draws.contact_offset_rad[k]))
               for k in range(1, n + 1)]
    runs = simulate_strikes(strikes, follows=[False, True, True])
    got = [_peaks(runs.t_s, runs.force_n[i], runs.omega_r_rad_s[i])[0] for i in range(n)]
    assert runs.reached.all()
    assert runs.change_n < 1e-2
    for (f_ode, w_ode), (f_batch, w_batch) in zip(want, got, strict=True):
        # the ODE's first strike starts the plate at rest; the batch's, on its steady motion
        assert f_batch == pytest.approx(f_ode, rel=2e-3)
        assert w_batch == pytest.approx(w_ode, rel=2e-3)


def test_the_robot_starts_where_the_strike_before_left_it() -> None:
    strikes = [Strike(params=RIG, profile=Hyperbolic(eta=1.0))] * 2
    alone = simulate_strikes(strikes)
    chained = simulate_strikes(strikes, follows=[False, True])
    assert alone.theta_r_rad[1, 0] == 0.0
    assert abs(chained.theta_r_rad[1, 0]) > 1e-3  # held off 0 by the gearhead friction
    assert chained.theta_r_rad[1, 0] == pytest.approx(chained.theta_r_rad[0, -1], abs=1e-9)


def test_a_plate_that_never_reaches_the_robot_leaves_its_strike_empty() -> None:
    away = Strike(params=RIG, profile=Hyperbolic(), contact_offset_rad=-1.0)
    runs = simulate_strikes([away, Strike(params=RIG, profile=Hyperbolic())])
    assert runs.reached.tolist() == [False, True]
    assert np.isnan(runs.force_n[0]).all()


def test_bad_input_is_refused() -> None:
    with pytest.raises(ParameterError, match="no strikes"):
        simulate_strikes([])
    with pytest.raises(ParameterError, match="follows has 1 entries for 2"):
        simulate_strikes([Strike(params=RIG, profile=Hyperbolic())] * 2, follows=[False])
