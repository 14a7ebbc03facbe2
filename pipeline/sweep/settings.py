"""The sweep's defaults that its command line shows (no heavy imports)."""

from __future__ import annotations

__all__ = ["DEFAULT_CHUNK_SIZE", "DEFAULT_MODEL"]

DEFAULT_MODEL = "twin"
"""The PyBullet twin, as for ``rigtwin simulate``: its forces are the rig's (≈ 22 N), and a
200 × 20 sweep takes about as long as with the batched paper model (README, "Design sweeps")."""

DEFAULT_CHUNK_SIZE: dict[str, int] = {"paper": 50, "physical": 2, "twin": 4}
"""Candidates per chunk by model. The paper model's batched integrator costs little more for 50
trials than for one (it is vectorised over them), so its chunks are large; the ODE and PyBullet
run one series at a time, so small chunks balance the workers and lose little on interruption."""
