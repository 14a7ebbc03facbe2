"""What the two realisations of Model 2 (docs/rig.md) share: the per-cycle schedule, the start, the
grid.

Model 2, the physical rig (docs/rig.md):

- robot ``Jr·θ̈r = τr,cmd − cir·θ̇r − r·F`` with ``τr,cmd = −kr·θr − c(θr)·θ̇r``;
- environment ``Je·θ̈e = τe,cmd − cie·θ̇e + r·F`` with
  ``τe,cmd = ke·(θe* − θe) + ce·(θ̇e* − θ̇e) + ĉie·θ̇e*``;
- contact ``δ = r·(θr − θe + ε)``, ``F = max(0, kc·δ + dc·δ̇)`` while ``δ > 0``, else 0;
- optionally (docs/actuator.md, :mod:`rigtwin.twin.actuator`, all off by default): gearhead
  friction ``τf`` per motor with stick-slip, and the robot's EPOS loop in place of the continuous
  ``τr,cmd`` (sampled, velocity averaged, delayed, held, torque-limited).

:mod:`rigtwin.twin.physical` integrates it with scipy, :mod:`rigtwin.twin.pybullet_twin` steps it in
PyBullet. Both take ``kc``, ``dc``, the plant's ``cie`` and ``ε`` from a :class:`CycleSchedule` (one
value per strike cycle, ``Trajectory.cycle``), start from :func:`initial_state` and sample on
:func:`sample_times`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import PrescribedMotion
from rigtwin.twin.variation import StrikeVariation

__all__ = [
    "DEFAULT_STEP_S",
    "CycleSchedule",
    "CycleValues",
    "fixed_step",
    "initial_state",
    "sample_times",
]

DEFAULT_STEP_S = 1.0e-3
"""The fixed time step of the time-stepped realisations (the PyBullet twin, the batched robot
side) [s]: one step per 1 kHz sample (``rigtwin.twin.pybullet_twin`` says why)."""


@dataclass(frozen=True, kw_only=True)
class CycleValues:
    """The contact and plant values in force during one strike cycle."""

    kc_n_per_m: float
    dc_ns_per_m: float
    cie_nms_per_rad: float
    """The plant's environment friction (the controller's feed-forward ĉie stays nominal)."""
    offset_rad: float
    """Contact offset ε in ``δ = r·(θr − θe + ε)``."""


@dataclass(frozen=True, kw_only=True)
class CycleSchedule:
    """Per-cycle values over one run: ``values[k]`` holds from ``starts_s[k]`` to the next start.

    Cycle boundaries are the maxima of θe* (``Trajectory.cycle``), where the plate is farthest
    from the robot, so a change of ``kc`` or ``ε`` never falls inside a collision.
    """

    starts_s: tuple[float, ...]
    values: tuple[CycleValues, ...]

    @classmethod
    def build(
        cls, params: RigParams, variation: StrikeVariation | None, duration_s: float
    ) -> CycleSchedule:
        """The schedule of ``params`` perturbed by ``variation`` (``None``: no variation)."""
        traj = params.trajectory
        last = traj.cycle(duration_s)
        nominal = CycleValues(
            kc_n_per_m=params.contact_stiffness_n_per_m,
            dc_ns_per_m=params.contact_damping_ns_per_m,
            cie_nms_per_rad=params.cie_nms_per_rad,
            offset_rad=0.0,
        )
        if variation is None or variation.is_none:
            return cls(starts_s=(0.0,), values=(nominal,))
        draws = variation.draw(max(last, 0))
        starts: list[float] = [0.0]
        values: list[CycleValues] = []
        first = traj.cycle(0.0)
        for cycle in range(first, last + 1):
            if cycle > first:
                starts.append((cycle - 1 + 0.25) / traj.frequency_hz)
            k = draws.index(cycle)
            factor = float(draws.contact_stiffness_factor[k])
            values.append(CycleValues(
                kc_n_per_m=nominal.kc_n_per_m * factor,
                dc_ns_per_m=nominal.dc_ns_per_m * factor,
                cie_nms_per_rad=nominal.cie_nms_per_rad * float(draws.friction_factor[k]),
                offset_rad=float(draws.contact_offset_rad[k]),
            ))
        return cls(starts_s=tuple(starts), values=tuple(values))


def sample_times(duration_s: float, sample_rate_hz: float) -> npt.NDArray[np.float64]:
    """The uniform sample grid ``k / fs`` for ``0 ≤ k/fs ≤ duration_s`` [s]."""
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise ParameterError(f"duration_s = {duration_s!r} must be finite and > 0")
    if not (sample_rate_hz > 0 and math.isfinite(sample_rate_hz)):
        raise ParameterError(f"sample_rate_hz = {sample_rate_hz!r} must be finite and > 0")
    n = math.floor(duration_s * sample_rate_hz + 1e-9) + 1
    return np.arange(n, dtype=float) / sample_rate_hz


def fixed_step(sample_rate_hz: float, max_step_s: float = DEFAULT_STEP_S) -> float:
    """The largest step not above ``max_step_s`` that divides the sample period ``1/fs`` [s]."""
    k = max(1, math.ceil(1.0 / (sample_rate_hz * max_step_s) - 1e-9))
    return 1.0 / (k * sample_rate_hz)


def initial_state(
    params: RigParams,
    prescribed: PrescribedMotion | None,
    state: tuple[float, float, float, float] | None,
) -> tuple[float, float, float, float]:
    """``(θr, θ̇r, θe, θ̇e)`` at t = 0: docs/rig.md's start unless ``state`` is given.

    Start (docs/rig.md): robot at rest at 0, environment at ``θe*(0)``, ``θ̇e*(0)``; in a replay the
    environment starts where the recorded motion does.
    """
    if state is not None:
        theta_r, omega_r, theta_e, omega_e = (float(v) for v in state)
    else:
        theta_r, omega_r = 0.0, 0.0
        theta_e, omega_e = params.trajectory.theta(0.0), params.trajectory.omega(0.0)
    if prescribed is not None:
        theta_e, omega_e = prescribed.at(0.0)
    return theta_r, omega_r, theta_e, omega_e
