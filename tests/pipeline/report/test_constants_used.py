"""Which constants the constant-damping runs used, in the report's Table I and Tables II/III:
Table I's published ones or those derived from the source's own hyperbolic runs."""

from __future__ import annotations

import html
from pathlib import Path

import pandas as pd
import pytest

from rigtwin.pipeline.analysis import metrics
from rigtwin.pipeline.cli import main
from rigtwin.pipeline.report.build import make_report
from rigtwin.pipeline.report.constants_used import USED_COLUMNS, constants_used, describe
from rigtwin.pipeline.simulation.runs import run_protocol
from tests.pipeline.report.report_data import CONDITIONS, Condition, write_dataset


def _row(frame: pd.DataFrame, source: str, eta: float) -> pd.Series:
    return frame[(frame["source"] == source) & (frame["eta"] == eta)].iloc[0]


def test_table_i_dampings_are_read_as_published(tmp_path: Path) -> None:
    dataset = write_dataset(tmp_path / "d")  # its constants are Table I's (0.6, 1 and 0.9, 1.6)
    out = tmp_path / "r"
    result = make_report([dataset], out, n_boot=20, figures=False, html=True)
    constants = pd.read_csv(out / "constants.csv")
    assert list(constants.columns) == [*metrics.CONSTANTS_COLUMNS, *USED_COLUMNS]
    assert list(pd.read_parquet(out / "constants.parquet").columns) == list(constants.columns)
    row = _row(constants, "hardware", 1.0)
    assert (row["cp_run_nms_per_rad"], row["cm_run_nms_per_rad"]) == (1.6, 0.9)
    assert row["cp_nms_per_rad"] != pytest.approx(1.6, abs=0.01)  # derived ≠ Table I here
    assert set(constants["constants_used"]) == {"published"}
    comparison = pd.read_csv(out / "comparison.csv")
    assert set(comparison["constants_used"]) == {"published"}
    page = html.unescape(Path(result.index_html).read_text(encoding="utf-8"))
    sentence = ("hardware: the constant-damping runs used Table I's published constants "
                "(η = 0.5: cp 1, cm 0.6; η = 1: cp 1.6, cm 0.9).")
    assert page.count(sentence) == 1  # under Table I, which Tables II/III refer to


def test_other_and_mixed_dampings_are_named(tmp_path: Path) -> None:
    own = tuple(Condition(c.profile, c.eta, c.force_n, c.displacement_rad, c.velocity_rad_s,
                          c.spread, None if c.damping_nms_per_rad is None
                          else c.damping_nms_per_rad + 0.1)
                for c in CONDITIONS)
    first = write_dataset(tmp_path / "a", conditions=own)
    second = write_dataset(tmp_path / "b", campaign="second",
                           conditions=tuple(c for c in CONDITIONS if c.eta == 1.0))
    out = tmp_path / "r"
    make_report([first, second], out, n_boot=20, figures=False, html=False)
    constants = pd.read_csv(out / "constants.csv")
    other, mixed = _row(constants, "hardware", 0.5), _row(constants, "hardware", 1.0)
    assert other["constants_used"] == "other"
    assert (other["cp_run_nms_per_rad"], other["cm_run_nms_per_rad"]) == (1.1, 0.7)
    assert mixed["constants_used"] == "mixed"  # 1.6 and 1.7 at η = 1
    assert pd.isna(mixed["cp_run_nms_per_rad"])
    text = describe(constants, "hardware")
    assert text is not None
    assert text == ("hardware: the constant-damping runs used, at η = 0.5, constants that are "
                    "neither Table I's nor derived from its own hyperbolic runs (cp 1.1; cm "
                    "0.7); and at η = 1, several dampings per constant profile.")
    assert "different kinds" not in text


def _table_i(rows: list[tuple[float, float, float]]) -> pd.DataFrame:
    """Table I of source ``s`` with derived ``cp`` per η and ``c0`` = 0.2."""
    return pd.DataFrame([{"source": "s", "eta": eta, "n": 3, "cp_nms_per_rad": cp,
                          "cm_nms_per_rad": (cp + 0.2) / 2, "paper_cp_nms_per_rad": pcp,
                          "paper_cm_nms_per_rad": (pcp + 0.2) / 2}
                         for eta, cp, pcp in rows])


def _trials(runs: list[tuple[str, float, float]]) -> pd.DataFrame:
    return pd.DataFrame([{"source": "s", "profile": p, "eta": eta, "damping_nms_per_rad": c}
                         for p, eta, c in runs])


def test_derived_to_the_rounding_of_simulate_both_and_none() -> None:
    table = _table_i([(0.0, 0.2, 0.2), (0.5, 0.812345678, 1.0), (1.0, 1.3, 1.6)])
    trials = _trials([("peak_constant", 0.0, 0.2), ("medium_constant", 0.0, 0.2),
                      ("peak_constant", 0.5, 0.8123), ("medium_constant", 0.5, 0.5062),
                      ("hyperbolic", 1.0, float("nan"))])
    used = constants_used(table, trials)
    assert list(used["constants_used"]) == ["both", "derived", "none"]
    assert describe(used, "s") == ("s: the constant-damping runs used the constants derived "
                                   "from its own hyperbolic runs (η = 0: cp 0.2, cm 0.2; "
                                   "η = 0.5: cp 0.8123, cm 0.5062).")
    off = constants_used(table, _trials([("peak_constant", 0.5, 0.8125)]))
    assert off["constants_used"].iloc[1] == "other"  # beyond the 4th decimal's rounding


@pytest.mark.slow
def test_the_paper_models_published_and_derived_runs_are_told_apart(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for kind in ("published", "derived"):
        run_protocol(model="paper", n_collisions=2, etas=(1.0,), dataset=tmp_path / kind,
                     published_constants=kind == "published")
        assert main(["report", str(tmp_path / kind), "--out", str(tmp_path / f"r-{kind}"),
                     "--bootstrap", "20", "--no-figures", "--quiet"]) == 0
    capsys.readouterr()
    published = pd.read_csv(tmp_path / "r-published" / "constants.csv")
    derived = pd.read_csv(tmp_path / "r-derived" / "constants.csv")
    assert _row(published, "paper_model", 1.0)["constants_used"] == "published"
    row = _row(derived, "paper_model", 1.0)
    assert row["constants_used"] == "derived"
    assert row["cp_run_nms_per_rad"] == round(row["cp_nms_per_rad"], 4)
    comparison = pd.read_csv(tmp_path / "r-derived" / "comparison.csv")
    assert set(comparison["constants_used"]) == {"derived"}
    page = html.unescape((tmp_path / "r-published" / "index.html").read_text(encoding="utf-8"))
    assert ("paper_model: the constant-damping runs used Table I's published constants "
            "(η = 1: cp 1.6, cm 0.9).") in page
    page = html.unescape((tmp_path / "r-derived" / "index.html").read_text(encoding="utf-8"))
    assert "paper_model: the constant-damping runs used the constants derived from its own" in page


def test_without_hyperbolic_runs_the_columns_are_there_and_empty(tmp_path: Path) -> None:
    constant_only = tuple(c for c in CONDITIONS if c.profile != "hyperbolic")
    dataset = write_dataset(tmp_path / "d", conditions=constant_only)
    make_report([dataset], tmp_path / "r", n_boot=20, figures=False, html=True)
    constants = pd.read_csv(tmp_path / "r" / "constants.csv")
    assert list(constants.columns) == [*metrics.CONSTANTS_COLUMNS, *USED_COLUMNS]
    assert constants.empty
