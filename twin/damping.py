"""Robot damping profiles (paper §II eq. 1, §VI, Table I).

A profile maps the robot angle θr [rad] and the angle θ0 latched at the inception of the current
collision to the damping the PD controller uses as its derivative gain [N·m·s/rad].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams

__all__ = [
    "CONSTANT_KINDS",
    "PROFILE_KINDS",
    "Constant",
    "DampingProfile",
    "Hyperbolic",
    "ProfileKind",
    "make_profile",
]

class ProfileKind(StrEnum):
    """The profile of a condition, as a manifest and a dataset name it (Table I's three)."""

    HYPERBOLIC = "hyperbolic"
    MEDIUM_CONSTANT = "medium_constant"
    PEAK_CONSTANT = "peak_constant"


PROFILE_KINDS: tuple[ProfileKind, ...] = tuple(ProfileKind)
"""Every profile kind, hyperbolic first, then the medium and the peak constant (Table I)."""
CONSTANT_KINDS: tuple[ProfileKind, ...] = (ProfileKind.MEDIUM_CONSTANT, ProfileKind.PEAK_CONSTANT)
"""The kinds whose damping is one number (``damping_nms_per_rad``)."""


@runtime_checkable
class DampingProfile(Protocol):
    """The controller's damping as a function of the robot angle."""

    @property
    def latches(self) -> bool:
        """Whether the profile depends on θ0 (so the controller must latch it per collision)."""
        ...

    def damping(self, theta_r_rad: float, theta0_rad: float = 0.0) -> float:
        """Damping at ``theta_r_rad`` [N·m·s/rad]."""
        ...

    def damping_array(
        self, theta_r_rad: npt.ArrayLike, theta0_rad: npt.ArrayLike = 0.0
    ) -> npt.NDArray[np.float64]:
        """Vectorised :meth:`damping`."""
        ...


@dataclass(frozen=True, kw_only=True)
class Hyperbolic:
    """``ch(θ) = c0 + (cmax − c0)·(1 − exp(−η·|θ − θ0|))`` (paper eq. 1, θ0 per docs/rig.md)."""

    c0_nms_per_rad: float = 0.2
    cmax_nms_per_rad: float = 5.0
    eta: float = 0.5

    def __post_init__(self) -> None:
        if not (self.eta >= 0 and math.isfinite(self.eta)):
            raise ParameterError(f"hyperbolic profile: eta = {self.eta!r} must be finite and >= 0")
        if not 0 <= self.c0_nms_per_rad <= self.cmax_nms_per_rad:
            raise ParameterError(
                f"hyperbolic profile: need 0 <= c0 ({self.c0_nms_per_rad}) <= cmax "
                f"({self.cmax_nms_per_rad})"
            )

    @property
    def latches(self) -> bool:
        return True

    def damping(self, theta_r_rad: float, theta0_rad: float = 0.0) -> float:
        span = self.cmax_nms_per_rad - self.c0_nms_per_rad
        return self.c0_nms_per_rad + span * (
            1.0 - math.exp(-self.eta * abs(theta_r_rad - theta0_rad))
        )

    def damping_array(
        self, theta_r_rad: npt.ArrayLike, theta0_rad: npt.ArrayLike = 0.0
    ) -> npt.NDArray[np.float64]:
        diff = np.abs(np.asarray(theta_r_rad, dtype=float) - np.asarray(theta0_rad, dtype=float))
        span = self.cmax_nms_per_rad - self.c0_nms_per_rad
        return np.asarray(self.c0_nms_per_rad + span * (1.0 - np.exp(-self.eta * diff)))


@dataclass(frozen=True, kw_only=True)
class Constant:
    """Constant damping ``c`` (the peak and medium constants of Table I)."""

    c_nms_per_rad: float

    def __post_init__(self) -> None:
        if not (self.c_nms_per_rad >= 0 and math.isfinite(self.c_nms_per_rad)):
            raise ParameterError(
                f"constant profile: damping {self.c_nms_per_rad!r} must be finite and >= 0"
            )

    @property
    def latches(self) -> bool:
        return False

    def damping(self, theta_r_rad: float, theta0_rad: float = 0.0) -> float:
        return self.c_nms_per_rad

    def damping_array(
        self, theta_r_rad: npt.ArrayLike, theta0_rad: npt.ArrayLike = 0.0
    ) -> npt.NDArray[np.float64]:
        return np.full(np.shape(theta_r_rad), self.c_nms_per_rad, dtype=float)


def make_profile(
    kind: str,
    *,
    eta: float,
    params: RigParams,
    damping_nms_per_rad: float | None = None,
) -> Hyperbolic | Constant:
    """The profile of a condition ``(kind, eta)`` as the manifest states it (docs/logs.md).

    Constant profiles need ``damping_nms_per_rad``; the hyperbolic one takes ``c0`` and ``cmax``
    from ``params``.
    """
    if kind == ProfileKind.HYPERBOLIC:
        return Hyperbolic(
            c0_nms_per_rad=params.c0_nms_per_rad, cmax_nms_per_rad=params.cmax_nms_per_rad, eta=eta
        )
    if kind in CONSTANT_KINDS:
        if damping_nms_per_rad is None:
            raise ParameterError(f"profile {kind!r} needs damping_nms_per_rad")
        return Constant(c_nms_per_rad=damping_nms_per_rad)
    raise ParameterError(f"unknown profile {kind!r}; expected one of {', '.join(PROFILE_KINDS)}")
