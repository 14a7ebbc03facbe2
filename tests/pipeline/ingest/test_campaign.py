"""The shipped emulated campaign (data/campaign): complete, small, ingested as TRUTH says."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from rigtwin.pipeline.emulation.campaign import PLANT_FACTORS, plant_params
from rigtwin.pipeline.ingest.batch import READERS, detect_reader, ingest
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest
from rigtwin.twin.params import RigParams

DATA = Path(__file__).resolve().parents[3] / "data"
CAMPAIGN = DATA / "campaign" / "campaign.toml"


def test_registry_sorted_and_plant_differs() -> None:
    assert list(READERS) == sorted(READERS)
    nominal = RigParams()
    plant = plant_params(nominal)
    for key, factor in PLANT_FACTORS.items():
        assert getattr(plant, key) == pytest.approx(getattr(nominal, key) * factor)
        assert factor != 1.0
    assert plant.cie_ff_nms_per_rad == nominal.cie_nms_per_rad


def test_shipped_campaign_shape() -> None:
    manifest = load_manifest(CAMPAIGN)
    size = sum(p.stat().st_size for p in DATA.rglob("*") if p.is_file())
    assert size < 20e6
    assert {(e.profile, e.eta) for e in manifest.logs} == {
        (p, eta) for p in ("hyperbolic", "peak_constant", "medium_constant")
        for eta in (0.0, 0.5, 1.0, 1.5)}
    forms = {detect_reader(manifest.log_path(e)).form for e in manifest.logs}
    assert forms == set(READERS) - {"files"}  # the channel-mapped campaign has that one
    truth = tomllib.loads((CAMPAIGN.parent / "TRUTH.toml").read_text())
    assert truth["plant"]["kr_nm_per_rad"] != manifest.rig.kr_nm_per_rad
    assert any(log.get("robot_qc0", 0) > 2**31 - 10**5 for log in truth["log"])


@pytest.mark.slow
def test_shipped_campaign_ingests_as_the_truth_says(tmp_path: Path) -> None:
    manifest = load_manifest(CAMPAIGN)
    results = ingest(manifest, tmp_path / "ds", progress=False)
    assert [r.status for r in results] == ["written"] * len(manifest.logs), [
        r.problems for r in results]
    truth = {t["path"]: t for t in tomllib.loads((CAMPAIGN.parent / "TRUTH.toml").read_text())
             ["log"]}
    for record in read_logs(tmp_path / "ds"):
        t = truth[record.meta.log]
        assert sum(c["complete"] for c in record.meta.quality["collisions"]) >= 10
        assert not any(c["saturated"] for c in record.meta.quality["collisions"])
        if "daq_clock_offset_s" in t:
            assert record.meta.clock_offset_s == pytest.approx(t["daq_clock_offset_s"], abs=2e-3)
        else:
            assert record.meta.clock_offset_s is None
