"""The check of the predictions on held-out hardware conditions, end to end on an emulated
campaign whose variation is unlike the twin's defaults (the study over several seeds and full
campaigns is ``docs/prediction_coverage.py``, its figures in docs/rig.md, "Predictions and their
check")."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from scipy import stats

import rigtwin
from rigtwin.pipeline.fit.discrepancy import combined_interval, discrepancy_term
from rigtwin.pipeline.fit.prediction import DEFAULT_DRAWS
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
    df = DEFAULT_DRAWS - 1
    t_own = float(stats.t.ppf(0.975, df))
    for cond in check["conditions"]:
        assert cond["n_strikes"] >= 18
        assert cond["draws"] == DEFAULT_DRAWS
        force, cvr = cond["statistics"]["peak_force_mean_n"], cond["statistics"]["cvr"]
        for name, stat in (("peak_force_mean_n", force), ("cvr", cvr)):
            lo, hi = stat["pi95"]
            assert lo <= stat["measured"] <= hi, (cond["profile"], name, stat)
            assert stat["inside"]
            # the interval is the twin's own one (its drawn twins) with the training conditions'
            # discrepancy added, as documented: rebuilt from the two, it is the same
            own_lo, own_hi = stat["twin_pi95"]
            log = name == "cvr"
            centre = math.log(stat["twin_predicted"]) if log else stat["twin_predicted"]
            half = (math.log(own_hi / own_lo) if log else own_hi - own_lo) / 2
            rebuilt = combined_interval(centre, (half / t_own) ** 2, df,
                                        discrepancy["statistics"][name], log=log)
            assert rebuilt == pytest.approx((stat["predicted"], lo, hi), rel=1e-6)
            assert math.log(hi / lo) >= math.log(own_hi / own_lo) * (1 - 1e-9)
        lo, hi = force["pi95"]
        assert (hi - lo) / 2 <= 0.15 * force["predicted"]
        # Cvr's discrepancy comes from four noisy training misfits (their t factor, 3.2, is
        # the price of so few): the twin's own interval is the one held to ±60 % here
        lo, hi = cvr["twin_pi95"]
        assert max(hi - cvr["twin_predicted"], cvr["twin_predicted"] - lo) <= (
            0.6 * cvr["twin_predicted"])
    terms = fit.predictive["variation"]
    for name in ("contact_stiffness_rel_std", "friction_rel_std", "contact_offset_std_rad"):
        lo, hi = terms[name]["ci95"]
        assert lo <= getattr(TRUTH, name) <= hi, (name, lo, hi)
