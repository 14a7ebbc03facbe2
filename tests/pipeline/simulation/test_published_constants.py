"""``rigtwin simulate --constants published``: the paper's protocol for Model 1 (Table II)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rigtwin.pipeline.analysis.metrics import comparison_table, summary_table
from rigtwin.pipeline.cli import main
from rigtwin.pipeline.errors import PipelineError
from rigtwin.pipeline.report.paper_tables import PAPER_TABLE_II
from rigtwin.pipeline.simulation.runs import run_protocol
from rigtwin.twin.paper import PAPER_PROTOCOL, PaperModel, PaperOptions

ETAS = (0.5, 1.0, 1.5)


def _comparison(options: PaperOptions | None = None):
    simulator = None if options is None else PaperModel(options=options)
    result = run_protocol(model="paper", n_collisions=3, etas=ETAS, common_strikes=True,
                          published_constants=True, simulator=simulator)
    return comparison_table(summary_table(result.trials()))


@pytest.fixture(scope="module")
def comparison():
    """Model 1 as ``rigtwin simulate --model paper`` runs it (the paper's protocol)."""
    return _comparison()


def _ratio(comparison, eta: float, quantity: str, ratio: str) -> tuple[float, float]:
    row = comparison[(comparison["eta"] == eta) & (comparison["quantity"] == quantity)
                     & (comparison["statistic"] == "mean")].iloc[0]
    alpha, beta = PAPER_TABLE_II[(eta, quantity, "mean")]
    return float(row[f"{ratio}_pct"]), alpha if ratio == "alpha" else beta


def test_the_paper_model_runs_the_papers_protocol() -> None:
    assert PaperModel().options == PAPER_PROTOCOL
    assert (PAPER_PROTOCOL.impact, PAPER_PROTOCOL.separation) == ("none", "position")


@pytest.mark.parametrize("eta", ETAS)
@pytest.mark.parametrize(("quantity", "ratio"), [
    ("peak_force", "alpha"), ("peak_force", "beta"), ("rms_power", "alpha"),
    ("rms_power", "beta"),
])
def test_with_table_is_constants_model_1_gives_table_ii_within_20_pp(
        comparison, eta: float, quantity: str, ratio: str) -> None:
    got, paper = _ratio(comparison, eta, quantity, ratio)
    assert got < 0  # the hyperbolic profile reduces it, as in Table II
    assert abs(got - paper) <= 20.0, (got, paper)


def test_force_separation_leaves_the_rms_power_alpha_short_of_table_ii() -> None:
    """The unilateral reading (contact ends when F falls to 0) misses Table II's RMS power α."""
    comparison = _comparison(PaperOptions(separation="force"))
    got, paper = _ratio(comparison, 1.5, "rms_power", "alpha")
    assert abs(got - paper) > 20.0, (got, paper)


def test_the_constant_runs_use_table_i(comparison) -> None:
    peak = comparison[(comparison["quantity"] == "peak_force")
                      & (comparison["statistic"] == "mean")]
    assert len(peak) == len(ETAS)
    result = run_protocol(model="paper", n_collisions=2, etas=(1.0,), published_constants=True)
    dampings = {r.meta.profile: r.meta.damping_nms_per_rad for r in result.runs}
    assert dampings == {"hyperbolic": None, "peak_constant": 1.6, "medium_constant": 0.9}


def test_published_needs_table_is_etas() -> None:
    with pytest.raises(PipelineError, match=r"Table I has no constants at η = 0.7; use "
                                            r"--constants derived"):
        run_protocol(model="paper", etas=(0.7,), published_constants=True)


def test_simulate_defaults_to_published_for_the_paper_model(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]
                                                            ) -> None:
    assert main(["simulate", "--model", "paper", "--collisions", "2", "--dataset",
                 str(tmp_path / "d")]) == 0
    assert "the constant profiles run Table I's (published)" in capsys.readouterr().out
