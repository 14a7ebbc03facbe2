"""``--out`` is a folder rigtwin owns: new, empty, or marked as the command's own. Anything else
(the folder holding the datasets, a dataset, ``.``, a file, another command's output) is refused
with exit 2 naming the folder and the remedy, and nothing in it is deleted or moved."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rigtwin.pipeline.cli import main
from rigtwin.pipeline.errors import OutputError
from rigtwin.pipeline.storage.outputs import MARKER_NAME, check_output, owned_output
from tests.pipeline.report.report_data import write_dataset


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _report(dataset: Path, out: Path | str) -> list[str]:
    return ["report", str(dataset), "--out", str(out), "--bootstrap", "10", "--no-figures",
            "--quiet"]


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder holding a dataset and a raw log beside it, as a user keeps them."""
    root = tmp_path_factory.mktemp("project")
    write_dataset(root / "dataset")
    (root / "logs").mkdir()
    (root / "logs" / "run1.csv").write_text("t,force\n0,1\n")
    return root


@pytest.mark.parametrize("where", ["parent", "dataset", "cwd", "foreign"])
def test_report_into_a_folder_holding_data_deletes_nothing(
        data: Path, where: str, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    foreign = tmp_path / "notes"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("chapter 1")
    out = {"parent": data, "dataset": data / "dataset", "cwd": Path("."), "foreign": foreign}[
        where]
    monkeypatch.chdir(data)
    before, foreign_before = _tree(data), _tree(foreign)
    assert main(_report(data / "dataset", out)) == 2
    err = capsys.readouterr().err
    assert err.startswith("rigtwin: error: ")
    assert str(out) in err
    assert "--out" in err  # the remedy
    assert _tree(data) == before
    assert _tree(foreign) == foreign_before
    assert not [p for p in data.parent.iterdir() if ".staging" in p.name]


def test_a_file_as_out_is_refused_and_kept(data: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "report.html"
    target.write_text("mine")
    assert main(_report(data / "dataset", target)) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert target.read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]


def test_another_commands_output_is_refused(data: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    fit = tmp_path / "fit"
    fit.mkdir()
    (fit / MARKER_NAME).write_text(json.dumps({"command": "identify"}))
    (fit / "identification.json").write_text("{}")
    assert main(_report(data / "dataset", fit)) == 2
    assert "holds the output of rigtwin identify" in capsys.readouterr().err
    assert (fit / "identification.json").read_text() == "{}"


def test_a_report_folder_is_marked_and_replaced_whole(data: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    assert main(_report(data / "dataset", out)) == 0
    marker = json.loads((out / MARKER_NAME).read_text())
    assert marker["command"] == "report"
    assert marker["software_version"]
    stale = out / "figures" / "old_figure.png"  # a figure of an earlier run, say
    stale.parent.mkdir()
    stale.write_bytes(b"png")
    assert main(_report(data / "dataset", out)) == 0
    assert not stale.exists()
    assert (out / "index.html").is_file()


def test_an_empty_folder_is_taken(data: Path, tmp_path: Path) -> None:
    out = tmp_path / "empty"
    out.mkdir()
    assert main(_report(data / "dataset", out)) == 0
    assert (out / "trials.csv").is_file()


def test_the_input_inside_out_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / "ds").mkdir(parents=True)
    (out / MARKER_NAME).write_text(json.dumps({"command": "report"}))
    with pytest.raises(OutputError, match="holds the input"):
        check_output(out, "report", inputs=[out / "ds"])


def test_a_failed_command_leaves_its_old_folder_whole(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with owned_output(out, "report") as stage:
        (stage / "a.txt").write_text("old")
    def fail_half_way() -> None:
        with owned_output(out, "report") as stage:
            (stage / "b.txt").write_text("new")
            raise RuntimeError("the command failed half way")

    with pytest.raises(RuntimeError, match="half way"):
        fail_half_way()
    assert sorted(_tree(out)) == [MARKER_NAME, "a.txt"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_plan_refuses_a_folder(data: Path, tmp_path: Path,
                               capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", str(data / "dataset"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path}: is a folder" in err
    assert list(tmp_path.iterdir()) == []
