"""Model 2's environment equation solved exactly, against the twin that steps it."""

from __future__ import annotations

import numpy as np

from rigtwin import twin
from rigtwin.twin.damping import make_profile
from rigtwin.twin.environment import environment_response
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
