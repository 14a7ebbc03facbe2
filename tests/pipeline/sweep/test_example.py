"""The README's sweeps over the shipped campaign's rig (50 N load cell), reduced for speed: they
report the infeasible designs, every design's Cvr interval and the indistinguishable set, and never
recommend a design above the load cell's range."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd
import pytest

from rigtwin.pipeline.sweep.cli import configure, run

CAMPAIGN = Path(__file__).resolve().parents[3] / "data" / "campaign" / "campaign.toml"
LOAD_CELL_RANGE_N = 50.0  # the manifest's load_cell_range_n


def _sweep(out: Path, *argv: str) -> tuple[dict[str, object], pd.DataFrame]:
    parser = argparse.ArgumentParser()
    configure(parser)
    args = parser.parse_args(["--campaign", str(CAMPAIGN), "--out", str(out), "--workers", "1",
                              "--quiet", *argv])
    assert run(args) == 0
    document = json.loads((out / "optimum.json").read_text())
    return document, pd.read_csv(out / "designs.csv")


def _check_intervals(designs: pd.DataFrame) -> None:
    assert designs[["cvr", "cvr_ci95_low", "cvr_ci95_high"]].notna().all().all()
    assert (designs["cvr_ci95_low"] < designs["cvr_ci95_high"]).all()


def test_model_1_on_the_rig_has_no_feasible_design(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # README: rigtwin sweep --model paper --grid eta=0:2:25,cmax=2:8:8 --collisions 20 (reduced)
    document, designs = _sweep(tmp_path, "--model", "paper", "--grid", "eta=0:2:4,cmax=2:8:3",
                               "--collisions", "4", "--paper-dt", "2e-3")
    assert document["force_limit_n"] == LOAD_CELL_RANGE_N
    assert document["n_designs"] == 12
    assert document["n_infeasible"] == 12  # Model 1 strikes with hundreds of N
    assert (designs["design_peak_force_max"] > 200.0).all()
    assert (designs["status"] == "infeasible").all()
    assert document["argmin_cvr"] is None
    assert document["best_including_constants"] is None
    assert "no design is feasible" in document["note"]
    assert document["indistinguishable_candidates"] == []
    assert document["pareto_front_candidates"] == []
    _check_intervals(designs)
    text = capsys.readouterr().out
    assert "feasible: 0 of 12 designs, 12 infeasible" in text
    assert "argmin Cvr: none: no design is feasible" in text
    page = (tmp_path / "index.html").read_text()
    assert "No recommendation" in page
    assert page.count('<tr class="infeasible">') == 12


@pytest.mark.slow
def test_the_twin_sweep_stays_within_the_load_cell(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # README: rigtwin sweep --campaign data/campaign/campaign.toml
    #         --grid eta=0:2:5,amplitude=4.97:5.57:5 --collisions 20 (reduced)
    document, designs = _sweep(tmp_path, "--grid", "eta=0:2:2,amplitude=4.97:5.57:3",
                               "--collisions", "4")
    # a harder impact (larger amplitude) lowers Cvr but raises the force past the cell's range
    assert document["n_infeasible"] >= 2
    assert 0 < document["n_feasible"] < document["n_designs"] == 6
    assert (designs.loc[designs["amplitude_rad"] == 5.57, "status"] == "infeasible").all()
    best = document["argmin_cvr"]
    assert best is not None
    assert best["feasible"] is True
    assert best["design_peak_force_max"] <= LOAD_CELL_RANGE_N
    assert best["amplitude_rad"] < 5.57
    low, high = best["cvr_ci95"]
    assert low < best["cvr"] < high
    unconstrained = designs.sort_values("cvr").iloc[0]
    assert unconstrained["status"] == "infeasible"  # the limit changed the answer
    assert document["indistinguishable_candidates"][0] == best["candidate"]
    feasible = set(designs.loc[designs["status"] == "feasible", "candidate"])
    assert set(document["indistinguishable_candidates"]) <= feasible
    assert set(document["pareto_front_candidates"]) <= feasible
    assert document["best_including_constants"]["feasible"] is True
    _check_intervals(designs)
    text = capsys.readouterr().out
    assert f"feasible: {document['n_feasible']} of 6 designs" in text
    assert f"(95 % CI {low:.4g} to {high:.4g})" in text
    assert (f"indistinguishable from it: {len(document['indistinguishable_candidates'])} of "
            f"{document['n_feasible']} feasible designs") in text
