"""rigtwin sweep --identified: the sweep on the identified rig, its recommendation's prediction
intervals, feasibility by the upper end of the peak-force interval, the page, the refusals.

The identify folders here are written by hand (an identified.toml and an identification.json
with the covariance and the variation, as rigtwin identify writes them), so that the intervals'
width is known in advance; the slow test runs the whole chain from emulated hardware logs."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import tomli_w

from rigtwin.pipeline.cli import main
from rigtwin.pipeline.sweep.analysis import analyse, force_limit
from rigtwin.pipeline.sweep.identified import PREDICTED_COLUMNS, within_limit
from rigtwin.twin.params import RigParams
from rigtwin.twin.variation import StrikeVariation
from tests.pipeline.emulated_logs import NOMINAL, emulate_dataset
from tests.pipeline.predict.test_run import CAMPAIGN  # a campaign's settings, no logs needed
from tests.pipeline.sweep.test_analysis import _design  # three result rows of a design

VARIATION = {
    "contact_stiffness_rel_std": {"value": 0.05, "ci95": [0.04, 0.06], "unit": "1"},
    "friction_rel_std": {"value": 0.1, "ci95": [0.08, 0.12], "unit": "1"},
    "contact_offset_std_rad": {"value": 0.02, "ci95": [0.018, 0.022], "unit": "rad"},
}


def _identified(root: Path, *, variation: dict[str, Any] | None = None,
                stiffness_var: float = 400.0, kr_var: float = 0.01) -> Path:
    folder = root / "fit"
    folder.mkdir(parents=True)
    rig = RigParams(kr_nm_per_rad=8.6, contact_stiffness_n_per_m=2500.0)
    (folder / "identified.toml").write_text(tomli_w.dumps({"rig": rig.to_manifest()}))
    doc: dict[str, Any] = {
        "parameter_covariance": {"keys": ["kr_nm_per_rad", "contact_stiffness_n_per_m"],
                                 "matrix": [[kr_var, 0.0], [0.0, stiffness_var]]},
        "variation": VARIATION if variation is None else variation}
    (folder / "identification.json").write_text(json.dumps(doc))
    (root / "campaign.toml").write_text(CAMPAIGN)
    return folder


def _sweep(root: Path, fit: Path, *extra: str) -> int:
    # 20 drawn twins a design rather than the default 60: what these tests check does not
    # depend on how steady the interval's own estimate is, and a third of the draws is faster
    return main(["sweep", "--campaign", str(root / "campaign.toml"), "--identified", str(fit),
                 "--collisions", "4", "--workers", "1", "--quiet", "--out", str(root / "out"),
                 "--pi-draws", "20", *extra])


def test_the_recommendation_carries_its_prediction_intervals(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fit = _identified(tmp_path)
    # one amplitude, not the campaign's 4.97 rad: every design rests on that test condition
    assert _sweep(tmp_path, fit, "--grid", "eta=0:2:2,amplitude=5.0") == 0
    text = capsys.readouterr().out
    out = tmp_path / "out"
    sweep = json.loads((out / "sweep.json").read_text())
    assert sweep["identified"] == str(fit)
    assert sweep["fingerprint"]["rig"]["kr_nm_per_rad"] == pytest.approx(8.6)
    assert sweep["fingerprint"]["variation"]["friction_rel_std"] == pytest.approx(0.1)
    assert sweep["fingerprint"]["variation"]["contact_offset_std_rad"] == pytest.approx(0.02)

    designs = pd.read_csv(out / "designs.csv")
    assert list(designs.columns[-len(PREDICTED_COLUMNS):]) == list(PREDICTED_COLUMNS)
    doc = json.loads((out / "optimum.json").read_text())
    best = doc["argmin_cvr"]
    assert best is not None
    assert best["pi_checked"]
    assert best["pi_feasible"]
    for name, centre in (("cvr_pi95", "cvr_predicted"),
                         ("peak_force_pi95", "peak_force_predicted")):
        low, high = best[name]
        assert low < best[centre] < high
    # the peak force the rig will measure, about the sweep's own mean (scale: tens of N)
    assert best["peak_force_predicted"] == pytest.approx(best["peak_force_mean"], rel=0.25)
    assert best["design_peak_force_pi95_high"] >= best["peak_force_pi95"][1]
    assert best["design_peak_force_pi95_high"] < doc["force_limit_n"]
    assert best["candidate"] in doc["prediction"]["checked_candidates"]
    assert doc["prediction"]["failed_candidates"] == []

    low, high = best["cvr_pi95"]
    assert (f"Cvr {best['cvr_predicted']:.4g} (95 % PI {low:.4g} to {high:.4g})" in text)
    assert "prediction intervals: " in text
    assert "does not explain" not in text
    assert doc["prediction"]["twin_explains_the_logs"] is True
    assert "note: The recommendation relies on a test condition, not on damping" in text
    page = (out / "index.html").read_text(encoding="utf-8")
    assert "Prediction intervals on the identified rig" in page
    assert "On the identified rig, 4 new strikes of it will measure" in page
    assert "The recommendation relies on a test condition, not on damping: the plate&#x27;s " \
           "amplitude A = 5 rad (the campaign&#x27;s: 4.97 rad)" in page
    assert "The grid holds no design at the campaign&#x27;s test condition (amplitude A = 4.97 " \
           "rad, frequency f = 1 Hz)" in page


@pytest.mark.slow
def test_a_design_whose_peak_force_interval_reaches_the_limit_is_infeasible(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a contact stiffness identified to ±40 % (95 %), a rig that hardly varies from strike to
    # strike: the simulated strikes stay close together, the interval of what the rig will
    # measure is wide
    calm = {k: {**v, "value": v["value"] / 5, "ci95": [c / 5 for c in v["ci95"]]}
            for k, v in VARIATION.items()}
    fit = _identified(tmp_path, variation=calm, stiffness_var=500.0 ** 2)
    assert _sweep(tmp_path, fit, "--grid", "eta=0:2:2") == 0
    capsys.readouterr()
    first = pd.read_csv(tmp_path / "out" / "designs.csv")
    assert first["pi_checked"].all()  # both in the first round of intervals
    checked = first[first["pi_checked"]]
    simulated = float(checked["design_peak_force_max"].max())
    upper = float(checked["design_peak_force_pi95_high"].min())
    assert upper > simulated + 4.0  # room for a limit between the two, far from either
    limit = (simulated + upper) / 2

    # the same sweep (its chunks are reused) under a lower limit
    assert _sweep(tmp_path, fit, "--grid", "eta=0:2:2", "--max-force-n", f"{limit:.6f}") == 0
    text = capsys.readouterr().out
    second = pd.read_csv(tmp_path / "out" / "designs.csv")
    assert (second["design_peak_force_max"] < limit).all()  # nominally every design fits
    assert second["pi_checked"].all()
    assert (~second["pi_feasible"].astype(bool)).all()
    assert (second["status"] == "infeasible").all()
    doc = json.loads((tmp_path / "out" / "optimum.json").read_text())
    assert doc["argmin_cvr"] is None
    assert "no design is feasible on the identified rig" in doc["note"]
    assert sorted(doc["prediction"]["failed_candidates"]) == [0, 1]
    assert "argmin Cvr: none: no design is feasible on the identified rig" in text
    assert "2 infeasible by the upper end of their peak-force interval" in text
    page = (tmp_path / "out" / "index.html").read_text(encoding="utf-8")
    assert "no: force prediction interval" in page
    assert "2 are infeasible by their interval although their simulated strikes stay below " \
           "the limit" in page


def _error(capsys: pytest.CaptureFixture[str], code: int) -> str:
    assert code == 2
    return capsys.readouterr().err


def test_bad_identify_folders_are_refused_before_any_work(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fit = _identified(tmp_path)
    grid = ("--grid", "eta=1")
    err = _error(capsys, _sweep(tmp_path, tmp_path / "nothing", *grid))
    assert f"rigtwin: error: {tmp_path / 'nothing'}: no such folder; pass --identified the " \
           "folder rigtwin identify --out wrote" in err
    (tmp_path / "dataset").mkdir()
    err = _error(capsys, _sweep(tmp_path, tmp_path / "dataset", *grid))
    assert f"{tmp_path / 'dataset'}: no identification.json, so not an identify output" in err

    doc = json.loads((fit / "identification.json").read_text())
    del doc["variation"]
    (fit / "identification.json").write_text(json.dumps(doc))
    err = _error(capsys, _sweep(tmp_path, fit, *grid))
    assert f"{fit / 'identification.json'}: no 'variation'; it was written by an older " \
           "rigtwin identify: run rigtwin identify again" in err
    doc["variation"] = {k: {**v, "value": None, "ci95": None} for k, v in VARIATION.items()}
    (fit / "identification.json").write_text(json.dumps(doc))
    err = _error(capsys, _sweep(tmp_path, fit, *grid))
    assert "its \"variation\" identifies no term" in err
    (fit / "identification.json").write_text("{not json")
    err = _error(capsys, _sweep(tmp_path, fit, *grid))
    assert f"{fit / 'identification.json'}: cannot read it" in err
    assert not (tmp_path / "out").exists()  # nothing was started


def test_settings_that_contradict_the_identified_rig_are_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fit = _identified(tmp_path)
    err = _error(capsys, main(["sweep", "--identified", str(fit), "--grid", "eta=1",
                               "--out", str(tmp_path / "out"), "--quiet"]))
    assert f"--identified {fit}: needs --campaign MANIFEST" in err
    err = _error(capsys, _sweep(tmp_path, fit, "--grid", "eta=1", "--variation", "drag=0.2"))
    assert "--variation 'drag=0.2' with --identified" in err
    err = _error(capsys, _sweep(tmp_path, fit, "--grid", "eta=1", "--model", "paper"))
    assert "--model paper with --identified" in err
    err = _error(capsys, main(["sweep", "--grid", "eta=1", "--out", str(tmp_path / "out"),
                               "--pi-designs", "3", "--quiet"]))
    assert "--pi-designs: only with --identified DIR" in err
    err = _error(capsys, main(["sweep", "--grid", "eta=1", "--out", str(tmp_path / "out"),
                               "--pi-draws", "30", "--quiet"]))
    assert "--pi-draws: only with --identified DIR" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_the_chain_from_emulated_logs_to_the_recommendation(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    truth = StrikeVariation(contact_stiffness_rel_std=0.08, friction_rel_std=0.05,
                            contact_offset_std_rad=0.03, seed=21)
    emulate_dataset(tmp_path / "ds", conditions=(("hyperbolic", 0.0, None),
                                                 ("hyperbolic", 1.5, None)),
                    n_collisions=8, model="physical", variation=truth, seed=5)
    assert main(["identify", str(tmp_path / "ds"), "--out", str(tmp_path / "fit"),
                 "--structure", "viscous", "--workers", "2", "--quiet"]) == 0
    (tmp_path / "campaign.toml").write_text(tomli_w.dumps(
        {"campaign": {"name": "emulated"}, "rig": NOMINAL.to_manifest(),
         "log": [{"path": "logs/h", "profile": "hyperbolic", "eta": 0.0}]}))
    capsys.readouterr()
    assert _sweep(tmp_path, tmp_path / "fit", "--grid", "eta=0:1.5:2", "--workers", "2") == 0
    text = capsys.readouterr().out
    identified = json.loads((tmp_path / "fit" / "identification.json").read_text())
    sweep = json.loads((tmp_path / "out" / "sweep.json").read_text())
    for term in ("contact_stiffness_rel_std", "friction_rel_std", "contact_offset_std_rad"):
        value = identified["variation"][term]["value"]
        got = sweep["fingerprint"]["variation"][term]
        assert got == pytest.approx(0.0 if value is None else value, abs=1e-12)
    doc = json.loads((tmp_path / "out" / "optimum.json").read_text())
    best = doc["argmin_cvr"]
    assert best is not None, doc["note"]
    low, high = best["peak_force_pi95"]
    assert math.isfinite(low)
    assert low < best["peak_force_predicted"] < high < doc["force_limit_n"]
    assert "predicted for 4 new strikes on the identified rig" in text


@pytest.mark.slow
def test_the_recommendation_is_checked_first_and_the_rest_within_the_budget(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fit = _identified(tmp_path)
    doc = json.loads((fit / "identification.json").read_text())
    doc["adequacy"] = {"adequate": False, "reasons": ["its robot at rest lacks a term"]}
    (fit / "identification.json").write_text(json.dumps(doc))
    grid = ("--grid", "eta=0:2:6", "--collisions", "3")
    assert _sweep(tmp_path, fit, *grid, "--pi-designs", "0") == 0
    assert "warning: rigtwin identify found that the twin does not explain the logs" in \
        capsys.readouterr().out
    designs = pd.read_csv(tmp_path / "out" / "designs.csv")
    doc = json.loads((tmp_path / "out" / "optimum.json").read_text())
    best = doc["argmin_cvr"]
    assert best is not None
    assert best["pi_checked"]
    # one round: the optimum and the three next to it by Cvr, should it have failed
    checked = designs[designs["pi_checked"]]
    assert len(checked) == 4
    by_cvr = designs.sort_values(["cvr", "candidate"])["candidate"].tolist()
    assert sorted(checked["candidate"]) == sorted(by_cvr[:4])
    assert designs[~designs["pi_checked"]]["pi_feasible"].isna().all()
    assert doc["prediction"]["budget"] == 0
    assert doc["prediction"]["draws"] == 20
    assert doc["prediction"]["unchecked_feasible"] == 2
    page = (tmp_path / "out" / "index.html").read_text(encoding="utf-8")
    assert "(at most 0 of those, --pi-designs)" in page
    assert "found that the twin does not explain the logs it was fitted to" in page
    assert "its robot at rest lacks a term" in page
    assert doc["prediction"]["twin_explains_the_logs"] is False

    # a limit no simulated strike meets: nothing to predict, nothing recommended
    capsys.readouterr()
    assert _sweep(tmp_path, fit, *grid, "--max-force-n", "5") == 0
    doc = json.loads((tmp_path / "out" / "optimum.json").read_text())
    assert doc["argmin_cvr"] is None
    assert doc["prediction"]["checked_candidates"] == []
    assert "argmin Cvr: none: no design is feasible: each of the 6 measured" in \
        capsys.readouterr().out


@pytest.mark.slow
def test_the_intervals_on_a_dask_cluster_are_those_of_this_process(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    distributed = pytest.importorskip("distributed")
    fit = _identified(tmp_path)
    grid = ("--grid", "eta=0:2:2", "--collisions", "3")
    assert _sweep(tmp_path, fit, *grid) == 0
    here = pd.read_csv(tmp_path / "out" / "designs.csv")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert main(["sweep", "--campaign", str(tmp_path / "campaign.toml"), "--identified",
                     str(fit), *grid, "--cluster", cluster.scheduler_address, "--quiet",
                     "--pi-draws", "20", "--out", str(tmp_path / "dask")]) == 0
    there = pd.read_csv(tmp_path / "dask" / "designs.csv")
    assert there["pi_checked"].tolist() == here["pi_checked"].tolist()
    for column in ("cvr_pi95_low", "cvr_pi95_high", "peak_force_pi95_low",
                   "peak_force_pi95_high"):
        scale = float(here[column].abs().max())
        assert there[column].to_numpy() == pytest.approx(here[column].to_numpy(),
                                                          abs=1e-9 * scale)


def test_a_damaged_identification_is_refused_naming_what_is_wrong(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fit = _identified(tmp_path)
    good = json.loads((fit / "identification.json").read_text())
    for damage, said in (
            ({"parameter_covariance": {"keys": ["kr_nm_per_rad"], "matrix": [[1.0, 2.0]]}},
             "\"parameter_covariance\" matrix is not 1 x 1 numbers"),
            ({"parameter_covariance": {"keys": ["no_such"], "matrix": [[1.0]]}},
             "\"parameter_covariance\" names ['no_such'], not rig parameters"),
            ({"variation": {"friction_rel_std": {"value": "big"}}},
             "\"variation\" friction_rel_std value 'big' is not a number")):
        (fit / "identification.json").write_text(json.dumps({**good, **damage}))
        err = _error(capsys, _sweep(tmp_path, fit, "--grid", "eta=1"))
        assert f"rigtwin: error: {fit / 'identification.json'}: {said}" in err
    (fit / "identification.json").write_text(json.dumps(good))
    (fit / "identified.toml").write_text("[other]\nx = 1\n")
    err = _error(capsys, _sweep(tmp_path, fit, "--grid", "eta=1"))
    assert f"{fit / 'identified.toml'}: no [rig] table" in err
    assert not (tmp_path / "out").exists()


def test_the_intervals_upper_end_decides_off_the_knife_edge() -> None:
    limit = force_limit(50.0)
    assert within_limit(50.0 * (1 - 1e-6), limit)
    for upper in (50.0, 50.0 * (1 - 1e-12), 50.0 * (1 + 1e-12), 60.0, math.nan):
        assert not within_limit(upper, limit)
    # two designs far below the limit on their strikes; the better one's interval ends on it
    results = pd.DataFrame([*_design(0, seed=1, force_n=30.0, scatter=0.05),
                            *_design(1, seed=1, force_n=30.0, scatter=0.02)])
    predicted = pd.DataFrame([
        {"candidate": c, "profile": p, "pi_checked": True, "pi_feasible": within_limit(u, limit),
         "cvr_predicted": 0.1, "cvr_pi95_low": 0.05, "cvr_pi95_high": 0.2,
         "peak_force_predicted": 30.0, "peak_force_pi95_low": 20.0,
         "peak_force_pi95_high": u, "design_peak_force_pi95_high": u}
        for c, u in ((0, 40.0), (1, 50.0 * (1 - 1e-12)))
        for p in ("hyperbolic", "peak_constant", "medium_constant")])
    analysis = analyse(results, limit=limit, n_boot=50, predicted=predicted)
    designs = analysis.designs.set_index("candidate")
    assert designs.loc[1, "status"] == "infeasible"
    assert designs.loc[1, "knife_edges"] == "pi_feasibility"
    assert designs.loc[0, "status"] == "feasible"
    assert analysis.optimum is not None
    assert int(analysis.optimum["candidate"]) == 0
    assert any("candidate 1: the upper end of its peak-force prediction interval equals the "
               "force limit" in e for e in analysis.knife_edges)
