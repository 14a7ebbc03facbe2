"""What every page test needs: a headless browser (Debian's chromium, installed by
``tests/setup_browser.sh``), where an element of a page sits on its first screen, and which text
of a figure its canvas cuts off.

The first screen is a 1400 × 900 window. A figure's text is clipped when any part of a text
artist (titles, labels, tick labels, legend entries) or of a legend's box lies outside the
figure's own bounding box, measured with matplotlib's Agg renderer on the figure as it is saved
(:func:`record_figures` collects every figure saved while it is active).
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
    assert found["viewport"][1] == FIRST_SCREEN[1], found["viewport"]
    elements: dict[str, dict[str, Any]] = found["elements"]
    return elements


def assert_on_first_screen(page: Path, element: str, profile: Path) -> str:
    """Assert that the element ``element`` (an id) of ``page`` ends within the first screen;
    return its text, whitespace collapsed."""
    elements = placed(page, profile)
    assert element in elements, f"{page}: no element with id {element!r}"
    box = elements[element]
    assert box["bottom"] <= FIRST_SCREEN[1], (element, box["top"], box["bottom"])
    return " ".join(box["text"].split())


def clipped(fig: Figure) -> list[str]:
    """The texts and legends of ``fig`` that its canvas cuts off (any part outside the
    figure's bounding box, by more than half a pixel), as drawn by Agg."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()  # type: ignore[no-untyped-call]  # also runs the layout engine
    renderer = canvas.get_renderer()  # type: ignore[no-untyped-call]
    frame = fig.bbox
    out = []
    for artist in fig.findobj(lambda a: isinstance(a, Text | Legend)):
        if not artist.get_visible():
            continue
        if isinstance(artist, Text) and not artist.get_text().strip():
            continue
        box = artist.get_window_extent(renderer)
        if (box.x0 < frame.x0 - 0.5 or box.y0 < frame.y0 - 0.5 or box.x1 > frame.x1 + 0.5
                or box.y1 > frame.y1 + 0.5):
            name = artist.get_text() if isinstance(artist, Text) else "legend: " + ", ".join(
                t.get_text() for t in artist.get_texts())
            out.append(name)
    return out


@contextmanager
def record_figures(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, list[str]]]:
    """While active, every figure saved (``Figure.savefig``) is checked with :func:`clipped`
    first; yields ``saved name → clipped texts`` (an empty list for a whole figure)."""
    seen: dict[str, list[str]] = {}
    original = Figure.savefig

    def savefig(self: Figure, fname: Any, *args: Any, **kwargs: Any) -> Any:
        name = Path(str(fname)).name if isinstance(fname, str | os.PathLike) else repr(fname)
        seen[re.sub(r"^\.|\.tmp.*$|-[0-9a-z_]{6,}$", "", name)] = clipped(self)
        return original(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    yield seen
