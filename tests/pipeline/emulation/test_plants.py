"""The emulator of plants outside the twin: Model 2 when every law is off, and each law doing
what its equation says."""

from __future__ import annotations

import numpy as np
import pytest

from rigtwin.pipeline.analysis.segment import split_collisions
from rigtwin.pipeline.emulation.plants import (
    ContactLaw,
    FrictionLaw,
    Gearhead,
    UnseenPlant,
    simulate_unseen,
)
from rigtwin.twin.damping import Constant, make_profile
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import PhysicalModel
from rigtwin.twin.signals import Signals
from rigtwin.twin.variation import StrikeVariation

PARAMS = RigParams(kr_nm_per_rad=9.2, cir_nms_per_rad=0.92, cie_nms_per_rad=0.5,
                   cie_feedforward_nms_per_rad=0.4)
DURATION_S = PARAMS.trajectory.duration_for(2)


def _peaks(sig: Signals) -> list[float]:
    return [float(sig.force_n[c.i_on:c.i_end].max())
            for c in split_collisions(sig.t_s, sig.force_n) if c.complete]


def _run(plant: UnseenPlant, *, eta: float = 1.0) -> Signals:
    profile = make_profile("hyperbolic", eta=eta, params=plant.params)
    return simulate_unseen(plant, profile, duration_s=DURATION_S,
                           variation=StrikeVariation(seed=3))


@pytest.fixture(scope="module")
def model2() -> Signals:
    return _run(UnseenPlant(params=PARAMS))


@pytest.mark.parametrize("loop", [False, True])
def test_with_every_law_off_it_is_model_2(model2: Signals, loop: bool) -> None:
    """Against the scipy ODE of the same plant and strikes: peak forces within 0.5 % (the
    semi-implicit step of 0.1 ms is first order), θr within 0.5 % of its swing."""
    params = PARAMS.with_overrides(controller_period_s=1e-3, controller_delay_periods=1,
                                   velocity_average_samples=2) if loop else PARAMS
    ours = _run(UnseenPlant(params=params)) if loop else model2
    profile = make_profile("hyperbolic", eta=1.0, params=params)
    ode = PhysicalModel(rtol=1e-8, atol=1e-10)(params, profile, duration_s=DURATION_S,
                                               variation=StrikeVariation(seed=3))
    assert len(_peaks(ours)) == len(_peaks(ode)) == 2
    assert _peaks(ours) == pytest.approx(_peaks(ode), rel=5e-3)
    swing = float(np.ptp(ode.theta_r_rad))
    assert np.max(np.abs(ours.theta_r_rad - ode.theta_r_rad)) < 5e-3 * swing


def test_the_friction_laws_follow_their_equations() -> None:
    """tanh: ``Fc·tanh(ω/w)`` at once; Dahl: a spring of stiffness ``σ0`` for a small motion
    from rest (pre-sliding), then ``Fc`` once sliding; both odd in ω."""
    tanh = FrictionLaw(kind="tanh", coulomb_nm=0.05, width_rad_s=0.02)
    assert tanh.step(0.01, 0.0, 1e-4)[0] == pytest.approx(0.05 * np.tanh(0.5))
    assert tanh.step(-0.01, 0.0, 1e-4)[0] == pytest.approx(-0.05 * np.tanh(0.5))
    dahl = FrictionLaw(kind="dahl", coulomb_nm=0.05, bristle_stiffness_nm_per_rad=500.0)
    z, h = 0.0, 1e-4
    for _ in range(10):  # 1e-6 rad at 1e-3 rad/s: far inside Fc/σ0 = 1e-4 rad
        tau, z = dahl.step(1e-3, z, h)
    assert tau == pytest.approx(500.0 * 1e-6, rel=0.02)
    for _ in range(2000):
        tau, z = dahl.step(-0.5, z, h)
    assert tau == pytest.approx(-0.05, rel=1e-3)


def test_a_low_pass_load_cell_lowers_and_delays_the_peak(model2: Signals) -> None:
    lagged = _run(UnseenPlant(params=PARAMS, load_cell_time_constant_s=3e-3))
    assert max(_peaks(lagged)) < max(_peaks(model2))
    i0, i1 = int(np.argmax(model2.force_n)), int(np.argmax(lagged.force_n))
    assert i1 > i0
    np.testing.assert_array_equal(lagged.theta_r_rad, model2.theta_r_rad)


def test_hunt_crossley_matches_the_linear_law_at_its_reference_depth() -> None:
    hc = ContactLaw(kind="hunt_crossley", exponent=1.5, reference_depth_m=4e-3)
    lin = ContactLaw()
    assert hc.force(2000.0, 10.0, 4e-3, 0.05) == pytest.approx(lin.force(2000.0, 10.0, 4e-3,
                                                                          0.05))
    assert hc.force(2000.0, 10.0, 1e-3, 0.0) == pytest.approx(2000.0 * 4e-3 * (0.25 ** 1.5))
    assert hc.force(2000.0, 10.0, -1e-3, 1.0) == 0.0
    assert hc.force(2000.0, 10.0, 1e-3, -10.0) == 0.0  # it does not pull


def test_backlash_transmits_no_torque_across_its_gap() -> None:
    g = Gearhead(stiffness_nm_per_rad=100.0, damping_nms_per_rad=0.1, backlash_rad=2e-3)
    assert g.torque(1.9e-3, 5.0) == 0.0
    assert g.torque(3e-3, 0.0) == pytest.approx(0.1)
    assert g.torque(-3e-3, 0.0) == pytest.approx(-0.1)


def test_a_compliant_gearhead_reads_the_motor_not_the_carriage(model2: Signals) -> None:
    """The encoder on the motor side: during a strike the motor leads the carriage the contact
    pushes, so the recorded θr differs from Model 2's; far from the strikes they agree."""
    soft = _run(UnseenPlant(params=PARAMS, gearhead=Gearhead(stiffness_nm_per_rad=60.0)))
    assert float(np.max(np.abs(soft.theta_r_rad - model2.theta_r_rad))) > 1e-3
    assert len(_peaks(soft)) == 2


def test_the_lugre_bristle_is_stable_at_the_step_whatever_its_stiffness() -> None:
    law = FrictionLaw(kind="lugre", coulomb_nm=0.2, static_nm=0.3, stribeck_velocity_rad_s=0.1,
                      bristle_stiffness_nm_per_rad=1e6, bristle_damping_nms_per_rad=0.0)
    z = 0.0
    for _ in range(1000):
        tau, z = law.step(1.0, z, 1e-4)
    assert tau == pytest.approx(law.level(1.0), rel=1e-6)  # steady sliding: g(ω)
    assert law.level(0.0) == pytest.approx(0.3)
    assert law.level(10.0) == pytest.approx(0.2)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"kind": "tanh", "coulomb_nm": 0.0}, "coulomb_nm = 0.0 must be > 0"),
    ({"kind": "stick", "coulomb_nm": 0.1}, "friction kind 'stick'"),
    ({"kind": "lugre", "coulomb_nm": 0.2, "static_nm": 0.1}, "static_nm = 0.1 must be >="),
])
def test_bad_friction_laws_are_refused_by_name(kwargs: dict, message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        FrictionLaw(**kwargs)


def test_a_loop_period_off_the_step_is_refused() -> None:
    plant = UnseenPlant(params=PARAMS.with_overrides(controller_period_s=1.05e-3))
    with pytest.raises(ParameterError, match=r"controller_period_s = 0\.00105 must be a whole"):
        simulate_unseen(plant, Constant(c_nms_per_rad=0.2), duration_s=0.01)
