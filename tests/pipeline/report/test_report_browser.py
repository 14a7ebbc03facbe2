"""The report page in a real headless browser (Debian's chromium): it renders, every figure
loads, and there is no console error, with every network request refused (the page must work
offline).

The browser is installed by ``tests/setup_browser.sh`` (the Makefile/CI calls it; this test also
calls it once if no browser is found). The test is skipped only where no browser can be
installed, and says why.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import struct
import subprocess
from pathlib import Path
from typing import Any

import pytest
from matplotlib.figure import Figure

from rigtwin.pipeline.report.build import make_report
from tests.pages import assert_on_first_screen, clipped, record_figures
from tests.pipeline.report.report_data import CONDITIONS, write_dataset, write_identification

pytestmark = pytest.mark.slow

SETUP = Path(__file__).resolve().parents[1] / "setup_browser.sh"
BROWSER_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-extensions", "--hide-scrollbars", "--enable-logging=stderr", "--v=0",
    "--host-resolver-rules=MAP * ~NOTFOUND",  # offline: any network request fails loudly
    "--virtual-time-budget=10000",  # let the load handlers run before the DOM is dumped
)

# Prepended to a copy of the page: records failed images, script errors and console errors
# into the DOM, where --dump-dom shows them.
PROBE = """<script>
(function () {
  var problems = [];
  window.addEventListener('error', function (e) {
    var t = e.target;
    if (t && t.tagName === 'IMG') { problems.push('image failed: ' + (t.alt || '?')); }
    else { problems.push('script error: ' + e.message); }
  }, true);
  var original = console.error;
  console.error = function () {
    problems.push('console.error: ' + Array.prototype.join.call(arguments, ' '));
    original.apply(console, arguments);
  };
  window.addEventListener('load', function () {
    var images = Array.prototype.slice.call(document.images);
    var broken = images.filter(function (i) { return !i.complete || i.naturalWidth === 0; })
                       .map(function (i) { return i.alt; });
    var out = document.createElement('pre');
    out.id = 'render-check';
    out.textContent = JSON.stringify({
      images: images.length, broken: broken, problems: problems,
      sizes: images.map(function (i) { return [i.naturalWidth, i.naturalHeight]; }),
      tables: document.querySelectorAll('table').length,
      headings: Array.prototype.map.call(document.querySelectorAll('h2'),
                                         function (h) { return h.textContent; }),
      title: document.title,
      identified: (function () {
        var el = document.getElementById('identified');
        if (!el) { return null; }
        return {text: el.textContent, top: el.getBoundingClientRect().top + window.scrollY,
                viewport: window.innerHeight};
      })()
    });
    document.body.appendChild(out);
  });
})();
</script>"""


def _browser() -> str:
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    if SETUP.exists():
        done = subprocess.run(["bash", str(SETUP)], capture_output=True, text=True,
                              timeout=900, check=False)
        for name in ("chromium", "chromium-browser"):
            found = shutil.which(name)
            if found:
                return found
        pytest.skip(f"no headless browser could be installed: {SETUP.name} exited "
                    f"{done.returncode}: {(done.stderr or done.stdout).strip()[-300:]}")
    pytest.skip("no chromium on PATH and no tests/setup_browser.sh to install it")


def _run(browser: str, args: list[str], profile: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "HOME": str(profile)}
    return subprocess.run([browser, *BROWSER_FLAGS, f"--user-data-dir={profile}", *args],
                          capture_output=True, text=True, timeout=180, check=False, env=env)


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("browser")
    hardware = write_dataset(base / "hardware")
    twin = write_dataset(base / "twin", source="twin", scale=1.05)
    identified = write_identification(base / "identify")
    result = make_report([hardware, twin], base / "report", n_boot=100, seed=1,
                         identified=identified)
    assert result.index_html is not None
    return result.out


def _probe(browser: str, page: str, where: Path, profile: Path) -> tuple[dict[str, Any],
                                                                        list[str]]:
    """Render ``page`` (with :data:`PROBE`) from the folder ``where``; return what the probe
    recorded and the browser's console lines."""
    probed = where / "probe.html"  # beside index.html, so relative links resolve alike
    probed.write_text(page.replace("<head>", "<head>" + PROBE, 1), encoding="utf-8")
    done = _run(browser, ["--dump-dom", probed.as_uri()], profile)
    assert done.returncode == 0, done.stderr[-2000:]
    match = re.search(r'<pre id="render-check">(.*?)</pre>', done.stdout, re.S)
    assert match, "the page's load handler never ran: " + done.stderr[-1500:]
    check = json.loads(html.unescape(match.group(1)))
    console = [line for line in done.stderr.splitlines() if "CONSOLE" in line]
    return check, console


