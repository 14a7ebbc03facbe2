"""Shared fixtures: one Model 2 run (3 strikes) and helpers that write a campaign around logs."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from rigtwin.pipeline.emulation.logwriters import Recording, recording_from_signals
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical
from rigtwin.twin.signals import Signals
from rigtwin.twin.variation import StrikeVariation

RIG = RigParams()


@pytest.fixture(scope="session")
def signals() -> Signals:
    """Three strikes of Model 2, 1 kHz (the generating signals of the round trips)."""
    return simulate_physical(RIG, Hyperbolic(eta=1.0), duration_s=RIG.trajectory.duration_for(3),
                             variation=StrikeVariation(seed=3))


@pytest.fixture
def recording(signals: Signals) -> Recording:
    return recording_from_signals(signals, t0_s=1000.0)


def manifest_text(paths: list[str], *, extra: str = "") -> str:
    logs = "".join(f'[[log]]\npath = "{p}"\nprofile = "hyperbolic"\neta = 1.0\n\n' for p in paths)
    return f'[campaign]\nname = "test"\n\n{extra}\n{logs}'


@pytest.fixture
def campaign(tmp_path: Path) -> Callable[..., Path]:
    """``campaign(["logs/a", ...], extra="[topics]...")`` → the manifest path in ``tmp_path``."""

    def make(paths: list[str], *, extra: str = "") -> Path:
        path = tmp_path / "campaign.toml"
        path.write_text(manifest_text(paths, extra=extra))
        return path

    (tmp_path / "logs").mkdir(exist_ok=True)
    return make
