"""Model 2's actuator structure (docs/actuator.md): gearhead friction and the robot's EPOS loop.

Friction, per motor (robot and environment), on top of the viscous ``cir`` / ``cie``: Coulomb
friction with a Stribeck term,

    ``τf(ω) = sgn(ω)·L(ω)``,  ``L(ω) = Fc + (Fs − Fc)·exp(−(ω/vs)²)``  [N·m at the pinion],

``Fc`` the Coulomb level (``*_coulomb_nm``), ``Fs ≥ Fc`` the static breakaway torque
(``*_stribeck_nm``), ``vs`` the Stribeck velocity (``*_stribeck_velocity_rad_s``). The motor's
equation becomes ``J·θ̈ = τa − τf`` with ``τa`` the net torque of everything else (controller,
viscous friction, contact).

Stick-slip, and why this treatment
----------------------------------
At ``ω = 0`` friction is set-valued: any torque in ``[−Fs, Fs]`` that balances ``τa``. Both
realisations implement that exactly, so they agree with each other and a motor at rest stays at
rest (no chatter, no creep) while ``|τa| ≤ Fs``:

- **the ODE** (:mod:`rigtwin.twin.physical`): the non-smooth model itself (Filippov's solution),
  with events. Slipping in direction ``s = ±1``, ``J·θ̈ = τa − s·L(θ̇)``; when ``θ̇`` reaches 0 the
  motor sticks if ``|τa| ≤ Fs`` (then ``θ̇ = 0`` exactly, the friction equal to ``τa``) and
  otherwise slips on in the direction of ``τa``; stuck, it breaks away when ``|τa|`` reaches
  ``Fs``, in the direction of ``τa``;
- **a fixed time step** (the PyBullet twin, the batched robot side): implicit (Moreau) friction,
  :meth:`MotorFriction.step`. Without friction the step would give ``v* = v + h·τa/J``; with it
  ``v⁺ = v* − h·τf/J``, ``τf = clip(J·v*/h, −L, L)``, i.e.
  ``v⁺ = sgn(v*)·max(|v*| − h·L/J, 0)``. So ``|v⁺| ≤ |v*|`` with the same sign: friction only
  ever takes kinetic energy out of a step, never adds any (the energy property tests check it),
  and from rest under ``|τa| ≤ Fs`` the step returns ``v⁺ = 0`` exactly. As ``h → 0`` the stick
  test ``|v*| ≤ h·L/J`` from rest is ``|τa| ≤ L(0) = Fs``: the ODE's rule.

Rejected: a regularised (``tanh``) friction creeps at rest under any torque and is stiff for the
small ``vs`` of a gearhead; Karnopp's zero-velocity band needs a band width that is not a property
of the rig and chatters when the step is coarse against it.

The robot's EPOS loop (:class:`ControllerLoop`, :class:`HeldCommand`)
---------------------------------------------------------------------
With ``controller_period_s = T`` the controller is sampled: at each loop instant ``t_k = k·T``
it samples ``θr(t_k)``, ``θ̇r(t_k)``, averages the last ``N = velocity_average_samples`` velocity
samples (EPOS "velocity actual value averaged"), computes ``u_k = −kr·θr(t_k) − c(θr(t_k))·ω̄_k``,
clips it to ``±robot_torque_limit_nm``, and that command takes effect ``d =
controller_delay_periods`` periods later, held (zero-order hold) over ``[t_{k+d}, t_{k+d+1})``.
At a known frequency ``ω`` the command lags the continuous PD law by ``ω·(d + ½)·T`` (the hold
adds half a period) and the velocity term by ``(N − 1)/2`` periods more. Before the run's first
instant the loop's history is the start state (the robot has rested there: every velocity sample
``θ̇r(0)``, every pending command ``u_0``). ``c``'s θ0 is latched by the contact's inception as
without the loop (docs/rig.md). Without ``controller_period_s`` the controller is continuous and
only the torque limit applies.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from rigtwin.twin.damping import DampingProfile
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams

__all__ = [
    "ControllerLoop",
    "HeldCommand",
    "MotorFriction",
    "actuator_info",
    "steps_per_period",
]

FloatArray = npt.NDArray[np.float64]
Side = Literal["robot", "environment"]


@dataclass(frozen=True, kw_only=True)
class MotorFriction:
    """One motor's Coulomb–Stribeck friction ``τf = sgn(ω)·L(ω)`` (module docstring) [N·m].

    ``static_nm`` is ``Fs`` (``Fs = Fc`` when the manifest gives no ``*_stribeck_nm``);
    ``stribeck_velocity_rad_s`` is used only when ``Fs > Fc``.
    """

    coulomb_nm: float = 0.0
    static_nm: float = 0.0
    stribeck_velocity_rad_s: float = 1.0

    @classmethod
    def of(cls, params: RigParams, side: Side) -> MotorFriction:
        """The ``robot`` or ``environment`` motor's friction from ``params``' ``[rig]`` keys."""
        fc = float(getattr(params, f"{side}_coulomb_nm"))
        fs = getattr(params, f"{side}_stribeck_nm")
        vs = getattr(params, f"{side}_stribeck_velocity_rad_s")
        return cls(coulomb_nm=fc, static_nm=fc if fs is None else float(fs),
                   stribeck_velocity_rad_s=1.0 if vs is None else float(vs))

    @property
    def is_on(self) -> bool:
        """Whether there is any friction (``Fs > 0``; ``Fs ≥ Fc`` always)."""
        return self.static_nm > 0.0

    def level(self, omega_rad_s: float) -> float:
        """``L(ω) = Fc + (Fs − Fc)·exp(−(ω/vs)²)`` [N·m]: the friction's magnitude while slipping
        at ``ω``, ``Fs`` at rest."""
        hump = self.static_nm - self.coulomb_nm
        if hump == 0.0:
            return self.coulomb_nm
        x = omega_rad_s / self.stribeck_velocity_rad_s
        return self.coulomb_nm + hump * math.exp(-x * x)

    def level_array(self, omega_rad_s: FloatArray) -> FloatArray:
        """Vectorised :meth:`level`."""
        x = np.asarray(omega_rad_s, dtype=float) / self.stribeck_velocity_rad_s
        return np.asarray(self.coulomb_nm + (self.static_nm - self.coulomb_nm) * np.exp(-x * x))

    def at_rest(self, tau_applied_nm: float) -> float:
        """Friction at ``ω = 0`` under the net applied torque ``τa``: ``τa`` itself while
        ``|τa| ≤ Fs`` (stuck), else ``sgn(τa)·Fs`` (breaking away) [N·m]."""
        return min(max(tau_applied_nm, -self.static_nm), self.static_nm)

    def start(self, omega_rad_s: float, tau_applied_nm: float) -> float:
        """The friction torque at a run's first instant (the continuous model's value) [N·m]."""
        if omega_rad_s == 0.0:
            return self.at_rest(tau_applied_nm)
        return math.copysign(self.level(omega_rad_s), omega_rad_s)

    @staticmethod
    def step(v_half: float, tau_applied_nm: float, h_over_j: float,
             level_nm: float) -> tuple[float, bool]:
        """Implicit friction over one step (module docstring): ``(τf, stuck)``.

        ``v_half`` is the velocity the step starts from, ``h_over_j`` the step over the inertia
        (s/(kg·m²)), ``level_nm`` ``L`` at the current velocity. Applying ``τa − τf`` for the step
        gives ``v⁺ = sgn(v*)·max(|v*| − h·L/J, 0)`` with ``v* = v_half + h·τa/J``.
        """
        v_star = v_half + h_over_j * tau_applied_nm
        bound = h_over_j * level_nm
        if -bound <= v_star <= bound:
            return v_star / h_over_j, True
        return (level_nm if v_star > 0.0 else -level_nm), False


def implicit_friction_array(
    v_half: FloatArray, tau_applied_nm: FloatArray, h_over_j: FloatArray, level_nm: FloatArray,
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Vectorised :meth:`MotorFriction.step`: ``(τf, stuck)`` for many motors at once."""
    v_star = v_half + h_over_j * tau_applied_nm
    bound = h_over_j * level_nm
    stuck = np.abs(v_star) <= bound
    tau_f = np.where(stuck, v_star / h_over_j, np.copysign(level_nm, v_star))
    return np.asarray(tau_f), np.asarray(stuck)


