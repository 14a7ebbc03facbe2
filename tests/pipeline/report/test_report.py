"""rigtwin report: tables on a dataset whose α, β and cvr are known by construction, the
bootstrap intervals, batch reports and their errors, the figures and the page's content."""

from __future__ import annotations

import html
import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rigtwin.pipeline import cli
from rigtwin.pipeline.analysis import metrics
from rigtwin.pipeline.errors import ReportError
from rigtwin.pipeline.report import build as report
from rigtwin.pipeline.report.build import CI_COLUMNS, load_datasets, make_report
from rigtwin.pipeline.storage.dataset import read_logs
from tests.pipeline.report import report_data
from tests.pipeline.report.report_data import (
    CONDITIONS,
    PATTERN,
    Condition,
    expected,
    expected_cvr,
    write_dataset,
    write_identification,
)

N_BOOT = 300


@pytest.fixture(scope="module")
def hardware(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("hw") / "dataset")


@pytest.fixture(scope="module")
def twin(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("tw") / "dataset", source="twin", scale=1.05)


@pytest.fixture(scope="module")
def tables_only(hardware: Path, twin: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("report")
    return make_report([hardware, twin], out, n_boot=N_BOOT, seed=7, figures=False, html=False)


def _rigtwin(argv: list[str]) -> int:
    """``rigtwin ARGV`` through the real CLI."""
    return cli.main(argv)


def test_alpha_beta_and_cvr_as_constructed(tables_only) -> None:
    comparison = tables_only.tables.comparison
    hw = comparison[comparison["source"] == "hardware"]
    for (eta, quantity, statistic), (alpha, beta) in expected().items():
        row = hw[np.isclose(hw["eta"], eta) & (hw["quantity"] == quantity)
                 & (hw["statistic"] == statistic)]
        assert len(row) == 1, (eta, quantity, statistic)
        assert row["alpha_pct"].iloc[0] == pytest.approx(alpha, rel=1e-9, abs=1e-9)
        assert row["beta_pct"].iloc[0] == pytest.approx(beta, rel=1e-9, abs=1e-9)


def test_summary_means_cvr_and_incomplete_left_out(tables_only) -> None:
    summary = tables_only.tables.summary
    trials = tables_only.tables.trials
    hw = summary[summary["source"] == "hardware"]
    for c in CONDITIONS:
        row = hw[(hw["profile"] == c.profile) & np.isclose(hw["eta"], c.eta)].iloc[0]
        assert row["n"] == len(PATTERN)  # the strike cut by the end of the log is left out
        assert row["peak_force_mean"] == pytest.approx(c.force_n, rel=1e-12)
        assert row["peak_displacement_mean"] == pytest.approx(c.displacement_rad, rel=1e-12)
        assert row["peak_velocity_mean"] == pytest.approx(c.velocity_rad_s, rel=1e-12)
        assert row["cvr"] == pytest.approx(expected_cvr(c), rel=1e-9)
    incomplete = trials[~trials["complete"]]
    assert len(incomplete) == 2 * len(CONDITIONS)  # one per log, both datasets
    assert set(trials["source"]) == {"hardware", "twin"}


def test_tables_written_as_csv_and_parquet(tables_only) -> None:
    out = tables_only.out
    for name in ("trials", "summary", "comparison", "constants"):
        csv = pd.read_csv(out / f"{name}.csv")
        parquet = pd.read_parquet(out / f"{name}.parquet")
        assert list(csv.columns) == list(parquet.columns)
        assert len(csv) == len(parquet)
    comparison = pd.read_csv(out / "comparison.csv")
    assert list(comparison.columns[: len(metrics.COMPARISON_COLUMNS)]) == list(
        metrics.COMPARISON_COLUMNS)
    for column in CI_COLUMNS:
        assert column in comparison.columns
    assert list(pd.read_csv(out / "trials.csv").columns) == list(metrics.TRIAL_COLUMNS)
    assert list(pd.read_csv(out / "summary.csv").columns) == list(metrics.SUMMARY_COLUMNS)
    assert not list(out.glob(".*.partial"))


def test_bootstrap_covers_estimate_and_marks_significance(tables_only) -> None:
    comparison = tables_only.tables.comparison
    for ratio in ("alpha", "beta"):
        low, high = comparison[f"{ratio}_ci95_low"], comparison[f"{ratio}_ci95_high"]
        value = comparison[f"{ratio}_pct"]
        finite = np.isfinite(low) & np.isfinite(high)
        assert finite.all()
        assert (low <= value + 1e-9).all()
        assert (value <= high + 1e-9).all()
        assert (comparison[f"{ratio}_significant"] == ((low > 0) | (high < 0))).all()
    # mean peak force: h = 10 N against 12.5 N and 16 N with a 1-2 % spread: clearly real
    row = comparison[(comparison["source"] == "hardware") & (comparison["quantity"]
                                                             == "peak_force")
                     & (comparison["statistic"] == "mean") & np.isclose(comparison["eta"], 0.5)]
    assert row["significant"].iloc[0] == "alpha;beta"
    # mean peak displacement: h equals cp by construction, so beta is not significant
    row = comparison[(comparison["source"] == "hardware")
                     & (comparison["quantity"] == "peak_displacement")
                     & (comparison["statistic"] == "mean") & np.isclose(comparison["eta"], 0.5)]
    assert row["beta_pct"].iloc[0] == pytest.approx(0.0, abs=1e-9)
    assert not row["beta_significant"].iloc[0]


def test_bootstrap_reproducible_with_seed(hardware: Path, tmp_path: Path, tables_only) -> None:
    again = make_report([hardware], tmp_path / "a", n_boot=N_BOOT, seed=7, figures=False,
                        html=False).tables.comparison
    other = make_report([hardware], tmp_path / "b", n_boot=N_BOOT, seed=8, figures=False,
                        html=False).tables.comparison
    first = tables_only.tables.comparison
    first = first[first["source"] == "hardware"].reset_index(drop=True)
    # same seed: identical, even though the first call also had the twin dataset
    pd.testing.assert_frame_equal(first, again)
    assert not np.allclose(first["alpha_ci95_low"], other["alpha_ci95_low"])


def test_no_bootstrap_leaves_intervals_empty(hardware: Path, tmp_path: Path) -> None:
    result = make_report([hardware], tmp_path, n_boot=0, figures=False, html=False)
    comparison = result.tables.comparison
    assert comparison["alpha_ci95_low"].isna().all()
    assert (comparison["significant"] == "").all()


def test_constants_table_i(tables_only) -> None:
    constants = tables_only.tables.constants
    assert set(constants["source"]) == {"hardware", "twin"}
    assert set(constants["eta"]) == {0.5, 1.0}
    row = constants[(constants["source"] == "hardware") & (constants["eta"] == 1.0)].iloc[0]
    assert row["cm_nms_per_rad"] == pytest.approx((row["cp_nms_per_rad"] + 0.2) / 2)
    assert row["paper_cp_nms_per_rad"] == 1.6


def test_missing_dataset_exits_non_zero_with_message(
        hardware: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "nowhere"
    code = _rigtwin(["report", str(hardware), str(missing), "--out", str(tmp_path / "r"),
                     "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert "rigtwin: error:" in err
    assert "nowhere" in err
    assert "not found" in err
    assert not (tmp_path / "r").exists()


def test_no_complete_collision_exits_non_zero(
        tmp_path: Path, hardware: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    short = Condition("hyperbolic", 0.5, 10.0, 0.2, 1.5, 0.5)
    empty_folder = tmp_path / "empty"
    empty_folder.mkdir()
    dataset = tmp_path / "short"
    # only strikes whose window the end of the log cuts: no complete collision
    monkeypatch.setattr(report_data, "PATTERN", np.array([]))
    write_dataset(dataset, campaign="short", conditions=(short,))
    monkeypatch.undo()
    code = _rigtwin(["report", str(hardware), str(dataset), str(empty_folder), "--out",
                     str(tmp_path / "r"), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert f"{dataset}: holds no complete collision" in err
    assert f"{empty_folder}: holds no log" in err  # every problem reported at once
    with pytest.raises(ReportError, match="no complete collision"):
        load_datasets([dataset])


def test_cli_batch_report_with_figures_and_page(
        hardware: Path, twin: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "report"
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)  # progress shows on a terminal
    code = _rigtwin(["report", str(hardware), str(twin), "--out", str(out), "--bootstrap",
                     "200", "--seed", "3"])
    assert code == 0
    captured = capsys.readouterr()
    assert "2 dataset(s) [hardware, twin]" in captured.out
    assert ("rigtwin report: Did the hyperbolic profile lower the peak force, its variability "
            "and Cvr against the constant profiles? On the hardware: ") in captured.out
    assert "figures:" in captured.err  # the progress bar
    names = {p.name for p in (out / "figures").glob("*.png")}
    assert {"fig3_damping_profiles.png", "fig4_6_means.png", "fig5_force_trace.png",
            "fig7_std.png", "fig8_cvr.png", "distributions.png"} <= names
    assert len([n for n in names if n.startswith("overlay_")]) == len(CONDITIONS)
    page = (out / "index.html").read_text(encoding="utf-8")
    assert page.count("<img ") == len(names)
    assert "data:image/png;base64," in page
    for needle in ("Table I", "Tables II / III", "Table IV", "Provenance", "SHA-256",
                   "the twin beside the hardware", "--bootstrap 200", "kr_nm_per_rad"):
        assert needle in page, needle
    digest = next(iter(_inputs_of(hardware)))
    assert digest in page
    assert "http://" not in page
    assert "https://" not in page


def test_pooled_campaigns_are_noted(hardware: Path, tmp_path: Path,
                                    monkeypatch: pytest.MonkeyPatch,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    other = write_dataset(tmp_path / "other", campaign="second", scale=1.1)
    code = _rigtwin(["report", str(hardware), str(other), "--out", str(tmp_path / "r"),
                     "--bootstrap", "20", "--no-figures", "--no-html", "--quiet"])
    assert code == 0
    assert "source 'hardware' pools 2 campaigns (known, second)" in capsys.readouterr().err
    summary = pd.read_csv(tmp_path / "r" / "summary.csv")
    assert set(summary["campaign"]) == {"known;second"}
    assert not (tmp_path / "r" / "index.html").exists()


def _inputs_of(dataset: Path) -> set[str]:
    return {h for r in read_logs(dataset) for h in r.meta.inputs.values()}


def test_page_escapes_text(tmp_path: Path) -> None:
    nasty = "<script>alert(1)</script>"
    dataset = write_dataset(tmp_path / "d", campaign=nasty)
    result = make_report([dataset], tmp_path / "r", n_boot=50, figures=False, html=True)
    page = Path(result.index_html).read_text(encoding="utf-8")
    assert nasty not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page


def test_representative_overlay_traces_align_at_onset(hardware: Path, tmp_path: Path) -> None:
    loaded = load_datasets([hardware])
    tables = report.build_tables(loaded, n_boot=0)
    index = report._record_index(loaded)
    rows = tables.trials[(tables.trials["profile"] == "hyperbolic")
                         & np.isclose(tables.trials["eta"], 0.5)]
    row = report._representative(rows)
    assert row is not None
    assert row["complete"]
    # the median peak force of the pattern (factor 1.0) is collision 2
    assert row["peak_force_n"] == pytest.approx(10.0, rel=1e-12)
    trace = report._trace(row, tables.trials, index[(row["source"], row["campaign"],
                                                     row["log"])])
    at_onset = int(np.argmin(np.abs(trace.t_s)))
    assert trace.t_s[at_onset] == pytest.approx(0.0, abs=1e-9)
    assert trace.t_s[0] == pytest.approx(-report.PRE_ONSET_S, abs=1e-9)
    assert trace.theta_r_rad[at_onset] == 0.0
    assert float(np.max(trace.force_n)) == pytest.approx(10.0, rel=1e-12)
    assert trace.t_s[-1] < 0.5
    assert math.isclose(float(np.max(np.abs(trace.theta_r_rad))), 0.2, rel_tol=1e-12)


def test_sources_an_order_of_magnitude_apart_get_axes_of_their_own() -> None:
    from rigtwin.pipeline.report.figures import source_groups

    rows = pd.DataFrame({"source": ["hardware", "hardware", "paper_model", "twin"],
                         "peak_force_mean": [11.0, 16.0, 480.0, 22.0]})
    assert source_groups(rows, ["peak_force_mean"], ["hardware", "paper_model", "twin"]) == [
        ["hardware"], ["paper_model"], ["twin"]]
    near = rows[rows["source"] != "paper_model"]
    assert source_groups(near, ["peak_force_mean"], ["hardware", "twin"]) == [["hardware", "twin"]]


def test_first_screen_identified_parameters_found_beside_the_dataset(tmp_path: Path) -> None:
    """The layout ``rigtwin demo`` writes (OUT/dataset-hardware, OUT/identify): the page finds
    the identification by itself, shows it before the provenance and links the fit page."""
    dataset = write_dataset(tmp_path / "out" / "dataset-hardware")
    write_identification(tmp_path / "out" / "identify")
    result = make_report([dataset], tmp_path / "out" / "report", n_boot=50, figures=False)
    page = Path(result.index_html).read_text(encoding="utf-8")
    assert page.index("id='summary'") < page.index("id='identified'") < page.index(
        "id='provenance'")
    assert "<b>7.912</b>" in page
    assert "[7.801, 8.023]" in page
    assert "href='../identify/index.html'" in page
    assert "hardware / known: nominal (manifest)" in page


def test_an_identification_in_any_sibling_folder_is_found(tmp_path: Path) -> None:
    """``ds/`` beside ``id/identification.json``: the page shows it without --identified."""
    dataset = write_dataset(tmp_path / "ds")
    write_identification(tmp_path / "id")
    result = make_report([dataset], tmp_path / "report", n_boot=20, figures=False)
    page = Path(result.index_html).read_text(encoding="utf-8")
    assert "id='identified'" in page
    assert "<b>7.912</b>" in page
    assert "No identification given" not in page
    assert result.notes == ()


def test_of_several_identifications_the_one_of_the_dataset_is_shown_and_named(
        tmp_path: Path) -> None:
    """Two sibling identifications: the one fitted to this dataset is shown (though the other
    comes first by name), and a note names both."""
    dataset = write_dataset(tmp_path / "ds")
    other = write_identification(tmp_path / "a-other")
    doc = json.loads(other.read_text(encoding="utf-8"))
    doc["dataset"] = str(tmp_path / "elsewhere")
    doc["parameters"]["kr_nm_per_rad"] = {**doc["parameters"]["kr_nm_per_rad"], "value": 1.234}
    other.write_text(json.dumps(doc), encoding="utf-8")
    mine = write_identification(tmp_path / "b-mine")
    doc = json.loads(mine.read_text(encoding="utf-8"))
    doc["dataset"] = str(dataset)
    mine.write_text(json.dumps(doc), encoding="utf-8")
    assert report.find_identifications([dataset]) == [other, mine]
    result = make_report([dataset], tmp_path / "report", n_boot=20, figures=False)
    page = Path(result.index_html).read_text(encoding="utf-8")
    assert "<b>7.912</b>" in page
    assert "<b>1.234</b>" not in page
    (note,) = result.notes
    assert f"showing {mine}" in note
    assert f"not shown: {other}" in note
    assert html.escape(note, quote=True) in page


def test_first_screen_labels_intervals_widened_across_structures(tmp_path: Path) -> None:
    """An identification that compared structures: the table says its interval spans the
    structures within noise, shows the selected structure's own beside it, and the rule."""
    dataset = write_dataset(tmp_path / "out" / "dataset-hardware")
    path = write_identification(tmp_path / "out" / "identify")
    doc = json.loads(path.read_text(encoding="utf-8"))
    kr = doc["parameters"]["kr_nm_per_rad"]
    doc["parameters"]["kr_nm_per_rad"] = {
        **kr, "ci95": [7.5, 8.1], "ci95_within_structure": kr["ci95"],
        "ci95_structures": ["coulomb", "stribeck"]}
    doc["selection"] = {"interval_rule": "the hull of the candidates' intervals"}
    path.write_text(json.dumps(doc), encoding="utf-8")
    result = make_report([dataset], tmp_path / "out" / "report", n_boot=50, figures=False)
    page = Path(result.index_html).read_text(encoding="utf-8")
    assert "95 % interval (across structures)" in page
    assert "within the selected structure" in page
    assert "[7.500, 8.100]" in page
    assert "[7.801, 8.023]" in page
    assert "coulomb, stribeck" in page
    assert "Intervals across structures: the hull of the candidates&#x27; intervals." in page


def test_no_identification_says_how_to_add_one(hardware: Path, tmp_path: Path) -> None:
    result = make_report([hardware], tmp_path / "r", n_boot=50, figures=False)
    page = Path(result.index_html).read_text(encoding="utf-8")
    assert "id='identified'" not in page
    assert "--identified" in page


def test_a_bad_identified_file_is_an_error_naming_it(hardware: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "identification.json"
    bad.write_text('{"parameters": ', encoding="utf-8")
    code = _rigtwin(["report", str(hardware), "--out", str(tmp_path / "r"), "--identified",
                     str(bad), "--no-figures", "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert f"rigtwin: error: {bad}: cannot read the identification" in err
    assert not (tmp_path / "r").exists()


def test_overlap_notes_are_on_the_page(hardware: Path, tmp_path: Path) -> None:
    result = make_report([hardware, hardware], tmp_path / "r", n_boot=50, figures=False)
    assert result.notes
    page = Path(result.index_html).read_text(encoding="utf-8")
    for note in result.notes:
        assert f"<p class='note'>{html.escape(note, quote=True)}</p>" in page


def test_first_screen_says_when_the_twin_does_not_explain_the_logs(tmp_path: Path) -> None:
    """An identification whose verdict is inadequate: the first screen says so in plain words,
    with the evidence and the parameters it affects; and that the data cannot choose between
    the structures that disagree. An adequate one shows no such warning."""
    dataset = write_dataset(tmp_path / "out" / "dataset-hardware")
    path = write_identification(tmp_path / "out" / "identify")
    doc = json.loads(path.read_text(encoding="utf-8"))
    doc["adequacy"] = {"adequate": False, "affected": ["kr", "cir"],
                       "reasons": ["refitted on disjoint parts of the campaign, kr disagrees"]}
    doc["selection"] = {"undecided_note": "the data cannot choose between coulomb, full"}
    path.write_text(json.dumps(doc), encoding="utf-8")
    result = make_report([dataset], tmp_path / "out" / "report", n_boot=50, figures=False)
    page = Path(result.index_html).read_text(encoding="utf-8")
    first = page[page.index("id='identified'"):page.index("id='provenance'")]
    assert "The twin does not explain these logs." in first
    assert "kr, cir may be biased" in first
    assert "<li>refitted on disjoint parts of the campaign, kr disagrees</li>" in first
    assert "The data cannot choose between structures:" in first
    assert "coulomb, full" in first
    doc["adequacy"] = {"adequate": True, "affected": [], "reasons": []}
    del doc["selection"]
    path.write_text(json.dumps(doc), encoding="utf-8")
    result = make_report([dataset], tmp_path / "out" / "report2", n_boot=50, figures=False)
    page = Path(result.index_html).read_text(encoding="utf-8")
    assert "does not explain" not in page
