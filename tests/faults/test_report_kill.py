"""``rigtwin report`` killed with SIGKILL while it replaces a report folder leaves the old folder
or the new one whole (never an index.html contradicting its trials.csv), and the next run clears
what the killed one left beside it."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from rigtwin.pipeline.storage.atomic import FOLDER_PAUSE_POINTS
from tests.faults.conftest import REPOSITORY, child_env, kill_at, rigtwin_cmd
from tests.pipeline.report.report_data import write_dataset


def _report(dataset: Path, out: Path) -> list[str]:
    return rigtwin_cmd("report", str(dataset), "--out", str(out), "--bootstrap", "20",
                       "--no-figures")


def _files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _same_report(left: Path, right: Path) -> bool:
    """The same files with the same tables (the page differs only in its creation time)."""
    a, b = _files(left), _files(right)
    return a.keys() == b.keys() and all(a[k] == b[k] for k in a if k.endswith(".csv"))


@pytest.mark.slow
@pytest.mark.parametrize("point", FOLDER_PAUSE_POINTS)
def test_kill_9_of_report_leaves_old_or_new_folder_whole(tmp_path: Path, point: str) -> None:
    old_data = write_dataset(tmp_path / "old_data")
    new_data = write_dataset(tmp_path / "new_data", campaign="other", scale=1.3)
    old_ref, new_ref, out = tmp_path / "old_ref", tmp_path / "new_ref", tmp_path / "out"
    for dataset, folder in ((old_data, old_ref), (new_data, new_ref), (old_data, out)):
        subprocess.run(_report(dataset, folder), cwd=REPOSITORY, env=child_env(), check=True,
                       capture_output=True)
    assert not _same_report(old_ref, new_ref)  # the two reports can be told apart

    kill_at(_report(new_data, out), point)
    expected, other = (old_ref, old_data) if point == "folder-staged" else (new_ref, new_data)
    assert _same_report(out, expected), f"killed at {point!r}: {sorted(_files(out))}"
    page = (out / "index.html").read_text()
    assert str(other) in page, "index.html does not describe the dataset of its own tables"

    subprocess.run(_report(new_data, out), cwd=REPOSITORY, env=child_env(), check=True,
                   capture_output=True)
    assert _same_report(out, new_ref)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
