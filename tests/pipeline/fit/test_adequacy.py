"""The adequacy verdict: whether the fitted twin explains the logs, and intervals that hold when
it does not.

The end-to-end tests fit campaigns of plants outside every structure ``rigtwin identify`` has
(``tests/pipeline/fit/unseen_plants.py``, emulated by ``pipeline/emulation/plants.py``), with
``identify``'s defaults, and Model 2 itself. Each asserts: recovered (``kr`` within 5 %, ``cir``
and ``cie`` within 10 %) with intervals that cover the plant, or ``adequate: false`` with
intervals that cover it; Model 2 must be adequate and recovered.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from rigtwin.pipeline.cli import main
from rigtwin.pipeline.emulation.plants import ContactLaw, FrictionLaw, Gearhead, UnseenPlant
from rigtwin.pipeline.fit.adequacy import subset_disagreement, verdict, widen
from rigtwin.pipeline.fit.identify import identify
from tests.pipeline.emulated_logs import PLANT
from tests.pipeline.fit.unseen_plants import unseen_dataset, verdict_holds

LOOP = {"controller_period_s": 1e-3, "controller_delay_periods": 2,
        "velocity_average_samples": 4}

PLANTS: dict[str, tuple[UnseenPlant, int]] = {
    "model 2": (UnseenPlant(params=PLANT), 11),
    "smooth gearhead friction and the EPOS loop": (UnseenPlant(
        params=PLANT.with_overrides(**LOOP),
        robot_friction=FrictionLaw(kind="tanh", coulomb_nm=0.05, width_rad_s=0.03)), 11),
    "smooth and LuGre friction on both joints, a compliant drive, a slow load cell": (
        UnseenPlant(params=PLANT,
                    robot_friction=FrictionLaw(kind="tanh", coulomb_nm=0.06, width_rad_s=0.02),
                    environment_friction=FrictionLaw(
                        kind="lugre", coulomb_nm=0.2, static_nm=0.3,
                        stribeck_velocity_rad_s=0.1, bristle_stiffness_nm_per_rad=200.0,
                        bristle_damping_nms_per_rad=0.05),
                    gearhead=Gearhead(stiffness_nm_per_rad=150.0),
                    load_cell_time_constant_s=2e-3), 11),
    "a compliant drive with backlash, encoder on the motor": (UnseenPlant(
        params=PLANT, gearhead=Gearhead(stiffness_nm_per_rad=100.0, backlash_rad=2e-3)), 11),
    "a Hunt-Crossley contact and Dahl gearhead friction": (UnseenPlant(
        params=PLANT, contact=ContactLaw(kind="hunt_crossley", exponent=1.5,
                                         reference_depth_m=4e-3),
        robot_friction=FrictionLaw(kind="dahl", coulomb_nm=0.05,
                                   bristle_stiffness_nm_per_rad=300.0)), 11),
}
"""The plants, each with the seed of its noise and strike-to-strike variation: three logs of
four strikes (two hyperbolic at η 0 and 1, one constant at η 0.5)."""


@pytest.fixture(scope="session", params=list(PLANTS))
def fitted(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
           ) -> tuple[str, UnseenPlant, dict[str, Any]]:
    name = request.param
    plant, seed = PLANTS[name]
    root = tmp_path_factory.mktemp("unseen")
    unseen_dataset(root / "dataset", plant, n_collisions=4, seed=seed)
    identify(root / "dataset", root / "out", workers=1, page=False)
    return name, plant, json.loads((root / "out" / "identification.json").read_text())


@pytest.mark.slow
def test_every_plant_is_recovered_or_reported_inadequate_with_covering_intervals(
        fitted: tuple[str, UnseenPlant, dict[str, Any]]) -> None:
    name, plant, doc = fitted
    problems = verdict_holds(doc, plant)
    assert not problems, (name, plant.laws, doc["adequacy"]["reasons"], problems)


@pytest.mark.slow
def test_the_verdict_has_its_keys_and_its_evidence(
        fitted: tuple[str, UnseenPlant, dict[str, Any]]) -> None:
    name, _plant, doc = fitted
    a = doc["adequacy"]
    assert isinstance(a["adequate"], bool)
    assert isinstance(a["reasons"], list)
    assert all(isinstance(r, str) for r in a["reasons"])
    assert a["adequate"] == (not a["reasons"])
    assert set(a["residuals"]["phases"]) >= {"approach/theta_r", "contact/force"}
    assert a["subsets"]  # both splits have two sides in these campaigns
    assert a["held_out"]["score"]["n_collisions"] == doc["validation"]["n_collisions"]
    if name == "model 2":
        assert a["adequate"], a["reasons"]
        assert a["affected"] == []
        assert "ci95_adequate" not in doc["parameters"]["kr_nm_per_rad"]
    elif not a["adequate"]:
        assert a["affected"] == ["kr", "cir", "cie"]
        kr = doc["parameters"]["kr_nm_per_rad"]
        lo, hi = kr["ci95"]
        assert lo <= kr["ci95_adequate"][0] <= kr["ci95_adequate"][1] <= hi


@pytest.mark.slow
def test_the_cli_says_the_twin_does_not_explain_the_logs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Smooth gearhead friction with the EPOS loop, the whole command with its page: stderr and
    the fit page say it in plain words; the exit status stays 0."""
    plant, _seed = PLANTS["smooth gearhead friction and the EPOS loop"]
    unseen_dataset(tmp_path / "dataset", plant, n_collisions=4, seed=29)
    code = main(["identify", str(tmp_path / "dataset"), "--out", str(tmp_path / "out"),
                 "--quiet", "--workers", "1"])
    assert code == 0
    doc = json.loads((tmp_path / "out" / "identification.json").read_text())
    err = capsys.readouterr().err
    page = (tmp_path / "out" / "index.html").read_text(encoding="utf-8")
    if doc["adequacy"]["adequate"]:
        assert "does not explain" not in err
        assert "The twin explains these logs" in page
        assert not verdict_holds(doc, plant)
        return
    assert "the twin does not explain these logs" in err
    assert "The twin does not explain these logs" in page
    for reason in doc["adequacy"]["reasons"]:
        assert reason in err


