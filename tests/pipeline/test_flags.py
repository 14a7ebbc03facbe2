"""One spelling per concept across commands; the old spellings still work, with a note."""

from __future__ import annotations

import argparse
from collections.abc import Callable

import pytest

from rigtwin.pipeline.ingest.cli import configure as configure_ingest
from rigtwin.pipeline.simulation.cli import configure as configure_simulate
from rigtwin.pipeline.sweep.cli import configure as configure_sweep

Configure = Callable[[argparse.ArgumentParser], None]

SWEEP = ["--grid", "eta=0.5", "--out", "o"]
CASES = [
    (configure_simulate, ["--cycles", "4", "--dataset", "d"], "--cycles", "--collisions",
     "collisions", 4),
    (configure_simulate, ["--jobs", "3", "--dataset", "d"], "--jobs", "--workers", "workers", 3),
    (configure_sweep, [*SWEEP, "--strikes", "7"], "--strikes", "--collisions", "collisions", 7),
    (configure_sweep, [*SWEEP, "--independent-strikes"], "--independent-strikes",
     "--independent", "independent", True),
    (configure_ingest, ["m.toml", "--dataset", "d", "--no-progress"], "--no-progress", "--quiet",
     "quiet", True),
]


@pytest.mark.parametrize(("configure", "argv", "old", "new", "dest", "value"), CASES)
def test_an_old_spelling_sets_the_new_flag_and_says_so(
        configure: Configure, argv: list[str], old: str, new: str, dest: str, value: object,
        capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    configure(parser)
    args = parser.parse_args(argv)
    assert getattr(args, dest) == value
    assert f"{old} is deprecated; use {new}" in capsys.readouterr().err


@pytest.mark.parametrize(("configure", "argv", "old", "new", "dest", "value"), CASES)
def test_the_new_spelling_is_silent_and_the_old_one_hidden(
        configure: Configure, argv: list[str], old: str, new: str, dest: str, value: object,
        capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    configure(parser)
    args = parser.parse_args([new if a == old else a for a in argv])
    assert getattr(args, dest) == value
    assert capsys.readouterr().err == ""
    text = parser.format_help()
    assert new in text
    assert old not in text


def test_the_old_spelling_keeps_the_new_flags_checks() -> None:
    parser = argparse.ArgumentParser()
    configure_simulate(parser)
    with pytest.raises(SystemExit):
        parser.parse_args(["--cycles", "0", "--dataset", "d"])  # --collisions must be >= 1