@dataclass(frozen=True, kw_only=True)
class ControllerLoop:
    """The robot's EPOS loop (module docstring): period, delay, velocity averaging, limit."""

    period_s: float | None = None
    delay_periods: int = 0
    average_samples: int = 1
    torque_limit_nm: float | None = None

    @classmethod
    def of(cls, params: RigParams) -> ControllerLoop:
        return cls(period_s=params.controller_period_s,
                   delay_periods=params.controller_delay_periods,
                   average_samples=params.velocity_average_samples,
                   torque_limit_nm=params.robot_torque_limit_nm)

    @property
    def sampled(self) -> bool:
        """Whether the controller is sampled and held (``controller_period_s`` given)."""
        return self.period_s is not None

    @property
    def is_on(self) -> bool:
        return self.sampled or self.torque_limit_nm is not None

    def clip(self, tau_nm: float) -> float:
        """``τ`` limited to ``±robot_torque_limit_nm`` [N·m]."""
        limit = self.torque_limit_nm
        if limit is None:
            return tau_nm
        return min(max(tau_nm, -limit), limit)


def steps_per_period(period_s: float, dt_s: float, *, what: str) -> int:
    """How many time steps ``dt_s`` make one loop period; ``ParameterError`` unless whole."""
    ratio = period_s / dt_s
    steps = round(ratio)
    if steps < 1 or abs(ratio - steps) > 1e-6 * ratio:
        raise ParameterError(
            f"controller_period_s = {period_s!r} is not a whole number of {what} steps of "
            f"{dt_s!r} s; choose dt_s = controller_period_s / k (k a whole number) or a period "
            "that is a multiple of the step")
    return steps