def _validation(before: float, after: float) -> dict[str, Any]:
    rows = [{"log": "a", "collision": i, "nrmse_theta_r": after + 0.001 * i, "nrmse_force": 0.0,
             "peak_force_error_pct": 0.0} for i in range(6)]
    summary = {"before": {"mean": before, "mean_abs": before},
               "after": {"mean": after, "mean_abs": after}}
    return {"n_collisions": 6, "nrmse": {"theta_r": summary, "force": summary},
            "peak_force_error_pct": summary, "collisions": rows}


def _before(value: float) -> list[dict[str, Any]]:
    return [{"log": "a", "collision": i, "nrmse_theta_r": value + 0.001 * i, "nrmse_force": 0.0,
             "peak_force_error_pct": 0.0} for i in range(6)]


def _phases(approach_mean: float) -> dict[str, Any]:
    return {"phases": {"approach": {"n_samples": 100, "theta_r": {"mean": approach_mean,
                                                                   "rms": 5.0},
                                    "force": {"mean": 0.0, "rms": 1.0}},
                       "contact": {"n_samples": 100, "theta_r": {"mean": 20.0, "rms": 40.0},
                                   "force": {"mean": 6.0, "rms": 10.0}}}}


KEYS = ("kr_nm_per_rad", "cir_nms_per_rad", "cie_nms_per_rad")


def test_a_fit_better_than_nominal_with_agreeing_evidence_is_adequate() -> None:
    """Contact residuals of tens of noise levels (strike-to-strike variation) do not decide."""
    out = verdict(validation=_validation(0.1, 0.05), confirmation={}, diagnostics=_phases(0.5),
                  subsets={}, keys=KEYS, before=_before(0.1))
    assert out["adequate"] is True
    assert out["reasons"] == []
    assert out["residuals"]["phases"]["contact/force"]["mean"] == 6.0


def test_a_fit_significantly_worse_than_nominal_is_inadequate() -> None:
    out = verdict(validation=_validation(0.05, 0.1), confirmation={}, diagnostics=_phases(0.0),
                  subsets={}, keys=KEYS, before=_before(0.05))
    assert out["adequate"] is False
    assert "worse than the nominal parameters" in out["reasons"][0]
    assert out["affected"] == ["kr", "cir", "cie"]
    assert out["held_out"]["score"]["worse"] is True


def test_a_robot_held_off_at_rest_is_inadequate() -> None:
    out = verdict(validation=_validation(0.1, 0.05), confirmation={}, diagnostics=_phases(-4.0),
                  subsets={}, keys=KEYS, before=_before(0.1))
    assert out["adequate"] is False
    assert "before contact" in out["reasons"][0]
    assert "-4.0 encoder noise levels" in out["reasons"][0]


def test_structures_within_noise_that_disagree_make_it_inadequate() -> None:
    undecided = {"kr_nm_per_rad": {"pairs": [["coulomb", "full"]], "values": {
        "coulomb": {"value": 9.7, "ci95": [9.5, 9.9]},
        "full": {"value": 9.0, "ci95": [8.8, 9.2]}}}}
    out = verdict(validation=_validation(0.1, 0.05), confirmation={}, diagnostics=_phases(0.0),
                  subsets={}, keys=KEYS, before=_before(0.1), undecided=undecided)
    assert out["adequate"] is False
    assert "kr coulomb 9.7, full 9" in out["reasons"][0]


def _side(value: float, half: float) -> dict[str, Any]:
    return {"kr_nm_per_rad": {"value": value, "ci95": [value - half, value + half],
                              "identifiable": True}}


