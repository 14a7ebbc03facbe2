"""What every simulator returns, and the registry of simulators (twin, physical ODE, paper model).

A simulator takes parameters and returns :class:`Signals`, sampled uniformly; it does no I/O.
The pipeline turns a ``Signals`` into the canonical trial table, the same table a hardware log
becomes, so everything downstream treats twin runs and hardware alike.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from rigtwin.twin.damping import DampingProfile
from rigtwin.twin.errors import SignalsError
from rigtwin.twin.params import RigParams
from rigtwin.twin.variation import StrikeVariation

__all__ = [
    "SIGNAL_COLUMNS",
    "PrescribedMotion",
    "Signals",
    "Simulator",
]

FloatArray = npt.NDArray[np.float64]

SIGNAL_COLUMNS: tuple[str, ...] = (
    "t_s",
    "theta_r_rad",
    "omega_r_rad_s",
    "theta_e_rad",
    "omega_e_rad_s",
    "force_n",
    "tau_r_nm",
    "damping_nms_per_rad",
)
"""The per-sample columns, in the order of the canonical trial table."""


@dataclass(frozen=True, kw_only=True, eq=False)
class Signals:
    """Uniformly sampled signals of one run (or one log), SI units in the names.

    ``force_n`` is the load cell's reading (compressive positive); ``tau_r_nm`` the robot
    controller's commanded torque at the pinion; ``damping_nms_per_rad`` the damping the robot
    controller applied. ``info`` holds what the simulator wants recorded (model, time step, …).
    """

    t_s: FloatArray
    theta_r_rad: FloatArray
    omega_r_rad_s: FloatArray
    theta_e_rad: FloatArray
    omega_e_rad_s: FloatArray
    force_n: FloatArray
    tau_r_nm: FloatArray
    damping_nms_per_rad: FloatArray
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.t_s)
        for name in SIGNAL_COLUMNS:
            if len(getattr(self, name)) != n:
                raise SignalsError(
                    f"Signals.{name} has {len(getattr(self, name))} samples, t_s {n}")

    def __len__(self) -> int:
        return len(self.t_s)

    def columns(self) -> dict[str, FloatArray]:
        """The per-sample columns as a mapping, in ``SIGNAL_COLUMNS`` order."""
        return {name: getattr(self, name) for name in SIGNAL_COLUMNS}


@dataclass(frozen=True, kw_only=True, eq=False)
class PrescribedMotion:
    """A recorded plate motion that drives the environment in a replay (θe and θ̇e over time)."""

    t_s: FloatArray
    theta_e_rad: FloatArray
    omega_e_rad_s: FloatArray

    def at(self, t: float) -> tuple[float, float]:
        """Linear interpolation of (θe, θ̇e) at ``t`` [s]; held at the ends."""
        return (
            float(np.interp(t, self.t_s, self.theta_e_rad)),
            float(np.interp(t, self.t_s, self.omega_e_rad_s)),
        )


class Simulator(Protocol):
    """One model of the rig. ``name`` is the ``source`` its runs carry (twin, physical, …)."""

    name: str

    def __call__(
        self,
        params: RigParams,
        profile: DampingProfile,
        *,
        duration_s: float,
        variation: StrikeVariation | None = None,
        sample_rate_hz: float = 1000.0,
        prescribed: PrescribedMotion | None = None,
    ) -> Signals: ...


SimulatorFactory = Callable[[], Simulator]
