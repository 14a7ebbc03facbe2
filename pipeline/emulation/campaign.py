"""An emulated rig campaign: Model 2 runs dressed up as the rig's logs, in every form of
docs/logs.md.

The *plant* (what "the rig" really is) differs from the manifest's nominal parameters, as a real
rig does: ``kr`` ×1.08, ``cir`` ×0.85, ``cie`` ×1.2, contact stiffness ×1.25 and contact damping
×0.8, while the environment controller's friction feed-forward stays at the nominal ``cie``
(docs/rig.md, Model 2). The plant also has the actuator terms the paper's Model 2 leaves out
(:data:`PLANT_ACTUATOR`, docs/actuator.md): Coulomb friction in the robot's gearhead and in the
plate's drive and rack, and the robot's EPOS loop (1 kHz, the command computed from the previous
period's sample and held, the velocity averaged over two samples, the torque limited with a
margin above the strikes' commands). The manifest knows none of them. Each log adds what a
recording adds: strike-to-strike variation the operator cannot see
(:class:`rigtwin.twin.variation.StrikeVariation`), encoder quantisation (quadrature counts of
each motor), velocity, torque and load-cell noise, stamp jitter and receive latency on
bags, and for CSV trios the DAQ's own clock (unknown offset to the PC clock) and an int32 counter
that may start near 2³¹ and wrap.

The constant dampings of the protocol follow the paper's Table I procedure applied to the
emulated hyperbolic runs: ``cp(η)`` = the mean over the hyperbolic collisions at that η of the
damping at the collision's maximum displacement, ``cm(η) = (cp(η) + c0)/2``, rounded to 0.01 as
an operator would type them. The truth is returned so that it can be written beside the data.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.analysis.segment import split_collisions
from rigtwin.pipeline.emulation.logwriters import JointStream, Recording, WrenchStream
from rigtwin.twin.damping import DampingProfile, Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical
from rigtwin.twin.signals import Signals
from rigtwin.twin.variation import StrikeVariation

__all__ = [
    "PLANT_ACTUATOR",
    "PLANT_FACTORS",
    "Dress",
    "emulate_signals",
    "peak_constant",
    "plant_params",
    "to_recording",
]

FloatArray = npt.NDArray[np.float64]

PLANT_FACTORS: Mapping[str, float] = {
    "kr_nm_per_rad": 1.08,
    "cir_nms_per_rad": 0.85,
    "cie_nms_per_rad": 1.2,
    "contact_stiffness_n_per_m": 1.25,
    "contact_damping_ns_per_m": 0.8,
}
"""The plant's parameters relative to the manifest's nominal ones."""

PLANT_ACTUATOR: Mapping[str, float | int] = {
    "robot_coulomb_nm": 0.04,
    "environment_coulomb_nm": 0.2,
    "controller_period_s": 1e-3,
    "controller_delay_periods": 1,
    "velocity_average_samples": 2,
    "robot_torque_limit_nm": 0.8,
}
"""The plant's actuator terms (docs/actuator.md), absent from the nominal parameters: the robot
gearhead's and the plate drive's Coulomb levels, and the robot's EPOS loop (period, delay,
velocity averaging, torque limit)."""

SIM_RATE_HZ = 5000.0
"""Model 2 is sampled this finely, then resampled at each stream's own (jittered) times."""


def plant_params(nominal: RigParams, *, factors: Mapping[str, float] = PLANT_FACTORS,
                 actuator: Mapping[str, float | int] = PLANT_ACTUATOR) -> RigParams:
    """The true plant behind the emulated logs (module docstring); ``factors`` and ``actuator``
    replace :data:`PLANT_FACTORS` and :data:`PLANT_ACTUATOR` for another plant."""
    changes = {k: getattr(nominal, k) * f for k, f in factors.items()}
    return replace(nominal, **changes, cie_feedforward_nms_per_rad=nominal.cie_nms_per_rad
                   ).with_overrides(**actuator)


def emulate_signals(plant: RigParams, profile: DampingProfile, *, n_collisions: int,
                    variation: StrikeVariation) -> Signals:
    """Model 2 (``rigtwin.twin.physical.simulate_physical``) long enough for ``n_collisions``
    windows."""
    duration = plant.trajectory.duration_for(n_collisions) + 0.2
    return simulate_physical(plant, profile, duration_s=duration, variation=variation,
                             sample_rate_hz=SIM_RATE_HZ)


