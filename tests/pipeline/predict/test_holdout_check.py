"""The check of the predictions on held-out hardware conditions, end to end on an emulated
campaign whose variation is unlike the twin's defaults (the by-hand run over several seeds and
full campaigns is in docs/rig.md, "Predictions and their check")."""

from __future__ import annotations

from pathlib import Path

import pytest

import rigtwin
from rigtwin.twin.variation import StrikeVariation
from tests.pipeline.emulated_logs import emulate_dataset

TRUTH = StrikeVariation(contact_stiffness_rel_std=0.08, friction_rel_std=0.05,
                        contact_offset_std_rad=0.03, seed=21)


@pytest.mark.slow
def test_a_held_out_eta_is_predicted_within_useful_intervals(tmp_path: Path) -> None:
    emulate_dataset(tmp_path / "ds", conditions=(("hyperbolic", 0.0, None),
                                                 ("hyperbolic", 0.75, None),
                                                 ("hyperbolic", 1.5, None)),
                    n_collisions=20, model="physical", variation=TRUTH, seed=5)
    fit = rigtwin.identify(tmp_path / "ds", structure="viscous", workers=2,
                           holdout_conditions="eta=0.75")
    assert fit.problem.n_train + fit.problem.n_holdout == 40  # the other two logs only
    check = fit.predictive["prediction_check"]
    (cond,) = check["conditions"]
    assert (cond["profile"], cond["eta"]) == ("hyperbolic", 0.75)
    assert cond["n_strikes"] >= 18
    force, cvr = cond["statistics"]["peak_force_mean_n"], cond["statistics"]["cvr"]
    for stat in (force, cvr):
        lo, hi = stat["pi95"]
        assert lo <= stat["measured"] <= hi
        assert stat["inside"]
    lo, hi = force["pi95"]
    assert (hi - lo) / 2 <= 0.15 * force["predicted"]
    lo, hi = cvr["pi95"]
    assert max(hi - cvr["predicted"], cvr["predicted"] - lo) <= 0.6 * cvr["predicted"]
    terms = fit.predictive["variation"]
    for name in ("contact_stiffness_rel_std", "friction_rel_std", "contact_offset_std_rad"):
        lo, hi = terms[name]["ci95"]
        assert lo <= getattr(TRUTH, name) <= hi, (name, lo, hi)
