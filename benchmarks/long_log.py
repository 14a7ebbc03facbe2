"""One long emulated log for the identification benchmarks: ``n`` collisions in one MCAP file.

Made with the emulator (:mod:`rigtwin.pipeline.emulation.campaign`: Model 2 with the plant's
parameters, dressed as a recording), written as one MCAP log with the shipped campaign's manifest
(its ``[rig]``, one ``[[log]]``), ingested with ``rigtwin ingest``'s own function and cached in
``folder`` (made once per ``n``: the emulation of 600 collisions takes about a minute).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import tomli_w

from rigtwin.pipeline.demo import find_campaign
from rigtwin.pipeline.emulation.campaign import Dress, emulate_signals, plant_params, to_recording
from rigtwin.pipeline.emulation.logwriters import write_mcap
from rigtwin.pipeline.ingest.batch import ingest
from rigtwin.pipeline.storage.manifest import load_manifest
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.variation import StrikeVariation

__all__ = ["long_log_dataset"]


def long_log_dataset(folder: Path, n_collisions: int, *, seed: int = 7) -> Path:
    """The dataset (made in ``folder`` on first use) holding one ``n_collisions`` log."""
    base = Path(folder) / f"long-{n_collisions}"
    dataset = base / "dataset"
    if (base / "done").is_file():
        return dataset
    base.mkdir(parents=True, exist_ok=True)
    doc = tomllib.loads(find_campaign().read_text(encoding="utf-8"))
    doc["campaign"] = {"name": f"long-log-{n_collisions}",
                       "description": "EMULATED: one long log for the benchmarks"}
    doc["log"] = [{"path": "long.mcap", "profile": "hyperbolic", "eta": 1.0}]
    (base / "campaign.toml").write_text(tomli_w.dumps(doc), encoding="utf-8")
    manifest = load_manifest(base / "campaign.toml", require_paths=False)
    nominal = manifest.rig
    plant = plant_params(nominal)
    profile = Hyperbolic(c0_nms_per_rad=nominal.c0_nms_per_rad,
                         cmax_nms_per_rad=nominal.cmax_nms_per_rad, eta=1.0)
    signals = emulate_signals(plant, profile, n_collisions=n_collisions,
                              variation=StrikeVariation(seed=seed))
    write_mcap(base / "long.mcap", to_recording(signals, plant, Dress(seed=seed)), compress=True)
    results = ingest(load_manifest(base / "campaign.toml"), dataset, progress=False)
    refused = [p for r in results for p in r.problems if r.status == "refused"]
    if refused:
        raise RuntimeError(f"the long log was refused: {refused}")
    (base / "done").write_text("", encoding="utf-8")
    return dataset