def peak_constant(signals: Signals, profile: Hyperbolic) -> list[float]:
    """Per collision: the hyperbolic damping at the angle of peak displacement (Table I)."""
    t, theta = signals.t_s, signals.theta_r_rad
    out = []
    for c in split_collisions(t, signals.force_n):
        if not c.complete:
            continue
        window = theta[c.i_on:c.i_end]
        theta0 = theta[c.i_on]
        k = int(np.argmax(np.abs(window - theta0)))
        out.append(profile.damping(float(window[k]), float(theta0)))
    return out


@dataclass(frozen=True, kw_only=True)
class Dress:
    """How one log's recording departs from the plant's signals."""

    seed: int
    joint_rate_hz: float = 1000.0
    load_cell_rate_hz: float = 1000.0
    stamp_jitter_s: float = 20e-6
    receive_latency_s: float = 300e-6
    clock_start_s: float = 1.77e9
    """Recorder clock at the start (epoch seconds for bags, PC monotonic seconds for CSV)."""
    load_cell_start_delay_s: float = 0.0
    """The load cell's first sample comes this long after the encoders' first sample."""
    velocity_noise_rad_s: float = 0.01
    torque_noise_nm: float = 0.002
    force_noise_n: float = 0.04
    quantise_encoders: bool = True
    extra: dict[str, Any] = field(default_factory=dict)


def _times(duration_s: float, rate_hz: float, jitter_s: float, start_s: float,
           rng: np.random.Generator) -> FloatArray:
    n = math.floor((duration_s - start_s) * rate_hz) - 1
    base = start_s + np.arange(n) / rate_hz
    # jitter below a tenth of the period keeps the stamps strictly increasing
    bound = 0.1 / rate_hz
    return base + np.clip(rng.normal(0.0, jitter_s, n), -bound, bound) if jitter_s else base


def _quantise(theta: FloatArray, step: float) -> FloatArray:
    return np.asarray(np.round(theta / step) * step, dtype=np.float64)


def to_recording(signals: Signals, plant: RigParams, dress: Dress) -> Recording:
    """The recording a logger would have made of ``signals`` (times on the recorder's clock)."""
    rng = np.random.default_rng(dress.seed)
    t = signals.t_s
    duration = float(t[-1])
    streams: dict[str, Any] = {}
    for name, theta, omega, motor in (
        ("robot", signals.theta_r_rad, signals.omega_r_rad_s, plant.robot_motor),
        ("environment", signals.theta_e_rad, signals.omega_e_rad_s, plant.environment_motor),
    ):
        ts = _times(duration, dress.joint_rate_hz, dress.stamp_jitter_s, 0.0, rng)
        th = np.interp(ts, t, theta)
        if dress.quantise_encoders:
            th = _quantise(th, float(motor.qc_to_rad(1.0)))
        om = np.interp(ts, t, omega) + rng.normal(0.0, dress.velocity_noise_rad_s, len(ts))
        effort = None
        if name == "robot":
            effort = np.interp(ts, t, signals.tau_r_nm) + rng.normal(0.0, dress.torque_noise_nm,
                                                                     len(ts))
        receive = ts + dress.receive_latency_s + np.abs(rng.normal(0.0, 50e-6, len(ts)))
        streams[name] = JointStream(t_s=dress.clock_start_s + ts, theta_rad=th, omega_rad_s=om,
                                    effort_nm=effort,
                                    receive_s=dress.clock_start_s + np.maximum.accumulate(
                                        receive))
    tf = _times(duration, dress.load_cell_rate_hz, dress.stamp_jitter_s,
                dress.load_cell_start_delay_s, rng)
    force = np.interp(tf, t, signals.force_n) + rng.normal(0.0, dress.force_noise_n, len(tf))
    receive = tf + dress.receive_latency_s + np.abs(rng.normal(0.0, 50e-6, len(tf)))
    load_cell = WrenchStream(t_s=dress.clock_start_s + tf, force_n=force,
                             receive_s=dress.clock_start_s + np.maximum.accumulate(receive))
    return Recording(robot=streams["robot"], environment=streams["environment"],
                     load_cell=load_cell, info={"seed": dress.seed})
