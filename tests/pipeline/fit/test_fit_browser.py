"""The fit page and the replay page in a real headless browser: each one's verdict is on its
first screen, and no figure drawn for them clips a label or a legend (a short fit of two logs of
the shipped campaign, two structures, one worker so that every figure is drawn here)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import rigtwin
from tests.pages import assert_on_first_screen, record_figures

pytestmark = pytest.mark.slow

CAMPAIGN = Path(__file__).resolve().parents[3] / "data" / "campaign" / "campaign.toml"


@pytest.fixture(scope="module")
def pages(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    base = tmp_path_factory.mktemp("fit-browser")
    rigtwin.ingest(CAMPAIGN, base / "ds", logs=["logs/h_eta0.5", "logs/cm_eta0.5.mcap"])
    with pytest.MonkeyPatch.context() as patch, record_figures(patch) as seen:
        fit = rigtwin.identify(base / "ds", params=("kr",), nuisance=(), holdout=0.3,
                               structure="viscous,coulomb", max_nfev=2, workers=1,
                               out=base / "fit")
        fit_figures = dict(seen)
        seen.clear()
        rigtwin.replay(base / "ds", "logs/h_eta0.5", base / "replay", collision=2)
        replay_figures = dict(seen)
    return {"fit": base / "fit" / "index.html", "replay": base / "replay" / "index.html",
            "result": fit, "fit_figures": fit_figures, "replay_figures": replay_figures}


def test_the_fit_pages_verdict_is_on_its_first_screen(pages: dict[str, Any],
                                                      tmp_path: Path) -> None:
    text = assert_on_first_screen(pages["fit"], "verdict", tmp_path / "profile")
    status = "converged" if pages["result"].converged else "NOT converged"
    assert text.startswith(status)
    assert f"Selected structure: {pages['result'].selected}" in text


def test_the_replay_pages_verdict_is_on_its_first_screen(pages: dict[str, Any],
                                                         tmp_path: Path) -> None:
    text = assert_on_first_screen(pages["replay"], "verdict", tmp_path / "profile")
    assert text.startswith("The twin model replayed collision 2 of logs/h_eta0.5 "
                           "(hyperbolic, η = 0.5) with the log's nominal parameters")
    assert "peak force" in text
    assert "NRMSE of F" in text


def test_no_figure_of_the_fit_or_the_replay_clips_a_label_or_legend(
        pages: dict[str, Any]) -> None:
    assert len(pages["fit_figures"]) >= 5  # trace, structures, phases, signals, residuals
    assert {n: t for n, t in pages["fit_figures"].items() if t} == {}
    assert len(pages["replay_figures"]) == 2  # the span and the collision
    assert {n: t for n, t in pages["replay_figures"].items() if t} == {}