def test_probe_catches_broken_images_and_errors(tmp_path: Path) -> None:
    """The checks below are not vacuous: a page with faults is caught by each of them."""
    browser = _browser()
    broken = ("<!DOCTYPE html><html><head><meta charset='utf-8'></head><body>"
              "<img alt='missing' src='figures/nope.png'>"
              "<img alt='garbage' src='data:image/png;base64,AAAA'>"
              "<img alt='remote' src='https://example.invalid/x.png'>"
              "<script>console.error('boom'); undefinedFunction();</script></body></html>")
    check, console = _probe(browser, broken, tmp_path, tmp_path / "profile")
    assert sorted(check["broken"]) == ["garbage", "missing", "remote"]
    assert any("boom" in p for p in check["problems"])
    assert any("undefinedFunction" in p for p in check["problems"])
    assert any("Uncaught ReferenceError" in line for line in console)


def test_page_renders_with_every_figure_and_no_console_error(report_dir: Path,
                                                             tmp_path: Path) -> None:
    browser = _browser()
    page = (report_dir / "index.html").read_text(encoding="utf-8")
    check, console = _probe(browser, page, report_dir, tmp_path / "profile")
    n_figures = len(list((report_dir / "figures").glob("*.png")))
    assert check["images"] == n_figures == 6 + len(CONDITIONS)
    assert check["broken"] == []
    assert all(w > 300 and h > 200 for w, h in check["sizes"])
    assert check["problems"] == []
    assert check["tables"] >= 10
    assert check["title"].startswith("rigtwin report")
    for heading in ("Provenance", "Table I", "Tables II / III", "Table IV", "Figures",
                    "Per condition"):
        assert any(h.startswith(heading) for h in check["headings"]), heading
    assert console == [], console


def test_page_screenshot(report_dir: Path, tmp_path: Path) -> None:
    browser = _browser()
    shot = report_dir / "screenshot.png"
    done = _run(browser, ["--window-size=1400,2600", f"--screenshot={shot}",
                          (report_dir / "index.html").as_uri()], tmp_path / "profile")
    assert done.returncode == 0, done.stderr[-2000:]
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    assert (width, height) == (1400, 2600)
    assert len(data) > 50_000  # a page with text, tables and figures, not a blank canvas
    keep = os.environ.get("RIGTWIN_KEEP_SCREENSHOT")
    if keep:
        shutil.copy(shot, keep)


def test_first_screen_shows_the_identified_values_with_intervals(report_dir: Path,
                                                                 tmp_path: Path) -> None:
    """Above the fold of a 1400 × 900 window: each identified value, its 95 % interval and the
    link to the fit page."""
    browser = _browser()
    page = (report_dir / "index.html").read_text(encoding="utf-8")
    check, _ = _probe(browser, page, report_dir, tmp_path / "profile")
    shown = check["identified"]
    assert shown is not None, "no identified parameters on the page"
    assert shown["top"] < 900, shown
    text = re.sub(r"\s+", " ", shown["text"])
    for value, interval in (("7.912", "[7.801, 8.023]"), ("0.1183", "[0.1102, 0.1264]"),
                            ("0.5214", "[0.5011, 0.5417]")):
        assert value in text, (value, text)
        assert interval in text, (interval, text)
    assert "nominal (manifest)" in text
    assert "the fit page" in text
    assert "not identifiable" in text  # the nuisance entry without an interval


def test_the_verdict_is_on_the_first_screen(report_dir: Path, tmp_path: Path) -> None:
    """Above the fold of a 1400 × 900 window: the verdict on the damping, whole."""
    text = assert_on_first_screen(report_dir / "index.html", "verdict", tmp_path / "profile")
    assert text.startswith("Did the hyperbolic profile lower the peak force, its variability "
                           "and Cvr against the constant profiles? On the hardware:")
    assert "the paper's experiment: a reduction in all" in text
    assert "Read the counts with care" in text


def test_no_figure_of_the_report_clips_a_label_or_legend(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    hardware = write_dataset(tmp_path / "hardware")
    twin = write_dataset(tmp_path / "twin", source="twin", scale=1.05)
    with record_figures(monkeypatch) as seen:
        make_report([hardware, twin], tmp_path / "report", n_boot=20, seed=1)
    assert len(seen) == 6 + len(CONDITIONS)
    assert {name: texts for name, texts in seen.items() if texts} == {}


def test_the_clipping_check_catches_a_legend_off_the_canvas() -> None:
    """Negative control: a legend anchored beside the axes, off a fixed canvas, is caught."""
    fig = Figure(figsize=(4, 3))
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1], label="a label long enough to leave the canvas")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0))
    assert any(text.startswith("legend:") for text in clipped(fig))
    assert "a label long enough to leave the canvas" in clipped(fig)
