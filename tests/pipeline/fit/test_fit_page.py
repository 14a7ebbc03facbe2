"""The fit page says what each figure is, shows every profile, and prints scipy's message
without its markup (a short fit of two logs of the shipped campaign, one per profile)."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

import rigtwin
from rigtwin.pipeline.fit.evaluator import start_pool
from rigtwin.pipeline.fit.page import (
    _adequacy_html,
    _criteria_note,
    _plain,
    _spanned,
    write_fit_page,
)

CAMPAIGN = Path(__file__).resolve().parents[3] / "data" / "campaign" / "campaign.toml"


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> str:
    base = tmp_path_factory.mktemp("fitpage")
    rigtwin.ingest(CAMPAIGN, base / "ds", logs=["logs/h_eta0.5", "logs/cm_eta0.5.mcap"])
    fit = rigtwin.identify(base / "ds", params=("kr",), nuisance=(), holdout=0.0, max_nfev=1,
                           workers=1, out=base / "fit")
    text = (base / "fit" / "index.html").read_text(encoding="utf-8")
    assert _plain(fit.message) in text
    return text


def test_captions_say_what_each_figure_is(page: str) -> None:
    captions = re.findall(r"<figcaption>(.*?)</figcaption>", page, re.S)
    assert captions
    assert not [c for c in captions if re.fullmatch(r"fit_\w+", c.strip())]
    signals = [c for c in captions if "collision" in c and "identified parameters" in c]
    assert len(signals) == 2
    assert any("residual" in c and "noise level" in c for c in captions)


def test_examples_cover_every_profile(page: str) -> None:
    captions = " ".join(re.findall(r"<figcaption>(.*?)</figcaption>", page, re.S))
    assert "(hyperbolic, η = 0.5)" in captions
    assert "(medium_constant, η = 0.5, c = " in captions


def test_status_line_has_no_backticks(page: str) -> None:
    assert _plain("`ftol` termination condition is satisfied.") == (
        "ftol termination condition is satisfied.")
    assert "`" not in page


def test_figures_drawn_by_pool_workers_are_the_ones_drawn_here(tmp_path: Path) -> None:
    """The page's figures drawn in a local pool's worker processes are byte for byte those
    drawn in the command's process, and the page embeds the same images."""
    rigtwin.ingest(CAMPAIGN, tmp_path / "ds", logs=["logs/h_eta0.5"])
    fit = rigtwin.identify(tmp_path / "ds", params=("kr",), nuisance=(), holdout=0.0,
                           max_nfev=1, workers=1, structure="viscous,coulomb")
    here = write_fit_page(fit, tmp_path / "here")
    pool = start_pool(2)
    assert pool is not None
    try:
        there = write_fit_page(fit, tmp_path / "pool", executor=pool)
    finally:
        pool.shutdown()
    names = sorted(p.name for p in (tmp_path / "here" / "figures").iterdir())
    assert "fit_structures.png" in names
    assert "fit_phases.png" in names
    assert names == sorted(p.name for p in (tmp_path / "pool" / "figures").iterdir())
    for name in names:
        assert (tmp_path / "here" / "figures" / name).read_bytes() == (
            tmp_path / "pool" / "figures" / name).read_bytes(), name
    assert here.read_text(encoding="utf-8") == there.read_text(encoding="utf-8")


def _structures(aic: dict[str, float], bic: dict[str, float], selected: str,
                n_held_out: int) -> Any:
    """What :func:`_criteria_note` reads of a fit that compared structures."""
    return SimpleNamespace(
        selected=selected, selection={"n_held_out": n_held_out},
        structures={name: {"criterion": {"aic": aic[name], "bic": bic[name],
                                          "n_residuals": 228456.0}} for name in aic})


def test_where_bic_disagrees_the_page_says_why_held_out_scores_choose() -> None:
    fit = _structures({"viscous": 3.0e6, "coulomb": 1.657e6, "full": 1.619e6},
                      {"viscous": 3.0e6, "coulomb": 1657283.0, "full": 1619468.0},
                      selected="coulomb", n_held_out=24)
    text = re.sub(r"<[^>]+>", "", _criteria_note(fit))
    assert text.startswith("Why the held-out scores, not AIC/BIC, choose the structure. AIC "
                           "and BIC favour full (by 38 000 and 37 815) over the selected coulomb.")
    assert "228 456 samples" in text
    assert "the 24 held-out collisions" in text
    agree = _structures({"viscous": 3.0, "coulomb": 1.0}, {"viscous": 3.0, "coulomb": 1.0},
                        selected="coulomb", n_held_out=24)
    assert _criteria_note(agree) == ""


def test_without_held_out_collisions_the_note_says_the_simplest_is_kept() -> None:
    fit = _structures({"viscous": 3.0, "coulomb": 1.0}, {"viscous": 3.0, "coulomb": 2.0},
                      selected="viscous", n_held_out=0)
    text = re.sub(r"<[^>]+>", "", _criteria_note(fit))
    assert "AIC and BIC favour coulomb (by 2 and 1)" in text
    assert "With no held-out collision (--holdout 0)" in text


def test_the_page_says_when_the_twin_does_not_explain_the_logs() -> None:
    """The verdict first, in plain words, with its evidence and the parameters it affects; the
    parameter table says which intervals were widened and over what; and the structures the
    data cannot choose between."""
    inadequate = SimpleNamespace(
        adequacy={"adequate": False, "affected": ["kr", "cir", "cie"],
                  "reasons": ["the robot at rest is held off the logs"],
                  "interval_rule": "the hull widened by half its width"},
        selection={"undecided_note": "the data cannot choose between coulomb, full"})
    html = _adequacy_html(inadequate)  # type: ignore[arg-type]
    assert "The twin does not explain these logs" in html
    assert "<b>kr, cir, cie</b> may be biased" in html
    assert "<li>the robot at rest is held off the logs</li>" in html
    assert "The data cannot choose between structures:" in html
    adequate = SimpleNamespace(adequacy={"adequate": True, "reasons": [], "affected": []},
                               selection={})
    assert "The twin explains these logs" in _adequacy_html(adequate)  # type: ignore[arg-type]
    widened = _spanned({"ci95_structures": ["coulomb"], "ci95_evidence": ["selected", "loop"]})
    assert "widened (the twin does not explain these logs) over selected, loop" in widened
    assert "widened" not in _spanned({"ci95_structures": ["coulomb", "full"]})
