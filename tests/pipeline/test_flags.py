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


def _options() -> dict[str, dict[str, argparse.Action]]:
    """Every command's arguments: command → option string (or positional dest) → action."""
    from rigtwin.pipeline.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out: dict[str, dict[str, argparse.Action]] = {}
    for name, command in sub.choices.items():
        mine: dict[str, argparse.Action] = {}
        for action in command._actions:
            if action.help == argparse.SUPPRESS:
                continue
            for key in action.option_strings or [action.dest]:
                mine[key] = action
        out[name] = mine
    return out


FOLDERS = {"--out": "DIR", "--dataset": "DIR"}
"""Flags whose value is a folder in every command that has them (plan's --out is a file)."""


def test_every_flag_has_one_metavariable_across_commands() -> None:
    """A flag taking the same kind of value is spelt the same in every command; --params takes
    names in identify and demo, a spec in calibrate and a file in replay, so it is left out."""
    seen: dict[str, dict[str, list[str]]] = {}
    for name, actions in _options().items():
        for key, action in actions.items():
            if not key.startswith("--") or action.nargs == 0 or action.choices is not None:
                continue
            if key in ("--params", "--help") or (name == "plan" and key == "--out"):
                continue
            metavar = str(action.metavar)
            seen.setdefault(key, {}).setdefault(metavar, []).append(name)
    mixed = {key: spellings for key, spellings in seen.items() if len(spellings) > 1}
    assert mixed == {}
    for key, metavar in FOLDERS.items():
        assert set(seen[key]) == {metavar}, (key, seen[key])
    assert set(seen["--campaign"]) == {"MANIFEST"}


def test_positional_datasets_and_manifests_are_spelt_alike() -> None:
    options = _options()
    for name in ("identify", "plan", "replay"):
        assert options[name]["dataset"].metavar == "DATASET", name
    assert options["report"]["datasets"].metavar == "DATASET"
    assert options["ingest"]["manifest"].metavar == "MANIFEST"


def test_workers_has_one_default_across_commands() -> None:
    from rigtwin.pipeline.flags import DEFAULT_WORKERS

    defaults = {name: actions["--workers"].default for name, actions in _options().items()
                if "--workers" in actions}
    assert set(defaults) >= {"calibrate", "demo", "identify", "simulate", "sweep"}
    assert set(defaults.values()) == {DEFAULT_WORKERS}
