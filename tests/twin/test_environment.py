"""Model 2's environment equation solved exactly, against the twin that steps it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rigtwin import twin
from rigtwin.twin.actuator import MotorFriction
from rigtwin.twin.damping import make_profile
from rigtwin.twin.environment import PlateInput, environment_response, plate_friction
from rigtwin.twin.params import RigParams

PLANT = RigParams(kr_nm_per_rad=9.2, cir_nms_per_rad=0.92, cie_nms_per_rad=0.5,
                  cie_feedforward_nms_per_rad=RigParams().cie_nms_per_rad)
"""A plant whose environment drag differs from its controller's feed-forward."""


def test_environment_model_matches_the_twin() -> None:
    """The one evaluation not done in PyBullet: the plate's linear model, driven by the
    force, against a twin run of the same trial."""
    prof = make_profile("hyperbolic", eta=1.0, params=PLANT)
    sig = twin.get_simulator("twin")(PLANT, prof, duration_s=2.5)
    theta = environment_response(sig.t_s, sig.force_n, PLANT,
                                 cie_nms_per_rad=PLANT.cie_nms_per_rad,
                                 initial=(sig.theta_e_rad[0], sig.omega_e_rad_s[0]))
    assert np.max(np.abs(theta - sig.theta_e_rad)) < 1e-3


def test_one_input_answers_for_every_damping_as_a_fresh_solve() -> None:
    """The identification keeps the plate's input for one force and varies ``cie``: each
    response is, bit for bit, the one solved from scratch."""
    prof = make_profile("medium_constant", eta=0.0, damping_nms_per_rad=0.6, params=PLANT)
    sig = twin.get_simulator("twin")(PLANT, prof, duration_s=1.5)
    start = (float(sig.theta_e_rad[0]), float(sig.omega_e_rad_s[0]))
    kept = PlateInput(sig.t_s, sig.force_n, PLANT)
    for cie in (0.5, 0.31, 0.5, 0.77):
        fresh = environment_response(sig.t_s, sig.force_n, PLANT, cie_nms_per_rad=cie,
                                     initial=start)
        assert np.array_equal(kept.response(cie, start), fresh)
    assert not np.array_equal(kept.response(0.31, start), kept.response(0.77, start))


def test_the_plate_drives_friction_enters_as_an_input_torque() -> None:
    """``plate_friction`` on a recorded velocity: ``sgn(ω)·L`` for the stick-slip law,
    ``tanh(ω/w)·L`` for the smooth one (each period's mean of its two samples); the response
    with it is the response without it less the response to it alone (the model is linear)."""
    omega = np.array([-2.0, -2.0, 0.05, 0.05, 3.0])
    hard = plate_friction(omega, MotorFriction(coulomb_nm=0.2, static_nm=0.2))
    assert np.allclose(hard, [-0.2, 0.0, 0.2, 0.2, 0.2])
    smooth = plate_friction(omega, MotorFriction(coulomb_nm=0.2, static_nm=0.2,
                                                 width_rad_s=0.05))
    assert smooth[2] == pytest.approx(0.2 * math.tanh(1.0), rel=1e-12)
    params = RigParams()
    t = np.arange(0.0, 0.5, 1e-3)
    force = np.where((t > 0.2) & (t < 0.25), 15.0, 0.0)
    plate = PlateInput(t, force, params)
    torque = 0.3 * np.sign(np.cos(2 * math.pi * t))
    start = (params.trajectory.theta(0.0), params.trajectory.omega(0.0))
    with_it = plate.response(0.5, start, torque)
    assert np.allclose(with_it, plate.response(0.5, start) - plate.forced(0.5, torque),
                       rtol=0.0, atol=1e-12 * np.max(np.abs(with_it)))
    assert np.max(np.abs(plate.forced(0.5, torque))) > 1e-4  # the friction does move the plate
