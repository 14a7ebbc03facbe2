"""A command run again into a folder holding its earlier run, killed with SIGKILL at any step,
leaves that folder whole: the earlier run's outputs or the new run's, never a mix (a new
``sweep.json`` beside an old ``optimum.json``, a new ``identified.toml`` beside an old page).
A sweep with other settings needs ``--replace``, and what it replaces leaves nothing stale; an
interrupted sweep of the same settings resumes."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from rigtwin.pipeline.storage.atomic import FOLDER_PAUSE_POINTS
from tests.faults.conftest import REPOSITORY, child_env, kill_at, rigtwin_cmd
from tests.pipeline.emulated_logs import emulate_dataset

GRIDS = ("eta=0:1.5:4", "eta=0.25:1.25:3")
"""An earlier sweep's grid and a new one (2 and 2 chunks of 2 designs, then 1)."""


def _sweep(out: Path, grid: str, *extra: str) -> list[str]:
    return rigtwin_cmd("sweep", "--grid", grid, "--collisions", "3", "--model", "paper",
                       "--workers", "1", "--chunk-size", "2", "--out", str(out), "--quiet",
                       *extra)


def _run(cmd: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=REPOSITORY, env=child_env(), capture_output=True, text=True,
                          check=False)


def sweep_state(out: Path) -> str | None:
    """The grid the folder's outputs all describe, or ``None`` when they disagree (a mixed
    folder): ``sweep.json``, the chunk files, ``designs.csv``, ``optimum.json`` and the page."""
    info = json.loads((out / "sweep.json").read_text())
    chunks = sorted(p.stem.removeprefix("chunk-") for p in (out / "results").glob("*.parquet"))
    designs = pd.read_csv(out / "designs.csv")
    results = pd.read_parquet(out / "results")
    optimum = json.loads((out / "optimum.json").read_text())
    page = (out / "index.html").read_text()
    marker = json.loads((out / ".rigtwin-output").read_text())
    agree = (chunks == sorted(info["chunk_keys"]) and len(designs) == info["candidates"]
             and results["candidate"].nunique() == info["candidates"]
             and not results.duplicated(["candidate", "profile"]).any()
             and optimum["n_designs"] == info["candidates"] and info["grid"] in page
             and marker["settings"] == info["grid"])
    return str(info["grid"]) if agree else None


@pytest.mark.slow
def test_another_grid_needs_replace_and_leaves_nothing_stale(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    assert _run(_sweep(out, GRIDS[0])).returncode == 0
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    refused = _run(_sweep(out, GRIDS[1]))
    assert refused.returncode == 2, refused.stderr
    assert f"{out}: holds the results of an earlier rigtwin sweep with other settings " \
           f"({GRIDS[0]})" in refused.stderr
    assert "add --replace" in refused.stderr
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before

    assert _run(_sweep(out, GRIDS[1], "--replace")).returncode == 0
    assert sweep_state(out) == GRIDS[1]
    assert len(pd.read_parquet(out / "results")["candidate"].unique()) == 3  # no old chunk
    assert not (out / ".rigtwin-work").exists()


@pytest.mark.slow
@pytest.mark.parametrize("point", ["before-rename", *FOLDER_PAUSE_POINTS])
def test_kill_9_of_a_sweep_over_an_earlier_one_leaves_one_of_them_whole(
        tmp_path: Path, point: str) -> None:
    out = tmp_path / "sweep"
    assert _run(_sweep(out, GRIDS[0])).returncode == 0
    kill_at(_sweep(out, GRIDS[1], "--replace"), point)
    expected = GRIDS[1] if point == "folder-swapped" else GRIDS[0]
    assert sweep_state(out) == expected, f"killed at {point!r}: a mixed folder"
    assert not [p for p in out.rglob("*") if p.name.endswith(".partial")
                and ".rigtwin-work" not in p.parts]

    done = _run(_sweep(out, GRIDS[1], "--replace"))
    assert done.returncode == 0, done.stderr
    assert sweep_state(out) == GRIDS[1]
    assert [p.name for p in tmp_path.iterdir()] == ["sweep"]  # no staging folder left


@pytest.mark.slow
def test_an_interrupted_sweep_resumes_with_the_same_settings(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    kill_at(_sweep(out, GRIDS[0]), "after-rename")  # the folder's marker is written
    kill_at(_sweep(out, GRIDS[0]), "after-rename")  # then its first chunk
    assert not (out / "sweep.json").exists()  # nothing published yet
    done = _run(_sweep(out, GRIDS[0]))
    assert done.returncode == 0, done.stderr
    assert "1 of 2 chunks computed" in done.stdout
    assert sweep_state(out) == GRIDS[0]


IDENTIFY_OUTPUTS = ("identification.json", "identified.toml", "index.html")


def _identify(dataset: Path, out: Path) -> list[str]:
    return rigtwin_cmd("identify", str(dataset), "--out", str(out), "--structure", "viscous",
                       "--params", "kr", "--nuisance", "none", "--max-nfev", "2",
                       "--workers", "1", "--quiet")


def identify_state(out: Path) -> str | None:
    """The dataset every output of the fit folder describes, or ``None`` when they disagree."""
    doc = json.loads((out / "identification.json").read_text())
    dataset = str(doc["dataset"])
    toml = (out / "identified.toml").read_text()
    page = (out / "index.html").read_text()
    figures = sorted(p.name for p in (out / "figures").iterdir())
    agree = dataset in toml and dataset in page and all(f in page for f in figures)
    return dataset if agree else None


@pytest.mark.slow
@pytest.mark.parametrize("point", ["before-rename", *FOLDER_PAUSE_POINTS])
def test_kill_9_of_identify_over_an_earlier_fit_leaves_one_of_them_whole(
        tmp_path: Path, point: str) -> None:
    first, second = tmp_path / "first", tmp_path / "second"
    emulate_dataset(first, conditions=(("hyperbolic", 1.0, None),), n_collisions=4, seed=2)
    emulate_dataset(second, conditions=(("hyperbolic", 0.5, None),), n_collisions=4, seed=3)
    out = tmp_path / "fit"
    assert _run(_identify(first, out)).returncode == 0
    kill_at(_identify(second, out), point)
    expected = second if point == "folder-swapped" else first
    assert identify_state(out) == str(expected), f"killed at {point!r}: a mixed folder"
    done = _run(_identify(second, out))
    assert done.returncode == 0, done.stderr
    assert identify_state(out) == str(second)
    assert all((out / name).is_file() for name in IDENTIFY_OUTPUTS)
