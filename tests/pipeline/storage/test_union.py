"""Several datasets read as one: every log (content key) counted once, real conflicts refused."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest

from rigtwin.pipeline import cli
from rigtwin.pipeline.errors import DatasetConflictError
from rigtwin.pipeline.report.build import make_report
from rigtwin.pipeline.storage.dataset import read_datasets, read_logs
from tests.pipeline.report.report_data import CONDITIONS, write_dataset


def test_a_dataset_given_twice_is_read_once(tmp_path: Path) -> None:
    ds = write_dataset(tmp_path / "ds")
    union = read_datasets([ds, ds])
    assert len(union.records) == len(CONDITIONS)
    assert dict(union.duplicates) == {ds: len(CONDITIONS)}
    assert len(union.notes) == 1
    assert f"{len(CONDITIONS)} log(s) already read from {ds}" in union.notes[0]


def test_a_copy_of_a_dataset_adds_nothing(tmp_path: Path) -> None:
    ds = write_dataset(tmp_path / "ds")
    copy = tmp_path / "copy"
    shutil.copytree(ds, copy)
    union = read_datasets([ds, copy])
    assert [r.path for r in union.records] == [r.path for r in read_logs(ds)]
    assert dict(union.duplicates)[copy] == len(CONDITIONS)


def test_distinct_datasets_are_all_kept(tmp_path: Path) -> None:
    a = write_dataset(tmp_path / "a", campaign="first")
    b = write_dataset(tmp_path / "b", campaign="second")
    union = read_datasets([a, b])
    assert len(union.records) == 2 * len(CONDITIONS)
    assert union.notes == ()


def test_same_log_with_different_content_is_a_conflict_naming_both(tmp_path: Path) -> None:
    a = write_dataset(tmp_path / "a")
    b = write_dataset(tmp_path / "b", scale=1.1)  # same campaign and log paths, other content
    with pytest.raises(DatasetConflictError,
                       match=r"different content in .*/a/.* and .*/b/") as err:
        read_datasets([a, b])
    assert "remedy" in str(err.value)


def test_report_over_a_dataset_given_twice_equals_the_report_over_it_once(tmp_path: Path) -> None:
    ds = write_dataset(tmp_path / "ds")
    once = make_report([ds], tmp_path / "once", n_boot=50, figures=False, html=False)
    twice = make_report([ds, ds], tmp_path / "twice", n_boot=50, figures=False, html=False)
    for name in ("trials", "summary", "comparison"):
        pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "once" / f"{name}.csv"),
                                      pd.read_csv(tmp_path / "twice" / f"{name}.csv"))
    assert once.notes == ()
    assert len(twice.notes) == 1


def test_report_cli_says_what_it_counted_once(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    ds = write_dataset(tmp_path / "ds")
    assert cli.main(["report", str(ds), str(ds), "--out", str(tmp_path / "r"), "--no-figures",
                     "--no-html", "--bootstrap", "20", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "note:" in err
    assert "counted once" in err
