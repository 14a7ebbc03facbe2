"""Model 2's environment equation solved exactly, against the twin that steps it."""

from __future__ import annotations

import numpy as np

from rigtwin import twin
from rigtwin.twin.damping import make_profile
from rigtwin.twin.environment import PlateInput, environment_response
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
