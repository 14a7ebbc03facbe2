"""The Python API at the package root: light to import, the commands' behaviour as functions."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import rigtwin
from rigtwin.pipeline.errors import ManifestError
from rigtwin.pipeline.ingest.batch import summary

CAMPAIGN = Path(__file__).resolve().parents[2] / "data" / "campaign" / "campaign.toml"
HEAVY = ("numpy", "pandas", "pyarrow", "pybullet", "scipy", "matplotlib")


def test_import_rigtwin_loads_no_numerical_stack() -> None:
    code = ("import sys, rigtwin; assert callable(rigtwin.__getattr__); "
            f"print([m for m in {HEAVY!r} if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_every_api_function_is_at_the_root_with_an_example() -> None:
    for name in ("ingest", "load", "identify", "report", "replay", "simulate"):
        assert name in rigtwin.__all__
        assert name in dir(rigtwin)
        doc = getattr(rigtwin, name).__doc__ or ""
        assert f"rigtwin.{name}(" in doc, name
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        _ = rigtwin.nothing


def test_reingest_reports_the_stored_collision_counts(tmp_path: Path) -> None:
    logs = ["logs/h_eta0"]
    first = rigtwin.ingest(CAMPAIGN, tmp_path / "ds", logs=logs)
    again = rigtwin.ingest(CAMPAIGN, tmp_path / "ds", logs=logs)
    assert [r.status for r in first] == ["written"]
    assert [r.status for r in again] == ["present"]
    assert (again[0].collisions, again[0].complete) == (first[0].collisions, first[0].complete)
    assert first[0].collisions > 0
    assert f"collisions={first[0].collisions} " in summary(again)
    records = rigtwin.load(tmp_path / "ds")
    trials = rigtwin.load(tmp_path / "ds", trials=True)
    assert len(records) == 1
    assert len(trials) == first[0].collisions


def test_ingest_of_an_unknown_log_names_the_manifest_and_its_logs(tmp_path: Path) -> None:
    with pytest.raises(ManifestError, match=r"campaign\.toml: no \[\[log\]\] with path logs/x"):
        rigtwin.ingest(CAMPAIGN, tmp_path / "ds", logs=["logs/x"])
    assert not (tmp_path / "ds").exists()
