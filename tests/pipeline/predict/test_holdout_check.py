"""The check of the predictions on held-out hardware conditions, end to end on an emulated
campaign whose variation is unlike the twin's defaults (the study over several seeds and full
campaigns is ``docs/prediction_coverage.py``, its figures in docs/rig.md, "Predictions and their
check")."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import rigtwin
from rigtwin.pipeline.fit.discrepancy import discrepancy_term
from rigtwin.twin.variation import StrikeVariation
from tests.pipeline.emulated_logs import emulate_dataset

TRUTH = StrikeVariation(contact_stiffness_rel_std=0.08, friction_rel_std=0.05,
                        contact_offset_std_rad=0.03, seed=21)

CONDITIONS = (("hyperbolic", 0.0, None), ("hyperbolic", 0.75, None), ("hyperbolic", 1.5, None),
              ("peak_constant", 0.0, 0.2), ("peak_constant", 0.75, 0.36),
              ("peak_constant", 1.5, 0.52))


@pytest.mark.slow
def test_a_held_out_eta_is_predicted_within_useful_intervals(tmp_path: Path) -> None:
    emulate_dataset(tmp_path / "ds", conditions=CONDITIONS, n_collisions=20, model="physical",
                    variation=TRUTH, seed=5)
    fit = rigtwin.identify(tmp_path / "ds", structure="viscous", workers=2,
                           holdout_conditions="eta=0.75")
    assert fit.problem.n_train + fit.problem.n_holdout == 80  # the other four logs only
    # the twin's misfit on the four conditions it was fitted to, and the terms made of it
    discrepancy = fit.predictive["discrepancy"]
    trained = {(c["profile"], c["eta"]) for c in discrepancy["conditions"]}
    assert trained == {(p, e) for p, e, _ in CONDITIONS if e != 0.75}
    for stat, term in discrepancy["statistics"].items():
        again = discrepancy_term(
            [c["statistics"][stat]["misfit"] for c in discrepancy["conditions"]],
            [c["statistics"][stat]["twin_rel_std"] ** 2 for c in discrepancy["conditions"]])
        assert term["df"] == 3
        assert term["bias"] == pytest.approx(again["bias"], rel=1e-9, abs=1e-12)
        assert term["rel_std"] == pytest.approx(again["rel_std"], rel=1e-9, abs=1e-12)
    check = fit.predictive["prediction_check"]
    assert [(c["profile"], c["eta"]) for c in check["conditions"]] == [
        ("hyperbolic", 0.75), ("peak_constant", 0.75)]
    for cond in check["conditions"]:
        assert cond["n_strikes"] >= 18
        force, cvr = cond["statistics"]["peak_force_mean_n"], cond["statistics"]["cvr"]
        for stat in (force, cvr):
            lo, hi = stat["pi95"]
            assert lo <= stat["measured"] <= hi, (cond["profile"], stat)
            assert stat["inside"]
            # the interval holds the twin's own one's width and more
            twin_lo, twin_hi = stat["twin_pi95"]
            assert math.log(hi / lo) >= math.log(twin_hi / twin_lo) * (1 - 1e-9)
        lo, hi = force["pi95"]
        assert (hi - lo) / 2 <= 0.15 * force["predicted"]
        lo, hi = cvr["pi95"]
        assert max(hi - cvr["predicted"], cvr["predicted"] - lo) <= 0.6 * cvr["predicted"]
    terms = fit.predictive["variation"]
    for name in ("contact_stiffness_rel_std", "friction_rel_std", "contact_offset_std_rad"):
        lo, hi = terms[name]["ci95"]
        assert lo <= getattr(TRUTH, name) <= hi, (name, lo, hi)
