"""The sweep's page is readable: tick labels do not run into each other and the page fits a
1400 px screen (a real headless chromium). Slow: a real sweep, every figure drawn."""

from __future__ import annotations

import html
import itertools
import json
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

from rigtwin.pipeline.sweep.evaluate import SweepConfig
from rigtwin.pipeline.sweep.executors import InProcess
from rigtwin.pipeline.sweep.grid import parse_grid
from rigtwin.pipeline.sweep.page import draw_figures
from rigtwin.pipeline.sweep.runner import SweepOutcome, run_sweep
from rigtwin.twin.params import RigParams
from tests.pages import assert_on_first_screen, record_figures

# three swept parameters: the widest tables; a 400 N cell: Model 1's constants exceed it at
# large η and cmax, its hyperbolic profile (≈ 270 N) does not
GRID = "eta=0:2:3,cmax=2:8:3,c0=0.1:0.2:2"
CONFIG = SweepConfig(model="paper", strikes=4, seed=5, paper_dt_s=2e-3, common_strikes=True,
                     rig=RigParams(load_cell_range_n=400.0))


pytestmark = pytest.mark.slow


SAVED: dict[str, list[str]] = {}
"""Every figure the sweep below saved → the texts its canvas cut off."""


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> SweepOutcome:
    out = tmp_path_factory.mktemp("sweep-page")
    with pytest.MonkeyPatch.context() as patch, record_figures(patch) as seen:
        outcome = run_sweep(parse_grid(GRID), CONFIG, out, executor=InProcess(),
                            progress=False, n_boot=300)
        SAVED.update(seen)
    assert outcome.page is not None
    return outcome


def test_the_verdict_is_on_the_first_screen(sweep: SweepOutcome, tmp_path: Path) -> None:
    assert sweep.page is not None
    text = assert_on_first_screen(sweep.page, "verdict", tmp_path / "profile")
    assert text.startswith("argmin Cvr (paper eq. 9) over the ")
    assert "95 % CI" in text


def test_no_figure_clips_a_label_or_legend(sweep: SweepOutcome) -> None:
    assert len(SAVED) == 7
    assert {name: texts for name, texts in SAVED.items() if texts} == {}


def test_the_sweep_has_feasible_and_infeasible_designs(sweep: SweepOutcome) -> None:
    assert 0 < sweep.analysis.n_feasible < sweep.analysis.n_designs == 18


def _labels(ax: Axes, which: str) -> list[Bbox]:
    renderer = ax.figure.canvas.get_renderer()  # type: ignore[union-attr]
    axis = ax.xaxis if which == "x" else ax.yaxis
    return [t.get_window_extent(renderer) for t in axis.get_ticklabels()
            if t.get_visible() and t.get_text()]


def _unreadable(fig: Figure) -> list[str]:
    """The axes of ``fig`` whose tick labels overlap, or that lack an axis label."""
    FigureCanvasAgg(fig).draw()
    problems = []
    for i, ax in enumerate(fig.axes):
        for which in ("x", "y"):
            if any(a.overlaps(b) for a, b in itertools.combinations(_labels(ax, which), 2)):
                problems.append(f"axes {i}: {which} tick labels overlap")
        if ax.get_label() != "<colorbar>" and not (ax.get_xlabel() and ax.get_ylabel()):
            problems.append(f"axes {i}: no axis label")
    return problems


def test_the_check_catches_crowded_ticks() -> None:
    fig = Figure(figsize=(3, 2))
    ax = fig.subplots()
    ax.set_xticks(range(30), [f"{265.7957 + 1e-4 * i:.4f}" for i in range(30)])
    assert _unreadable(fig) == ["axes 0: x tick labels overlap", "axes 0: no axis label"]


def test_tick_labels_do_not_overlap(sweep: SweepOutcome) -> None:
    figures = draw_figures(sweep.analysis, sweep.spec)
    assert len(figures) == 1 + 3 + 3  # Pareto, a heat map per pair, curves per parameter
    for name, fig, _ in figures:
        assert _unreadable(fig) == [], name


def _chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    pytest.skip("no chromium on PATH (tests/setup_browser.sh installs it)")


# records the page's width against the window's once it has loaded; --dump-dom shows it
PROBE = """<script>
window.addEventListener('load', function () {
  var out = document.createElement('pre');
  out.id = 'fit-check';
  out.textContent = JSON.stringify({
    window: window.innerWidth,
    page: document.documentElement.scrollWidth,
    images: Array.prototype.map.call(document.images, function (i) {
      return [i.naturalWidth, i.getBoundingClientRect().right]; })
  });
  document.body.appendChild(out);
});
</script>"""


def _fit(browser: str, page: Path, tmp_path: Path) -> dict[str, Any]:
    """What :data:`PROBE` records of ``page`` in a 1400 px wide window."""
    done = subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         "--window-size=1400,1000", "--virtual-time-budget=10000",
         f"--user-data-dir={tmp_path / 'profile'}", "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=180, check=False,
        env={"HOME": str(tmp_path)})
    assert done.returncode == 0, done.stderr[-2000:]
    found = re.search(r'<pre id="fit-check">(.*?)</pre>', done.stdout, re.S)
    assert found, done.stderr[-1500:]
    check: dict[str, Any] = json.loads(html.unescape(found.group(1)))
    return check


def test_the_fit_check_catches_a_wide_page(tmp_path: Path) -> None:
    page = tmp_path / "wide.html"
    page.write_text("<!doctype html><html><head></head><body><table style='width:2400px'>"
                    "<tr><td>wide</td></tr></table></body></html>".replace(
                        "<head>", "<head>" + PROBE, 1))
    check = _fit(_chromium(), page, tmp_path)
    assert check["page"] > check["window"] == 1400


def test_the_page_fits_a_1400_px_screen(sweep: SweepOutcome, tmp_path: Path) -> None:
    browser = _chromium()
    assert sweep.page is not None
    probed = sweep.page.with_name("fit-probe.html")  # beside index.html: figures/ resolves
    probed.write_text(sweep.page.read_text().replace("<head>", "<head>" + PROBE, 1))
    check = _fit(browser, probed, tmp_path)
    assert check["window"] == 1400
    assert check["page"] <= check["window"], "the page scrolls sideways"
    assert len(check["images"]) == 7
    for natural, right in check["images"]:
        assert natural > 0, "a figure did not load"
        assert right <= check["window"]