class HeldCommand:
    """The EPOS loop's state over one run: velocity samples, the commands not yet in effect.

    :meth:`tick` at every loop instant, in order, returns the command (and the damping it used)
    held until the next instant.
    """

    def __init__(self, loop: ControllerLoop, kr_nm_per_rad: float,
                 profile: DampingProfile) -> None:
        self.loop = loop
        self.kr = kr_nm_per_rad
        self.profile = profile
        self._omegas: deque[float] = deque(maxlen=loop.average_samples)
        self._pending: deque[tuple[float, float]] = deque(maxlen=loop.delay_periods + 1)

    def tick(self, theta_r_rad: float, omega_r_rad_s: float,
             theta0_rad: float) -> tuple[float, float]:
        """Sample ``(θr, θ̇r)`` now; ``(u, c)``: the command in effect until the next instant
        [N·m] and the damping it was computed with [N·m·s/rad]."""
        first = not self._omegas
        if first:  # the history before the run: at rest in the start state
            self._omegas.extend([omega_r_rad_s] * self.loop.average_samples)
        else:
            self._omegas.append(omega_r_rad_s)
        mean = sum(self._omegas) / self.loop.average_samples
        c = self.profile.damping(theta_r_rad, theta0_rad)
        command = (self.loop.clip(-self.kr * theta_r_rad - c * mean), c)
        if first:
            self._pending.extend([command] * (self.loop.delay_periods + 1))
        else:
            self._pending.append(command)
        return self._pending[0]


def actuator_info(params: RigParams, *, replay: bool) -> dict[str, Any]:
    """The actuator terms in force, for ``Signals.info`` (empty when all are off)."""
    info: dict[str, Any] = {}
    sides: tuple[Side, ...] = ("robot",) if replay else ("robot", "environment")
    for side in sides:
        fr = MotorFriction.of(params, side)
        if fr.is_on:
            hump = fr.static_nm > fr.coulomb_nm
            info[f"{side}_friction"] = {
                "coulomb_nm": fr.coulomb_nm, "static_nm": fr.static_nm,
                "stribeck_velocity_rad_s": fr.stribeck_velocity_rad_s if hump else None}
    loop = ControllerLoop.of(params)
    if loop.is_on:
        info["controller"] = {"period_s": loop.period_s, "delay_periods": loop.delay_periods,
                              "velocity_average_samples": loop.average_samples,
                              "torque_limit_nm": loop.torque_limit_nm}
    return info
