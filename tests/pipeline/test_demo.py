"""The demo end to end on the shipped campaign: one run (a module fixture), several checks."""

from __future__ import annotations

import contextlib
import io
import json
import re
import tomllib
from pathlib import Path
from typing import Any

import pytest

from rigtwin.pipeline.cli import main
from rigtwin.pipeline.demo import find_campaign, write_pairs
from tests.readme import REPOSITORY, readme_numbers

# one worker runs the demo, once, for every check (make test: --dist loadgroup)
pytestmark = [pytest.mark.determinism, pytest.mark.xdist_group("demo")]

REL_TOL = {"kr_nm_per_rad": 0.03, "cir_nms_per_rad": 0.10, "cie_nms_per_rad": 0.10,
           "robot_coulomb_nm": 0.20}
"""The shipped campaign's truth (TRUTH.toml) against what the demo identifies."""


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, dict[str, Any]]:
    out = tmp_path_factory.mktemp("demo")
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        assert main(["demo", "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "identify" / "identification.json").read_text())
    return out, buffer.getvalue(), doc


def _truth() -> dict[str, Any]:
    return dict(tomllib.loads((find_campaign().parent / "TRUTH.toml").read_text())["plant"])


@pytest.mark.slow
def test_demo_end_to_end_recovers_the_emulated_plant(
        demo: tuple[Path, str, dict[str, Any]]) -> None:
    """The chain runs; ``auto`` selects a structure richer than the paper's Model 2 (the plant
    has gearhead friction and the EPOS loop), prints the comparison, and the selected one
    recovers the plant's values; the README's table is what the demo computed."""
    out, printed, doc = demo
    truth = _truth()
    assert str(out / "report" / "index.html") in printed
    assert doc["converged"] is True
    assert doc["n_collisions"] >= 100
    assert doc["selected"] != "viscous"
    assert f"structure {doc['selected']} selected" in printed
    for name in doc["structures"]:
        assert re.search(rf"^  {name} ", printed, re.M), name
    entries = {**doc["parameters"], **doc["nuisance"]}
    for key, tol in REL_TOL.items():
        assert entries[key]["value"] == pytest.approx(truth[key], rel=tol), key
    assert (out / "identify" / "index.html").is_file()
    page = (out / "report" / "index.html").read_text()
    assert "twin" in page
    assert "hardware" in page
    assert any(out.glob("dataset-twin/source=twin/**/*.parquet"))
    _readme_table_matches(out, printed)


@pytest.mark.slow
@pytest.mark.parametrize("key", ["kr_nm_per_rad", "cir_nms_per_rad", "cie_nms_per_rad",
                                 "robot_coulomb_nm"])
def test_demo_intervals_cover_the_truth(demo: tuple[Path, str, dict[str, Any]],
                                        key: str) -> None:
    """The reported intervals account for the structure choice (they span every candidate
    within noise of the best), so they cover the truth although the selected structure lacks
    the plant's EPOS loop."""
    _, _, doc = demo
    entry = doc["parameters"][key]
    lo, hi = entry["ci95"]
    assert lo <= _truth()[key] <= hi, (key, lo, hi)
    within = entry["ci95_within_structure"]
    assert lo <= within[0] <= within[1] <= hi, (key, within, lo, hi)
    assert doc["selected"] in entry["ci95_structures"]


def _readme_table_matches(out: Path, printed: str) -> None:
    """The README's numbers from the demo (its table of identified values, every parameter of
    the selected structure, nuisance ones included, and the figures quoted beside it) are what
    this demo computed, to the digits the README quotes (docs/readme_numbers.py)."""
    numbers = readme_numbers()
    values = numbers.derived({**numbers.load(), "demo": numbers.demo_values(out, printed, 0.0)})
    readme = (REPOSITORY / "README.md").read_text(encoding="utf-8")
    assert numbers.differing(readme, values, timings=False, groups=("demo",)) == []


def test_write_pairs_replaces_the_file_atomically(tmp_path: Path) -> None:
    path = tmp_path / "alignment.json"
    path.write_text("stale", encoding="utf-8")
    assert write_pairs(path, [], [], None) == 0
    assert json.loads(path.read_text(encoding="utf-8"))["n_pairs"] == 0
    assert [p.name for p in tmp_path.iterdir()] == ["alignment.json"]  # no .partial left
