"""What every page test needs: a headless browser (Debian's chromium, installed by
``tests/setup_browser.sh``), where an element of a page sits on its first screen, and which text
of a figure its canvas cuts off.

The first screen is the view of a 1400 × 900 window (its height as the browser reports it). A
figure's text is clipped when any part of a text artist that is drawn (titles, labels, tick
labels, legend entries) or of a legend's box lies outside the figure's own bounding box,
measured with matplotlib's Agg renderer on the figure as it is saved (:func:`record_figures`
collects every figure saved while it is active).
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.text import Text

SETUP = Path(__file__).resolve().parent / "setup_browser.sh"
FIRST_SCREEN = (1400, 900)
BROWSER_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-extensions", "--hide-scrollbars", "--enable-logging=stderr", "--v=0",
    "--host-resolver-rules=MAP * ~NOTFOUND",  # offline: any network request fails loudly
    "--virtual-time-budget=10000",  # let the load handlers run before the DOM is dumped
)

# Records, once the page has loaded, where each element named by id sits and what it says.
_PLACES = """<script>
window.addEventListener('load', function () {
  var out = document.createElement('pre');
  out.id = 'placed';
  var found = {};
  Array.prototype.forEach.call(document.querySelectorAll('[id]'), function (el) {
    var box = el.getBoundingClientRect();
    found[el.id] = {top: box.top + window.scrollY, bottom: box.bottom + window.scrollY,
                    text: el.textContent};
  });
  out.textContent = JSON.stringify({viewport: [window.innerWidth, window.innerHeight],
                                    elements: found});
  document.body.appendChild(out);
});
</script>"""


def browser() -> str:
    """The chromium binary, installed by :data:`SETUP` when missing; skips (saying why) only
    where none can be installed."""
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


def run_browser(args: list[str], profile: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "HOME": str(profile)}
    return subprocess.run([browser(), *BROWSER_FLAGS, f"--user-data-dir={profile}",
                           f"--window-size={FIRST_SCREEN[0]},{FIRST_SCREEN[1]}", *args],
                          capture_output=True, text=True, timeout=180, check=False, env=env)


def placed(page: Path, profile: Path) -> dict[str, dict[str, Any]]:
    """Every element with an id on ``page`` as laid out in a :data:`FIRST_SCREEN` window: its
    top and bottom [px from the page's top] and its text."""
    probed = page.with_name(f"placed-{page.name}")  # beside it, so relative links resolve
    text = page.read_text(encoding="utf-8")
    probed.write_text(text.replace("<head>", "<head>" + _PLACES, 1), encoding="utf-8")
    try:
        done = run_browser(["--dump-dom", probed.as_uri()], profile)
    finally:
        probed.unlink()
    assert done.returncode == 0, done.stderr[-2000:]
    match = re.search(r'<pre id="placed">(.*?)</pre>', done.stdout, re.S)
    assert match, "the page's load handler never ran: " + done.stderr[-1500:]
    found = json.loads(html.unescape(match.group(1)))
    height = int(found["viewport"][1])
    assert 0 < height <= FIRST_SCREEN[1], found["viewport"]
    elements: dict[str, dict[str, Any]] = found["elements"]
    return {**elements, "": {"top": 0, "bottom": height, "text": ""}}


def assert_on_first_screen(page: Path, element: str, profile: Path) -> str:
    """Assert that the element ``element`` (an id) of ``page`` ends within the first screen
    (the height of the page's view in a :data:`FIRST_SCREEN` window, the browser's own frame
    taken off); return its text, whitespace collapsed."""
    elements = placed(page, profile)
    assert element in elements, f"{page}: no element with id {element!r}"
    box, screen = elements[element], elements[""]["bottom"]
    assert box["bottom"] <= screen, (element, box["top"], box["bottom"], screen)
    return " ".join(box["text"].split())


def clipped(fig: Figure) -> list[str]:
    """The texts and legends of ``fig`` that its canvas cuts off (any part outside the
    figure's bounding box, by more than half a pixel), of those Agg actually draws (tick labels
    outside the view limits are not drawn, so not counted)."""
    drawn: list[tuple[str, Any]] = []
    text_draw, legend_draw = Text.draw, Legend.draw

    def draw_text(self: Text, renderer: Any) -> None:
        text_draw(self, renderer)
        if self.get_visible() and self.get_text().strip():
            drawn.append((self.get_text(), self.get_window_extent(renderer)))

    def draw_legend(self: Legend, renderer: Any) -> None:
        legend_draw(self, renderer)
        if self.get_visible():
            drawn.append(("legend: " + ", ".join(t.get_text() for t in self.get_texts()),
                          self.get_window_extent(renderer)))

    Text.draw, Legend.draw = draw_text, draw_legend  # type: ignore[method-assign]
    try:
        FigureCanvasAgg(fig).draw()  # type: ignore[no-untyped-call]  # runs the layout too
    finally:
        Text.draw, Legend.draw = text_draw, legend_draw  # type: ignore[method-assign]
    frame = fig.bbox
    return [name for name, box in drawn
            if box.x0 < frame.x0 - 0.5 or box.y0 < frame.y0 - 0.5 or box.x1 > frame.x1 + 0.5
            or box.y1 > frame.y1 + 0.5]


@contextmanager
def record_figures(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, list[str]]]:
    """While active, every figure saved (``Figure.savefig``) is checked with :func:`clipped`
    first; yields ``saved name → clipped texts`` (an empty list for a whole figure)."""
    seen: dict[str, list[str]] = {}
    original = Figure.savefig

    def savefig(self: Figure, fname: Any, *args: Any, **kwargs: Any) -> Any:
        name = Path(str(fname)).name if isinstance(fname, str | os.PathLike) else repr(fname)
        seen[name.split(".png")[0] + ".png" if ".png" in name else name] = clipped(self)
        return original(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    yield seen
