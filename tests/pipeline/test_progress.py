"""The one progress display: drawn on a terminal only, never when asked to be quiet."""

from __future__ import annotations

import sys

import pytest

from rigtwin.pipeline.progress import progress_bar


@pytest.mark.parametrize(("terminal", "show", "drawn"), [
    (True, True, True), (True, False, False), (False, True, False), (False, False, False)])
def test_drawn_only_on_a_terminal_unless_quiet(
        terminal: bool, show: bool, drawn: bool, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(sys.stderr, "isatty", lambda: terminal)
    with progress_bar(total=3, desc="counting", unit="step", show=show) as bar:
        for _ in range(3):
            bar.update()  # a bar that is not drawn takes the calls all the same
            bar.set_postfix(step="x", refresh=False)
    err = capsys.readouterr().err
    assert ("counting" in err) == drawn


def test_wraps_an_iterable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)
    assert list(progress_bar([1, 2, 3], desc="x", unit="item", show=True)) == [1, 2, 3]
