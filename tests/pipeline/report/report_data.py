"""A small dataset whose metrics, α, β and cvr are known by construction (report tests).

Each log holds ``len(PATTERN)`` collisions 1 s apart and, at its end, one more strike that the end
of the log cuts short (complete = false, so it must not count). Collision ``k`` of a condition
has

- a half-sine force pulse of 50 ms whose peak sample is exactly ``F·(1 + s·PATTERN[k])``;
- a robot angle that stays at its onset value for 5 ms, then a half-sine of 0.4 s reaching
  exactly ``−D·(1 + s·PATTERN[k])`` (so the peak displacement is that);
- a logged robot velocity with peak magnitude exactly ``V·(1 + s·PATTERN[k])``;

``F, D, V`` are the condition's bases and ``s`` its spread. Mean and sample std of each quantity
are therefore ``base`` and ``base·s·std(PATTERN)``, and ``cv = s·std(PATTERN)`` for all three.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rigtwin.pipeline.storage.dataset import write_log
from rigtwin.pipeline.storage.schema import LogMeta, content_key, table_from_signals
from rigtwin.twin.damping import make_profile
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import Signals

PATTERN = np.array([-0.1, 0.0, 0.1, -0.05, 0.05, 0.03, -0.03])  # sums to 0: mean = base
RATE_HZ = 1000.0
PERIOD_S = 1.0
FIRST_ONSET_S = 0.3


@dataclass(frozen=True)
class Condition:
    profile: str
    eta: float
    force_n: float
    displacement_rad: float
    velocity_rad_s: float
    spread: float
    damping_nms_per_rad: float | None = None


CONDITIONS: tuple[Condition, ...] = (
    Condition("hyperbolic", 0.5, 10.0, 0.20, 1.5, 0.5),
    Condition("medium_constant", 0.5, 12.5, 0.25, 2.0, 1.0, 0.6),
    Condition("peak_constant", 0.5, 16.0, 0.20, 1.2, 2.0, 1.0),
    Condition("hyperbolic", 1.0, 10.0, 0.15, 1.0, 0.5),
    Condition("medium_constant", 1.0, 14.0, 0.18, 1.6, 1.0, 0.9),
    Condition("peak_constant", 1.0, 20.0, 0.15, 1.0, 1.5, 1.6),
)


def expected(source_conditions: tuple[Condition, ...] = CONDITIONS) -> dict[
        tuple[float, str, str], tuple[float, float]]:
    """(η, quantity, statistic) → (α %, β %) as constructed."""
    sd = float(np.std(PATTERN, ddof=1))
    out = {}
    for eta in sorted({c.eta for c in source_conditions}):
        by = {c.profile: c for c in source_conditions if c.eta == eta}
        h, m, p = by["hyperbolic"], by["medium_constant"], by["peak_constant"]
        for quantity, attr in (("peak_force", "force_n"), ("peak_displacement",
                                                           "displacement_rad"),
                               ("peak_velocity", "velocity_rad_s")):
            hv, mv, pv = getattr(h, attr), getattr(m, attr), getattr(p, attr)
            out[(eta, quantity, "mean")] = (100 * (hv - mv) / mv, 100 * (hv - pv) / pv)
            hs, ms, ps = hv * h.spread * sd, mv * m.spread * sd, pv * p.spread * sd
            out[(eta, quantity, "std")] = (100 * (hs - ms) / ms, 100 * (hs - ps) / ps)
        ch, cm, cp = (3 * c.spread * sd for c in (h, m, p))
        out[(eta, "cvr", "value")] = (100 * (ch - cm) / cm, 100 * (ch - cp) / cp)
    return out


def expected_cvr(condition: Condition) -> float:
    return 3 * condition.spread * float(np.std(PATTERN, ddof=1))


def condition_signals(c: Condition, *, params: RigParams, scale: float = 1.0) -> Signals:
    """The signals of one log of condition ``c`` (``scale`` multiplies every base)."""
    n_full = len(PATTERN)
    duration = FIRST_ONSET_S + n_full * PERIOD_S + 0.2
    t = np.arange(round(duration * RATE_HZ)) / RATE_HZ
    force = np.zeros_like(t)
    theta = np.zeros_like(t)
    omega = np.zeros_like(t)
    onsets = [FIRST_ONSET_S + k * PERIOD_S for k in range(n_full)]
    factors = list(1 + c.spread * PATTERN)
    onsets.append(t[-1] - 0.1)  # a strike the end of the log cuts short: must not count
    factors.append(4.0)
    for t0, factor in zip(onsets, factors, strict=True):
        i0 = round(t0 * RATE_HZ)
        k = np.arange(51)
        idx = i0 + k
        ok = idx < len(t)
        force[idx[ok]] = c.force_n * scale * factor * np.sin(np.pi * k[ok] / 50)
        j = np.arange(401)
        jdx = i0 + 5 + j
        ok = jdx < len(t)
        bump = np.sin(np.pi * j[ok] / 400)
        theta[jdx[ok]] = -c.displacement_rad * scale * factor * bump
        omega[jdx[ok]] = c.velocity_rad_s * scale * factor * bump
    profile = make_profile(c.profile, eta=c.eta, params=params,
                           damping_nms_per_rad=c.damping_nms_per_rad)
    damping = profile.damping_array(theta, 0.0)
    zeros = np.zeros_like(t)
    return Signals(t_s=t, theta_r_rad=theta, omega_r_rad_s=omega, theta_e_rad=zeros,
                   omega_e_rad_s=zeros, force_n=force, tau_r_nm=zeros,
                   damping_nms_per_rad=damping)


def write_dataset(path: Path, *, source: str = "hardware", campaign: str = "known",
                  scale: float = 1.0, conditions: tuple[Condition, ...] = CONDITIONS) -> Path:
    """Write one log per condition into the dataset folder ``path``."""
    params = RigParams()
    for c in conditions:
        signals = condition_signals(c, params=params, scale=scale)
        log = f"logs/{c.profile}_eta{c.eta:g}"
        inputs = {log + "/data.csv": content_key(source, campaign, log, scale) * 3 + "abcd"}
        meta = LogMeta(
            source=source, campaign=campaign, log=log, profile=c.profile, eta=c.eta,
            damping_nms_per_rad=c.damping_nms_per_rad, params=params.as_flat_dict(),
            key=content_key(source, campaign, log, scale), inputs=inputs,
            run={"model": source, "seed": 1} if source != "hardware" else {},
        )
        write_log(path, meta, table_from_signals(signals, meta))
    return path


IDENTIFIED = {
    "kr_nm_per_rad": {"value": 7.912, "ci95": [7.801, 8.023], "initial": 8.0,
                      "unit": "N·m/rad", "identifiable": True},
    "cir_nms_per_rad": {"value": 0.1183, "ci95": [0.1102, 0.1264], "initial": 0.12,
                        "unit": "N·m·s/rad", "identifiable": True},
    "cie_nms_per_rad": {"value": 0.5214, "ci95": [0.5011, 0.5417], "initial": 0.5,
                        "unit": "N·m·s/rad", "identifiable": True},
}
"""The parameters of :func:`write_identification`'s document (what the page must show)."""


def write_identification(folder: Path) -> Path:
    """An ``identification.json`` in the shape ``rigtwin identify`` writes (parameters, one
    nuisance parameter without an interval, the fit's summary) and a fit page beside it, in
    ``folder``; return the JSON's path."""
    folder.mkdir(parents=True, exist_ok=True)
    doc = {"parameters": IDENTIFIED,
           "nuisance": {"contact_k_n_per_m": {"value": 2.0e5, "ci95": None, "initial": 2.0e5,
                                              "unit": "N/m", "identifiable": False}},
           "converged": True, "n_collisions": 40, "n_logs": 8, "dataset": "hardware",
           "warnings": []}
    path = folder / "identification.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    (folder / "index.html").write_text("<!DOCTYPE html><title>fit</title>", encoding="utf-8")
    return path
