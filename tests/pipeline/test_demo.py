"""The demo end to end on the shipped campaign (the one slow test of identification)."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path
from typing import Any

import pytest

from rigtwin.pipeline.cli import main
from rigtwin.pipeline.demo import find_campaign, write_pairs

REL_TOL = {"kr_nm_per_rad": 0.03, "cir_nms_per_rad": 0.10, "cie_nms_per_rad": 0.10}


@pytest.mark.slow
def test_demo_end_to_end_recovers_the_emulated_plant(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    campaign = find_campaign()
    truth = tomllib.loads((campaign.parent / "TRUTH.toml").read_text())["plant"]
    assert main(["demo", "--out", str(tmp_path), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert str(tmp_path / "report" / "index.html") in printed
    doc = json.loads((tmp_path / "identify" / "identification.json").read_text())
    assert doc["converged"] is True
    assert doc["n_collisions"] >= 100
    for key, tol in REL_TOL.items():
        entry = doc["parameters"][key]
        assert entry["value"] == pytest.approx(truth[key], rel=tol), key
        lo, hi = entry["ci95"]
        assert lo <= truth[key] <= hi, (key, lo, hi, truth[key])
    assert (tmp_path / "identify" / "index.html").is_file()
    page = (tmp_path / "report" / "index.html").read_text()
    assert "twin" in page
    assert "hardware" in page
    assert any(tmp_path.glob("dataset-twin/source=twin/**/*.parquet"))
    _readme_table_matches(doc)


def _readme_table_matches(doc: dict[str, Any]) -> None:
    """The README's table of identified values is what the demo computes (4 significant digits)."""
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    row = r"^\| `(\w+)`(?: \(nuisance\))? \| [\d.]+ \| ([\d.]+) \| \[([\d.]+), ([\d.]+)\]"
    rows = re.findall(row, readme, re.M)
    assert len(rows) == 5, rows
    entries = {**doc["parameters"], **doc.get("nuisance", {})}
    for key, value, lo, hi in rows:
        entry = entries[key]
        for quoted, computed in ((value, entry["value"]), (lo, entry["ci95"][0]),
                                 (hi, entry["ci95"][1])):
            assert float(f"{float(computed):.4g}") == float(quoted), (key, quoted, computed)


def test_write_pairs_replaces_the_file_atomically(tmp_path: Path) -> None:
    path = tmp_path / "alignment.json"
    path.write_text("stale", encoding="utf-8")
    assert write_pairs(path, [], [], None) == 0
    assert json.loads(path.read_text(encoding="utf-8"))["n_pairs"] == 0
    assert [p.name for p in tmp_path.iterdir()] == ["alignment.json"]  # no .partial left
