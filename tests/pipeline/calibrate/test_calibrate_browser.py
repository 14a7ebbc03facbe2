"""The calibration page in a real headless browser: its verdict and what it did not achieve are
on the first screen, before calibrated.toml is offered, and no figure clips a label or legend
(a calibration of Model 1 to its own statistics, which runs in seconds)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rigtwin.pipeline.calibrate.runner import run_calibration
from rigtwin.pipeline.calibrate.space import parse_params
from rigtwin.pipeline.calibrate.targets import parse_targets
from rigtwin.pipeline.sweep.executors import InProcess
from tests.pages import assert_on_first_screen, placed, record_figures
from tests.pipeline.calibrate.test_calibrate import SETTINGS, SPEC, truth_targets

pytestmark = pytest.mark.slow

SAVED: dict[str, list[str]] = {}


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("calibrate-browser")
    truth = truth_targets(base)
    targets = parse_targets(truth.read_text(encoding="utf-8"), truth)
    with pytest.MonkeyPatch.context() as patch, record_figures(patch) as seen:
        outcome = run_calibration(targets, parse_params(SPEC), SETTINGS, base / "C",
                                  executor=InProcess(), budget=20, restarts=2, polish=1,
                                  bootstrap_replicates=2, progress=False)
        SAVED.update(seen)
    assert outcome.page is not None
    return outcome.page


def test_the_verdict_and_the_caveats_come_first(page: Path, tmp_path: Path) -> None:
    text = assert_on_first_screen(page, "verdict", tmp_path / "profile")
    assert "targets met; objective (mean squared residual, in bands)" in text
    where = placed(page, tmp_path / "profile")
    assert "caveats" in where, "kc, which no target sees, is not identifiable: a caveat"
    assert where["caveats"]["top"] < where[""]["bottom"]  # it starts on the first screen
    assert "not identifiable" in where["caveats"]["text"]
    html = page.read_text(encoding="utf-8")
    assert html.index("id='caveats'") < html.index("href='calibrated.toml'")


def test_no_figure_clips_a_label_or_legend(page: Path) -> None:
    assert len(SAVED) == 4
    assert {name: texts for name, texts in SAVED.items() if texts} == {}
