"""rigtwin plan: Table I procedure → the [[log]] entries of the next constant-damping runs."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from rigtwin.pipeline import cli
from rigtwin.pipeline.analysis import metrics
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest
from tests.pipeline.report.report_data import CONDITIONS, write_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("plan") / "dataset")


def _rigtwin(argv: list[str]) -> int:
    """``rigtwin ARGV`` through the real CLI."""
    return cli.main(argv)


def test_plan_writes_constant_runs_beside_paper(
        dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "next_runs.toml"
    assert _rigtwin(["plan", str(dataset), "--out", str(out)]) == 0
    assert "cp" in capsys.readouterr().out
    text = out.read_text(encoding="utf-8")
    logs = tomllib.loads(text)["log"]
    trials = metrics.trials_table(read_logs(dataset))
    expected = metrics.derive_constants(trials)
    etas = sorted({c.eta for c in CONDITIONS if c.profile == "hyperbolic"})
    assert [(e["profile"], e["eta"]) for e in logs] == [
        (p, eta) for eta in etas for p in ("peak_constant", "medium_constant")]
    for entry in logs:
        row = expected[np.isclose(expected["eta"], entry["eta"])].iloc[0]
        column = "cp_nms_per_rad" if entry["profile"] == "peak_constant" else "cm_nms_per_rad"
        assert entry["damping_nms_per_rad"] == pytest.approx(row[column], abs=5e-5)
        assert entry["path"] == f"logs/{entry['profile']}_eta{entry['eta']:g}"
        assert set(entry) == {"path", "profile", "eta", "damping_nms_per_rad"}
    assert "# placeholder" in text
    assert "paper Table I: 1.6" in text  # cp at eta = 1, as a comment
    assert "paper Table I: 0.9" in text  # cm at eta = 1


def test_plan_entries_are_valid_manifest_logs(dataset: Path, tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "plan.toml"
    assert _rigtwin(["plan", str(dataset), "--out", str(out)]) == 0
    manifest = tmp_path / "campaign.toml"
    manifest.write_text('[campaign]\nname = "next"\n\n' + out.read_text(encoding="utf-8"),
                        encoding="utf-8")
    loaded = load_manifest(manifest, require_paths=False)
    assert len(loaded.logs) == 4
    assert {e.profile for e in loaded.logs} == {"peak_constant", "medium_constant"}


def test_plan_without_hyperbolic_collisions_fails(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    constants_only = tuple(c for c in CONDITIONS if c.profile != "hyperbolic")
    dataset = write_dataset(tmp_path / "d", conditions=constants_only)
    code = _rigtwin(["plan", str(dataset), "--out", str(tmp_path / "p.toml")])
    assert code == 2
    assert "no complete hyperbolic collision" in capsys.readouterr().err
    assert not (tmp_path / "p.toml").exists()


def test_plan_missing_dataset_and_unknown_source(dataset: Path, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert _rigtwin(["plan", str(tmp_path / "none"), "--out", str(tmp_path / "p.toml")]) == 2
    assert "no such dataset folder" in capsys.readouterr().err
    assert _rigtwin(["plan", str(dataset), "--out", str(tmp_path / "p.toml"), "--source",
                     "twin"]) == 2
    assert "source 'twin'" in capsys.readouterr().err
