"""The report's verdict: read from comparison.csv with the page's significance rule, counted per
source against the paper, η = 0 kept apart as the noise level, the multiple-comparison caveat."""

from __future__ import annotations

import html
import math
from pathlib import Path

import pandas as pd
import pytest

from rigtwin.pipeline.report.build import make_report
from rigtwin.pipeline.report.verdict import direction, findings, verdict
from tests.pipeline.report.report_data import write_dataset, write_identification

METRICS = (("peak_force", "mean"), ("peak_force", "std"), ("cvr", "value"))


def _comparison(cells: dict[tuple[str, float, str, str], tuple[float, float, float]],
                ) -> pd.DataFrame:
    """A comparison table from ``(source, η, quantity, statistic) → (value, low, high)``, the
    same for α and β."""
    rows = []
    for (source, eta, quantity, statistic), (value, low, high) in cells.items():
        significant = low > 0 or high < 0
        rows.append({"source": source, "eta": eta, "quantity": quantity,
                     "statistic": statistic, "alpha_pct": value, "beta_pct": value,
                     "alpha_ci95_low": low, "alpha_ci95_high": high,
                     "beta_ci95_low": low, "beta_ci95_high": high,
                     "alpha_significant": significant, "beta_significant": significant})
    return pd.DataFrame(rows)


def _all(source: str, value: tuple[float, float, float], etas=(0.5, 1.0, 1.5)):
    return {(source, eta, q, s): value for eta in etas for q, s in METRICS}


def test_the_rule_is_the_pages() -> None:
    assert direction(-5.0, -8.0, -1.0, True) == "lowered"
    assert direction(5.0, 1.0, 8.0, True) == "raised"
    assert direction(-5.0, -8.0, 2.0, False) == "unchanged"
    assert direction(-5.0, math.nan, math.nan, False) == "unknown"
    # 1e-12 relative moves of a value cannot flip what the interval says
    assert direction(-5.0 * (1 + 1e-12), -8.0, 2.0, False) == "unchanged"


def test_reductions_everywhere_are_said_so_and_matched_against_the_paper() -> None:
    cells = {**_all("hardware", (-20.0, -30.0, -10.0)), **_all("twin", (-1.0, -6.0, 4.0))}
    cells.update({("hardware", 0.0, q, s): (2.0, -3.0, 7.0) for q, s in METRICS})
    found = verdict(_comparison(cells), ["hardware", "twin"])
    assert found.lead == (
        "Did the hyperbolic profile lower the peak force, its variability and Cvr against the "
        "constant profiles? On the hardware: a significant reduction in all 18 comparisons; "
        "in the twin: no significant reduction in any of 18 comparisons; the paper's "
        "experiment: a reduction in all 18.")
    hardware, twin, paper = found.sentences
    assert hardware.startswith("On the hardware, of 6 comparisons each (η = 0.5, 1 and 1.5; "
                               "against cm and against cp), the hyperbolic profile "
                               "significantly lowered the peak force in 6, its variability in "
                               "6 and Cvr in 6")
    assert twin.endswith("the peak force in 0, its variability in 0 and Cvr in 0; every "
                         "interval spans 0.")
    assert "reports a reduction in all 18 of these comparisons" in paper
    assert "the peak force by −19.9 to −29.0 %" in paper
    assert paper.endswith("here the hardware shows 18 of its 18 as significant reductions and "
                          "the twin 0 of 18.")
    assert len(found.noise["hardware"]) == 6  # η = 0: the noise level, not the verdict
    assert all(f.eta > 0 for f in found.by_source["hardware"])
    assert "36 separate 95 % intervals, of which 18 exclude 0" in found.caveat
    assert "about 1.8 of them" in found.caveat
    assert "At η = 0, where the three profiles are the same damping, 0 of 6" in found.caveat


def test_a_few_marks_either_way_are_no_consistent_reduction() -> None:
    cells = _all("hardware", (0.5, -4.0, 5.0))
    cells[("hardware", 1.0, "peak_force", "mean")] = (5.1, 0.3, 10.8)
    cells[("hardware", 1.0, "cvr", "value")] = (-46.0, -67.1, -10.6)
    found = verdict(_comparison(cells), ["hardware"])
    assert ("On the hardware: no consistent reduction (2 significant reductions and 2 "
            "significant increases in 18 comparisons)") in found.lead
    (sentence, _paper) = found.sentences
    assert "Cvr in 2 (η = 1 against cm: −46.0 %; η = 1 against cp: −46.0 %)" in sentence
    assert ("significantly raised the peak force at η = 1 against cm (+5.1 %) and the peak "
            "force at η = 1 against cp (+5.1 %)") in sentence
    assert sentence.endswith("the other 14 intervals span 0.")


def test_without_intervals_nothing_is_called_significant() -> None:
    cells = _all("hardware", (-20.0, math.nan, math.nan))
    found = verdict(_comparison(cells), ["hardware"])
    assert "no bootstrap intervals to judge by" in found.lead
    assert "no difference can be called significant" in found.sentences[0]
    assert found.caveat == ""


def test_only_eta_zero_gives_no_verdict() -> None:
    cells = {("hardware", 0.0, q, s): (2.0, -3.0, 7.0) for q, s in METRICS}
    found = verdict(_comparison(cells), ["hardware"])
    assert found.lead.startswith("No verdict on the damping")
    assert found.sentences == ()


def test_findings_carry_the_papers_number() -> None:
    cells = _all("hardware", (-20.0, -30.0, -10.0), etas=(1.0,))
    (alpha, beta) = [f for f in findings(_comparison(cells), "hardware")
                     if f.quantity == "cvr"]
    assert (alpha.against, alpha.paper_pct) == ("cm", pytest.approx(-22.334))
    assert (beta.against, beta.paper_pct) == ("cp", pytest.approx(-38.426))


def test_the_verdict_opens_the_page_before_the_identified_parameters(tmp_path: Path) -> None:
    dataset = write_dataset(tmp_path / "out" / "dataset-hardware")
    write_identification(tmp_path / "out" / "identify")
    result = make_report([dataset], tmp_path / "out" / "report", n_boot=100, seed=1,
                         figures=False)
    page = Path(result.index_html).read_text(encoding="utf-8")
    assert page.index("id='summary'") < page.index("id='verdict'") < page.index(
        "id='identified'")
    text = html.unescape(page)
    found = verdict(result.tables.comparison, ["hardware"])
    assert found.lead in text
    for sentence in found.sentences:
        assert sentence in text
    assert found.caveat in text
    assert "The verdict per η" in text
