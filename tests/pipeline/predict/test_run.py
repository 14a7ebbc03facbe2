"""rigtwin predict on a hand-made identified twin: the files, the intervals, the errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w

from rigtwin.pipeline.cli import main
from rigtwin.pipeline.errors import PredictError
from rigtwin.pipeline.predict.run import COLUMNS, predict
from rigtwin.twin.params import RigParams

CAMPAIGN = """[campaign]
name = "c"

[[log]]
path = "logs/h"
profile = "hyperbolic"
eta = 1.0

[[log]]
path = "logs/cp"
profile = "peak_constant"
eta = 1.0
damping_nms_per_rad = 0.4
"""

STATS = ["peak_force_mean_n", "peak_force_std_n", "cv_force", "cv_velocity", "cv_displacement",
         "cvr", "rms_power_mean_w"]


def _identified(root: Path, *, variation: bool = True) -> Path:
    folder = root / "fit"
    folder.mkdir()
    rig = RigParams(kr_nm_per_rad=8.6, contact_stiffness_n_per_m=2500.0)
    (folder / "identified.toml").write_text(tomli_w.dumps({"rig": rig.to_manifest()}))
    doc: dict = {"parameter_covariance": {"keys": ["kr_nm_per_rad", "contact_stiffness_n_per_m"],
                                          "matrix": [[0.01, 0.0], [0.0, 400.0]]},
                 "dataset": str(root / "no-such-dataset")}
    if variation:
        doc["variation"] = {
            "contact_stiffness_rel_std": {"value": 0.05, "ci95": [0.04, 0.06], "unit": "1"},
            "friction_rel_std": {"value": 0.1, "ci95": [0.08, 0.12], "unit": "1"},
            "contact_offset_std_rad": {"value": 0.02, "ci95": [0.018, 0.022], "unit": "rad"}}
    (folder / "identification.json").write_text(json.dumps(doc))
    (root / "campaign.toml").write_text(CAMPAIGN)
    return folder


def test_every_condition_and_statistic_gets_a_prediction_interval(tmp_path: Path) -> None:
    fit = _identified(tmp_path)
    made = predict(fit, tmp_path / "campaign.toml", collisions=4, out=tmp_path / "out",
                   draws=5, workers=1)
    frame = pd.read_csv(tmp_path / "out" / "predictions.csv")
    assert list(frame.columns) == list(COLUMNS)
    assert len(frame) == 2 * len(STATS)
    assert sorted(set(frame["statistic"])) == sorted(STATS)
    assert set(frame["profile"]) == {"hyperbolic", "peak_constant"}
    assert (frame["pi95_low"] < frame["predicted"]).all()
    assert (frame["predicted"] < frame["pi95_high"]).all()
    force = frame[(frame["statistic"] == "peak_force_mean_n")]
    assert force["predicted"].between(10.0, 60.0).all()
    cvr = frame[frame["statistic"] == "cvr"].set_index("profile")["predicted"]
    parts = frame[frame["statistic"].isin(["cv_force", "cv_velocity", "cv_displacement"])]
    assert cvr["hyperbolic"] == pytest.approx(
        parts[parts["profile"] == "hyperbolic"]["predicted"].sum(), rel=0.5)
    page = (tmp_path / "out" / "index.html").read_text()
    assert "prediction</b> interval" in page
    assert "data:image/png;base64," in page
    assert made.rows["measured"].isna().all()  # the dataset is not there


def test_the_command_line_writes_the_same_files(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    fit = _identified(tmp_path)
    assert main(["predict", "--identified", str(fit), "--campaign",
                 str(tmp_path / "campaign.toml"), "--collisions", "2", "--out",
                 str(tmp_path / "out"), "--workers", "1", "--draws", "7", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "predict: 2 conditions x 2 strikes x 7 drawn twins" in out
    assert json.loads((tmp_path / "out" / "predict.json").read_text())["draws"] == 7
    with pytest.raises(SystemExit) as refused:  # fewer than 3 draws have no spread to speak of
        main(["predict", "--identified", str(fit), "--campaign", str(tmp_path / "campaign.toml"),
              "--out", str(tmp_path / "out2"), "--draws", "2", "--quiet"])
    assert refused.value.code == 2
    assert "--draws" in capsys.readouterr().err
    assert (tmp_path / "out" / "predictions.csv").is_file()


def test_a_grid_predicts_each_design_with_its_derived_constants(tmp_path: Path) -> None:
    fit = _identified(tmp_path)
    made = predict(fit, tmp_path / "campaign.toml", collisions=3, grid="eta=0:2:2",
                   draws=3, workers=1)
    assert len(made.rows) == 2 * 3 * len(STATS)
    assert set(made.rows["profile"]) == {"hyperbolic", "peak_constant", "medium_constant"}


def test_an_identification_without_the_variation_is_refused(tmp_path: Path) -> None:
    fit = _identified(tmp_path, variation=False)
    with pytest.raises(PredictError, match="no 'variation'; it was written by an older"):
        predict(fit, tmp_path / "campaign.toml", collisions=3, workers=1)


def test_a_missing_folder_and_too_few_collisions_are_refused(tmp_path: Path) -> None:
    fit = _identified(tmp_path)
    with pytest.raises(PredictError, match=r"identification\.json: cannot read it"):
        predict(tmp_path / "nothing", tmp_path / "campaign.toml", collisions=3, workers=1)
    with pytest.raises(PredictError, match="at least 2 strikes"):
        predict(fit, tmp_path / "campaign.toml", collisions=1, workers=1)


def test_the_training_conditions_misfit_corrects_and_widens_the_prediction(
        tmp_path: Path) -> None:
    fit = _identified(tmp_path)
    doc = json.loads((fit / "identification.json").read_text())
    doc["discrepancy"] = {"statistics": {
        "peak_force_mean_n": {"bias": 0.1, "bias_se": 0.01, "rel_std": 0.05, "df": 5},
        "cvr": {"bias": -0.2, "bias_se": 0.05, "rel_std": 1.0, "df": 5}}}
    (fit / "identification.json").write_text(json.dumps(doc))
    rows = predict(fit, tmp_path / "campaign.toml", collisions=4, draws=5,
                   workers=1).rows.set_index(["profile", "statistic"])
    force = rows.loc[("hyperbolic", "peak_force_mean_n")]
    assert force["predicted"] == pytest.approx(1.1 * force["twin_predicted"], rel=1e-12)
    assert force["pi95_high"] - force["pi95_low"] > force["twin_pi95_high"] - force["twin_pi95_low"]
    cvr = rows.loc[("hyperbolic", "cvr")]
    assert cvr["predicted"] == pytest.approx(math.exp(-0.2) * cvr["twin_predicted"], rel=1e-12)
    assert cvr["pi95_high"] / cvr["pi95_low"] > cvr["twin_pi95_high"] / cvr["twin_pi95_low"]
    # a statistic without a term keeps the twin's own prediction and interval
    std = rows.loc[("hyperbolic", "peak_force_std_n")]
    assert (std["predicted"], std["pi95_low"], std["pi95_high"]) == (
        std["twin_predicted"], std["twin_pi95_low"], std["twin_pi95_high"])


def test_a_malformed_discrepancy_is_refused(tmp_path: Path) -> None:
    fit = _identified(tmp_path)
    doc = json.loads((fit / "identification.json").read_text())
    doc["discrepancy"] = {"statistics": [0.1]}
    (fit / "identification.json").write_text(json.dumps(doc))
    with pytest.raises(PredictError, match=r"identification.json: \"discrepancy\" is not the "
                                           r"object rigtwin identify writes"):
        predict(fit, tmp_path / "campaign.toml", collisions=4, draws=5, workers=1)


def test_a_drawn_twin_that_never_strikes_leaves_its_constants_without_a_value() -> None:
    """A design whose drawn twins' hyperbolic strikes never complete has no constants to derive
    (Table I takes them from those strikes): its intervals are NaN, and the prediction of the
    designs beside it goes on."""
    from rigtwin.pipeline.fit.prediction import Condition, IdentifiedTwin, predict_conditions
    from rigtwin.twin.params import RigParams

    twin = IdentifiedTwin(
        params=RigParams(), keys=(), covariance=np.zeros((0, 0)),
        variation={"contact_stiffness_rel_std": {"value": 0.05, "ci95": [0.04, 0.06]},
                   "friction_rel_std": {"value": 0.05, "ci95": [0.04, 0.06]},
                   "contact_offset_std_rad": {"value": 0.02, "ci95": [0.018, 0.022]}},
        metric_kr_nm_per_rad=8.6, metric_cir_nms_per_rad=0.68)
    short = (("trajectory", {"amplitude_rad": 0.5}),)  # the plate never reaches the robot
    conditions = [Condition(profile=p, eta=1.0, overrides=o)
                  for o in ((), short) for p in ("hyperbolic", "peak_constant")]
    made = predict_conditions(twin, conditions, n_strikes=3, draws=3, derive_constants=True)
    cvr = made.rows[made.rows["statistic"] == "cvr"].reset_index(drop=True)
    assert np.isfinite(cvr.loc[:1, ["predicted", "pi95_low", "pi95_high"]].to_numpy()).all()
    assert np.isnan(cvr.loc[2:, ["predicted", "pi95_low", "pi95_high"]].to_numpy()).all()