def test_subset_refits_disagree_only_beyond_their_intervals_and_by_what_matters() -> None:
    apart = subset_disagreement("profile", {"hyperbolic": _side(9.0, 0.1),
                                            "constant": _side(10.0, 0.1)}, KEYS)
    assert apart["kr_nm_per_rad"]["disagree"] is True
    close = subset_disagreement("profile", {"hyperbolic": _side(9.0, 0.01),
                                            "constant": _side(9.2, 0.01)}, KEYS)
    assert close["kr_nm_per_rad"]["disagree"] is False  # 2 %: below what matters
    wide = subset_disagreement("profile", {"hyperbolic": _side(9.0, 0.6),
                                           "constant": _side(10.0, 0.6)}, KEYS)
    assert wide["kr_nm_per_rad"]["disagree"] is False
    out = verdict(validation=_validation(0.1, 0.05), confirmation={}, diagnostics=_phases(0.0),
                  subsets={"profile": {"sides": ["hyperbolic", "constant"],
                                       "parameters": apart}},
                  keys=KEYS, before=_before(0.1))
    assert out["adequate"] is False
    assert "kr 9 [8.9, 9.1] on the hyperbolic logs against 10 [9.9, 10.1]" in out["reasons"][0]


def test_the_pybullet_confirmation_departing_from_the_batch_is_inadequate() -> None:
    v = _validation(0.1, 0.05)
    held = {"peak_force_error_pct": {"mean_abs": 0.05 + 2.0}, "force": {"mean": 0.05}}
    out = verdict(validation=v, confirmation={"held_out": held}, diagnostics=_phases(0.0),
                  subsets={}, keys=KEYS, before=_before(0.1))
    assert out["adequate"] is False
    assert "PyBullet" in out["reasons"][0]


def test_inadequate_intervals_span_the_evidence_widened_by_half_its_width() -> None:
    entries = {"kr_nm_per_rad": {"value": 9.0, "ci95": [8.9, 9.1], "identifiable": True},
               "cir_nms_per_rad": {"value": 0.1, "ci95": None, "identifiable": False}}
    structures = {"viscous": {"kr_nm_per_rad": {"value": 8.0, "ci95": [7.9, 8.1],
                                                "identifiable": True}},
                  "loop": {"kr_nm_per_rad": {"value": 1.0, "ci95": None,
                                             "identifiable": False}}}
    refits = {"profile: constant": {"kr_nm_per_rad": {"value": 9.5, "ci95": [9.4, 9.6],
                                                      "identifiable": True}}}
    out = widen(entries, structures, refits, lower={"kr_nm_per_rad": 7.5})
    kr = out["kr_nm_per_rad"]
    assert kr["ci95"] == pytest.approx([7.5, 10.45])  # [7.9, 9.6] ± 0.85, floored at 7.5
    assert kr["ci95_adequate"] == [8.9, 9.1]
    assert kr["ci95_evidence"] == ["profile: constant", "selected", "viscous"]
    assert out["cir_nms_per_rad"]["ci95"] is None
    assert entries["kr_nm_per_rad"]["ci95"] == [8.9, 9.1]  # not modified


def test_a_robot_settled_off_to_one_side_strike_after_strike_is_inadequate() -> None:
    """The rest phase (after the strike, the robot settled) held off the logs by more than the
    fit's own diagnostic note allows, on the same side in every strike: inadequate. As far off
    but scattered both ways (the strike-to-strike variation), or consistent but within the
    note's limit: adequate."""
    def judged(mean: float, t: float) -> dict[str, Any]:
        phases = _phases(0.0)
        phases["phases"]["rest"] = {"n_samples": 100, "theta_r": {
            "mean": mean, "rms": 20.0, "n_collisions": 9, "t": t},
            "force": {"mean": 0.1, "rms": 1.0, "n_collisions": 9, "t": 0.5}}
        return verdict(validation=_validation(0.1, 0.05), confirmation={},
                       diagnostics=phases, subsets={}, keys=KEYS, before=_before(0.1))

    out = judged(26.7, 8.4)
    assert out["adequate"] is False
    assert "after the strike" in out["reasons"][0]
    assert "+26.7 encoder noise levels" in out["reasons"][0]
    assert "t = +8.4 over 9 collisions, beyond 3.36" in out["reasons"][0]
    assert judged(-5.7, -0.9)["adequate"] is True
    assert judged(1.9, 8.4)["adequate"] is True


def test_a_side_too_small_for_a_cluster_robust_interval_is_not_judged() -> None:
    """One side's interval is the classical one (too few collisions for the cluster-robust
    estimate): far apart as they are, the sides are not said to disagree, and the note says
    why."""
    narrow = _side(10.0, 0.01)
    narrow["kr_nm_per_rad"]["std_error_cluster"] = None
    out = subset_disagreement("profile", {"hyperbolic": _side(9.0, 0.1), "constant": narrow},
                              KEYS)
    assert out["kr_nm_per_rad"]["disagree"] is False
    assert "too few collisions on the constant side" in out["kr_nm_per_rad"]["note"]
