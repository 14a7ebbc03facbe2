"""Campaigns from plants outside every structure ``rigtwin identify`` fits, and the check each
test makes of what the fit says about them.

Each plant is Model 2 with one or more laws the twin lacks
(:mod:`rigtwin.pipeline.emulation.plants`); its logs carry the nominal, law-free parameters, as
``rigtwin ingest`` records them, encoder quantisation, sensor noise and strike-to-strike
variation. The fit must either recover the plant (``kr`` within 5 %, ``cir`` and ``cie`` within
10 %) with intervals that cover it, or say ``adequate: false`` with intervals that cover it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from rigtwin.pipeline.emulation.plants import UnseenPlant, simulate_unseen
from rigtwin.pipeline.storage.dataset import write_log
from rigtwin.pipeline.storage.schema import LogMeta, content_key, table_from_signals
from rigtwin.twin.damping import make_profile
from rigtwin.twin.variation import StrikeVariation
from tests.pipeline.emulated_logs import NOMINAL, noisy

CONDITIONS: tuple[tuple[str, float, float | None], ...] = (
    ("hyperbolic", 0.0, None), ("hyperbolic", 1.0, None), ("peak_constant", 0.5, 0.3))
"""Two hyperbolic logs and a constant one at another η: every split of the refits has two
sides."""

TOLERANCE = {"kr_nm_per_rad": 0.05, "cir_nms_per_rad": 0.10, "cie_nms_per_rad": 0.10}
"""What "recovered" means, relative to the plant's value."""


def unseen_dataset(dataset: Path, plant: UnseenPlant, *, n_collisions: int, seed: int,
                   conditions: Sequence[tuple[str, float, float | None]] = CONDITIONS,
                   perturb: float = 0.0) -> None:
    """One log of ``plant`` per condition in ``dataset`` (``source = hardware``, the nominal
    parameters recorded), ``n_collisions`` strikes each, noise and variation from ``seed``;
    ``perturb``: every recorded sample of θr, θe and F multiplied by ``1 + perturb·u``, ``u``
    uniform in [−1, 1] (what another host's last bits might do, far below any noise)."""
    rng = np.random.default_rng(seed)
    p = plant.params
    for k, (kind, eta, damping) in enumerate(conditions):
        profile = make_profile(kind, eta=eta, params=p, damping_nms_per_rad=damping)
        variation = StrikeVariation(seed=seed + k)
        sig = simulate_unseen(plant, profile, duration_s=p.trajectory.duration_for(n_collisions),
                              variation=variation)
        name = f"logs/{kind}_eta{eta:g}"
        meta = LogMeta(source="hardware", campaign="unseen", log=name, profile=kind, eta=eta,
                       damping_nms_per_rad=damping, params=NOMINAL.as_flat_dict(),
                       key=content_key("unseen", name, seed, "unseen"))
        sig = noisy(sig, rng)
        if perturb:
            moved = np.random.default_rng(seed + 1000 + k)
            sig = replace(sig, **{name: getattr(sig, name) * (
                1.0 + perturb * moved.uniform(-1.0, 1.0, len(sig)))
                for name in ("theta_r_rad", "theta_e_rad", "force_n")})
        write_log(dataset, meta, table_from_signals(sig, meta))


def verdict_holds(doc: dict[str, Any], plant: UnseenPlant) -> list[str]:
    """What is wrong with ``identification.json`` ``doc`` for ``plant`` (empty: it holds):
    every requested parameter's interval covers the truth, and the values are within
    :data:`TOLERANCE` unless the verdict says the twin does not explain the logs."""
    problems = []
    adequate = doc["adequacy"]["adequate"]
    for key, tol in TOLERANCE.items():
        truth = float(getattr(plant.params, key))
        entry = doc["parameters"][key]
        ci = entry["ci95"]
        if not ci or not ci[0] <= truth <= ci[1]:
            problems.append(f"{key}: interval {ci} misses {truth:.4g}")
        if adequate and abs(entry["value"] - truth) > tol * truth:
            problems.append(f"{key}: {entry['value']:.4g} is more than {tol:.0%} off "
                            f"{truth:.4g} and the verdict is adequate")
    return problems
