"""Small emulated hardware datasets with a known plant, for the identification/replay tests.

A "hardware" log here is Model 2 (the PyBullet twin, or the scipy ODE for an independent plant)
run with *plant* parameters that differ from the campaign's *nominal* ones, sampled at 1 kHz
with encoder quantisation and sensor noise, and written to a dataset as ``source = hardware``
with the nominal parameters in ``meta.params`` (what ``rigtwin ingest`` records).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rigtwin import twin
from rigtwin.pipeline.storage.dataset import write_log
from rigtwin.pipeline.storage.schema import LogMeta, content_key, table_from_signals
from rigtwin.twin.damping import make_profile
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import PhysicalModel
from rigtwin.twin.signals import Signals
from rigtwin.twin.variation import StrikeVariation

NOMINAL = RigParams()
PLANT = RigParams(kr_nm_per_rad=9.2, cir_nms_per_rad=0.92, cie_nms_per_rad=0.5,
                  cie_feedforward_nms_per_rad=NOMINAL.cie_nms_per_rad)
"""The test plant: kr +15 %, cir +15 %, cie +25 % against the nominal values."""


def noisy(sig: Signals, rng: np.random.Generator, *, force_sigma_n: float = 0.05) -> Signals:
    """Quantised encoders (the rig's 500-count encoders through their gears), noisy
    velocities and force."""
    q_r = 2.0 * math.pi / (4 * 500 * 81)
    q_e = 2.0 * math.pi / (4 * 500 * 1)
    n = len(sig.t_s)
    return Signals(
        t_s=sig.t_s,
        theta_r_rad=np.round(sig.theta_r_rad / q_r) * q_r,
        omega_r_rad_s=sig.omega_r_rad_s + rng.normal(0.0, 0.002, n),
        theta_e_rad=np.round(sig.theta_e_rad / q_e) * q_e,
        omega_e_rad_s=sig.omega_e_rad_s + rng.normal(0.0, 0.01, n),
        force_n=sig.force_n + rng.normal(0.0, force_sigma_n, n),
        tau_r_nm=sig.tau_r_nm,
        damping_nms_per_rad=sig.damping_nms_per_rad,
    )


def delayed(sig: Signals, delay_s: float) -> Signals:
    """``sig`` with its force reading lagging ``delay_s`` behind the encoders."""
    force = np.interp(sig.t_s - delay_s, sig.t_s, sig.force_n)
    return Signals(t_s=sig.t_s, theta_r_rad=sig.theta_r_rad, omega_r_rad_s=sig.omega_r_rad_s,
                   theta_e_rad=sig.theta_e_rad, omega_e_rad_s=sig.omega_e_rad_s, force_n=force,
                   tau_r_nm=sig.tau_r_nm, damping_nms_per_rad=sig.damping_nms_per_rad)


def emulate_dataset(
    dataset: Path,
    *,
    conditions: Sequence[tuple[str, float, float | None]] = (("hyperbolic", 0.0, None),
                                                              ("hyperbolic", 1.0, None)),
    n_collisions: int = 3,
    plant: RigParams = PLANT,
    nominal: RigParams = NOMINAL,
    model: str = "twin",
    variation: StrikeVariation | None = None,
    seed: int = 0,
    campaign: str = "emulated",
    delay_s: float = 0.0,
) -> list[LogMeta]:
    """Write one log per condition to ``dataset``; return their metadata.

    ``delay_s`` delays the load cell's reading behind the encoders."""
    sim = PhysicalModel(rtol=1e-7, atol=1e-9) if model == "physical" else twin.get_simulator(model)
    rng = np.random.default_rng(seed)
    duration = plant.trajectory.duration_for(n_collisions)
    metas = []
    for k, (profile, eta, damping) in enumerate(conditions):
        prof = make_profile(profile, eta=eta, params=plant, damping_nms_per_rad=damping)
        var = None if variation is None else StrikeVariation(
            contact_stiffness_rel_std=variation.contact_stiffness_rel_std,
            friction_rel_std=variation.friction_rel_std,
            contact_offset_std_rad=variation.contact_offset_std_rad, seed=variation.seed + k)
        sig = noisy(sim(plant, prof, duration_s=duration, variation=var), rng)
        if delay_s:
            sig = delayed(sig, delay_s)
        name = f"logs/{profile}_eta{eta:g}"
        meta = LogMeta(
            source="hardware", campaign=campaign, log=name, profile=profile, eta=eta,
            damping_nms_per_rad=damping, params=nominal.as_flat_dict(),
            key=content_key(campaign, name, seed, model),
        )
        write_log(dataset, meta, table_from_signals(sig, meta))
        metas.append(meta)
    return metas
