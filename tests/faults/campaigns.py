"""Small campaigns for the fault suite: a two-strike Model 2 recording, a one-log manifest around a
log, and ``rigtwin ingest`` run on it in this process."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import pytest

from rigtwin.pipeline import cli
from rigtwin.pipeline.emulation.logwriters import Recording, recording_from_signals
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical

RIG = RigParams()


@cache
def two_strikes() -> Recording:
    """Two strikes of Model 2 at 1 kHz, on a clock starting at 1000 s (made once per run)."""
    signals = simulate_physical(RIG, Hyperbolic(eta=1.0),
                                duration_s=RIG.trajectory.duration_for(2))
    return recording_from_signals(signals, t0_s=1000.0)


def one_log_manifest(campaign: Path, path: str, *, campaign_extra: str = "",
                     log_extra: str = "", extra: str = "") -> Path:
    """``campaign/campaign.toml`` with one hyperbolic log at ``path``; ``campaign_extra`` goes
    into ``[campaign]``, ``log_extra`` into the ``[[log]]``, ``extra`` between them."""
    campaign.mkdir(parents=True, exist_ok=True)
    manifest = campaign / "campaign.toml"
    manifest.write_text(f'[campaign]\nname = "faults"\n{campaign_extra}\n{extra}\n'
                        f'[[log]]\npath = "{path}"\nprofile = "hyperbolic"\neta = 1.0\n'
                        f"{log_extra}")
    return manifest


def ingest(manifest: Path, dataset: Path, capsys: pytest.CaptureFixture[str],
           *more: str) -> tuple[int, str]:
    """``rigtwin ingest MANIFEST --dataset DATASET --quiet MORE``: exit status, all it said."""
    code = cli.main(["ingest", str(manifest), "--dataset", str(dataset), "--quiet", *more])
    said = capsys.readouterr()
    return code, said.out + said.err
