"""The paper's question end to end through the command line: the paper model's Table II signs
and the twin's ranking of mean peak force, both read from ``rigtwin report``'s comparison.csv."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from rigtwin.pipeline.cli import main


@pytest.mark.slow
def test_simulate_both_models_then_report(tmp_path: Path) -> None:
    a, b, r = tmp_path / "A", tmp_path / "B", tmp_path / "R"
    assert main(["simulate", "--model", "paper", "--collisions", "6", "--dataset", str(a)]) == 0
    assert main(["simulate", "--model", "twin", "--collisions", "6", "--dataset", str(b)]) == 0
    assert main(["report", str(a), str(b), "--out", str(r), "--bootstrap", "200"]) == 0

    comparison = pd.read_csv(r / "comparison.csv")
    assert set(comparison["source"]) == {"paper_model", "twin"}
    paper = comparison[(comparison["source"] == "paper_model") & (comparison["eta"] > 0)]
    for quantity in ("peak_force", "rms_power"):
        rows = paper[(paper["quantity"] == quantity) & (paper["statistic"] == "mean")]
        assert len(rows) == 3
        assert (rows["alpha_pct"] < 0).all(), rows
        assert (rows["beta_pct"] < 0).all(), rows

    summary = pd.read_csv(r / "summary.csv")
    twin = summary[(summary["source"] == "twin") & (summary["eta"] > 0)]
    for eta, group in twin.groupby("eta"):
        force = group.set_index("profile")["peak_force_mean"]
        assert force["hyperbolic"] < force["medium_constant"] < force["peak_constant"], eta
    assert (r / "index.html").is_file()
