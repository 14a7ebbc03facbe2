"""``rigtwin simulate --constants published``: the paper's protocol for Model 1 (Table II)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rigtwin.pipeline.analysis.metrics import comparison_table, summary_table
from rigtwin.pipeline.cli import main
from rigtwin.pipeline.errors import PipelineError
from rigtwin.pipeline.report.paper_tables import PAPER_TABLE_II
from rigtwin.pipeline.simulation.runs import run_protocol
from rigtwin.twin.paper import PaperModel, PaperOptions

ETAS = (0.5, 1.0, 1.5)


def _comparison(options: PaperOptions | None = None):
    simulator = None if options is None else PaperModel(options=options)
    result = run_protocol(model="paper", n_collisions=3, etas=ETAS, common_strikes=True,
                          published_constants=True, simulator=simulator)
    return comparison_table(summary_table(result.trials()))


@pytest.fixture(scope="module")
def comparison():
    """Model 1 with its default options (twin/paper.py: no momentum jump, force separation)."""
    return _comparison()


def _ratio(comparison, eta: float, quantity: str, ratio: str) -> tuple[float, float]:
    row = comparison[(comparison["eta"] == eta) & (comparison["quantity"] == quantity)
                     & (comparison["statistic"] == "mean")].iloc[0]
    alpha, beta = PAPER_TABLE_II[(eta, quantity, "mean")]
    return float(row[f"{ratio}_pct"]), alpha if ratio == "alpha" else beta


# With the default options the RMS power's α comes out at −27.8 and −32.6 % against the paper's
# −7.5 and −2.9 % at η = 1 and 1.5 (20.3 and 29.7 pp off); every other α, β is within 15 pp.
_RMS_ALPHA_OFF = pytest.mark.xfail(reason="Model 1's default options: RMS power α 20–30 pp "
                                          "below Table II at η ≥ 1", strict=True)


@pytest.mark.parametrize("eta", ETAS)
@pytest.mark.parametrize(("quantity", "ratio"), [
    ("peak_force", "alpha"), ("peak_force", "beta"), ("rms_power", "beta"),
])
def test_with_table_is_constants_model_1_gives_table_ii_within_20_pp(
        comparison, eta: float, quantity: str, ratio: str) -> None:
    got, paper = _ratio(comparison, eta, quantity, ratio)
    assert abs(got - paper) <= 20.0, (got, paper)


@pytest.mark.parametrize("eta", [0.5, pytest.param(1.0, marks=_RMS_ALPHA_OFF),
                                 pytest.param(1.5, marks=_RMS_ALPHA_OFF)])
def test_rms_power_alpha_with_the_default_options(comparison, eta: float) -> None:
    got, paper = _ratio(comparison, eta, "rms_power", "alpha")
    assert abs(got - paper) <= 20.0, (got, paper)


def test_with_position_separation_every_alpha_and_beta_is_within_20_pp() -> None:
    """The contact ending when the surfaces are level again (not when the force reaches 0)."""
    comparison = _comparison(PaperOptions(separation="position"))
    for eta in ETAS:
        for quantity in ("peak_force", "rms_power"):
            for ratio in ("alpha", "beta"):
                got, paper = _ratio(comparison, eta, quantity, ratio)
                assert abs(got - paper) <= 20.0, (eta, quantity, ratio, got, paper)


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
