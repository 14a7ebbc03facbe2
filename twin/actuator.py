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
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from rigtwin.twin.damping import DampingProfile
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams

__all__ = [
    "ControllerLoop",
    "FixedStepFriction",
    "FrictionArrays",
    "HeldCommand",
    "MotorFriction",
    "actuator_info",
    "steps_per_period",
]

FloatArray = npt.NDArray[np.float64]
Side = Literal["robot", "environment"]


Law = Literal["stick_slip", "smooth", "lugre"]


@dataclass(frozen=True, kw_only=True)
class MotorFriction:
    """One motor's friction (module docstring, docs/actuator.md "Friction laws") [N·m].

    The level ``L(ω) = Fc + (Fs − Fc)·exp(−(ω/vs)²)`` is shared by three laws:

    - ``stick_slip`` (default): ``τf = sgn(ω)·L(ω)``, set-valued at rest (exact stick-slip);
    - ``smooth`` (``width_rad_s`` = ``w``): ``τf = tanh(ω/w)·L(ω)``, no sticking: a smooth
      transition of width ``w`` through zero velocity;
    - ``lugre`` (``bristle_stiffness_nm_per_rad`` = ``σ0``): the LuGre model, a bristle state
      ``z`` [rad] with ``ż = ω − σ0·|ω|·z / L(ω)`` and ``τf = σ0·z + σ1·ż``
      (``bristle_damping_nms_per_rad`` = ``σ1``). In steady sliding ``σ0·z = sgn(ω)·L(ω)``,
      the stick-slip law's value; at rest it is a spring of stiffness ``σ0`` (pre-sliding).
      With ``Fs = Fc`` and ``σ1 = 0`` it is Dahl's model.

    ``static_nm`` is ``Fs`` (``Fs = Fc`` when the manifest gives no ``*_stribeck_nm``);
    ``stribeck_velocity_rad_s`` is used only when ``Fs > Fc``.
    """

    coulomb_nm: float = 0.0
    static_nm: float = 0.0
    stribeck_velocity_rad_s: float = 1.0
    width_rad_s: float | None = None
    bristle_stiffness_nm_per_rad: float | None = None
    bristle_damping_nms_per_rad: float = 0.0

    @classmethod
    def of(cls, params: RigParams, side: Side) -> MotorFriction:
        """The ``robot`` or ``environment`` motor's friction from ``params``' ``[rig]`` keys."""
        fc = float(getattr(params, f"{side}_coulomb_nm"))
        fs = getattr(params, f"{side}_stribeck_nm")
        vs = getattr(params, f"{side}_stribeck_velocity_rad_s")
        s1 = getattr(params, f"{side}_bristle_damping_nms_per_rad")
        return cls(coulomb_nm=fc, static_nm=fc if fs is None else float(fs),
                   stribeck_velocity_rad_s=1.0 if vs is None else float(vs),
                   width_rad_s=getattr(params, f"{side}_friction_width_rad_s"),
                   bristle_stiffness_nm_per_rad=getattr(
                       params, f"{side}_bristle_stiffness_nm_per_rad"),
                   bristle_damping_nms_per_rad=0.0 if s1 is None else float(s1))

    @property
    def is_on(self) -> bool:
        """Whether there is any friction (``Fs > 0``; ``Fs ≥ Fc`` always)."""
        return self.static_nm > 0.0

    @property
    def law(self) -> Law:
        """``stick_slip``, ``smooth`` or ``lugre`` (class docstring)."""
        if self.width_rad_s is not None:
            return "smooth"
        if self.bristle_stiffness_nm_per_rad is not None:
            return "lugre"
        return "stick_slip"

    @property
    def sticks(self) -> bool:
        """Whether the motor has the set-valued stick-slip law (on, and neither smooth nor
        dynamic): the ODE's switching events and the implicit step apply to it alone."""
        return self.is_on and self.law == "stick_slip"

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

    def steady(self, omega_rad_s: float) -> float:
        """The friction in steady sliding at ``ω`` [N·m]: ``sgn(ω)·L(ω)`` for the stick-slip
        and LuGre laws (LuGre's bristles at rest relative to ``ω``), ``tanh(ω/w)·L(ω)`` for
        the smooth one."""
        if self.width_rad_s is not None:
            return math.tanh(omega_rad_s / self.width_rad_s) * self.level(omega_rad_s)
        if omega_rad_s == 0.0:
            return 0.0
        return math.copysign(self.level(omega_rad_s), omega_rad_s)

    def smooth(self, omega_rad_s: float) -> tuple[float, float]:
        """The smooth law's ``(τf(ω), dτf/dω)`` [N·m, N·m·s/rad]."""
        w = self.width_rad_s
        assert w is not None
        t = math.tanh(omega_rad_s / w)
        hump = self.static_nm - self.coulomb_nm
        if hump == 0.0:
            return t * self.coulomb_nm, (1.0 - t * t) / w * self.coulomb_nm
        x = omega_rad_s / self.stribeck_velocity_rad_s
        e = hump * math.exp(-x * x)
        level = self.coulomb_nm + e
        dlevel = -2.0 * x / self.stribeck_velocity_rad_s * e
        return t * level, (1.0 - t * t) / w * level + t * dlevel

    def bristle_rate(self, omega_rad_s: float, z_rad: float) -> float:
        """LuGre's ``ż = ω − σ0·|ω|·z / L(ω)`` [rad/s]."""
        s0 = self.bristle_stiffness_nm_per_rad
        assert s0 is not None
        level = self.level(omega_rad_s)
        if level <= 0.0:
            return omega_rad_s
        return omega_rad_s - s0 * abs(omega_rad_s) * z_rad / level

    def bristle_torque(self, omega_rad_s: float, z_rad: float) -> float:
        """LuGre's friction ``σ0·z + σ1·ż`` [N·m]."""
        s0 = self.bristle_stiffness_nm_per_rad
        assert s0 is not None
        return s0 * z_rad + self.bristle_damping_nms_per_rad * self.bristle_rate(omega_rad_s,
                                                                                 z_rad)

    def bristle_start(self, omega_rad_s: float) -> float:
        """The bristle state at a run's first instant [rad]: relaxed (0) at rest, in steady
        sliding (``sgn(ω)·L(ω)/σ0``) when moving."""
        s0 = self.bristle_stiffness_nm_per_rad
        assert s0 is not None
        return self.steady(omega_rad_s) / s0

    def start(self, omega_rad_s: float, tau_applied_nm: float) -> float:
        """The friction torque at a run's first instant (the continuous model's value) [N·m]."""
        if self.law == "smooth":
            return self.smooth(omega_rad_s)[0]
        if self.law == "lugre":
            return self.steady(omega_rad_s)
        if omega_rad_s == 0.0:
            return self.at_rest(tau_applied_nm)
        return math.copysign(self.level(omega_rad_s), omega_rad_s)

    def at_rest(self, tau_applied_nm: float) -> float:
        """Friction at ``ω = 0`` under the net applied torque ``τa``: ``τa`` itself while
        ``|τa| ≤ Fs`` (stuck), else ``sgn(τa)·Fs`` (breaking away) [N·m]."""
        return min(max(tau_applied_nm, -self.static_nm), self.static_nm)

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

    def smooth_step(self, v_half: float, tau_applied_nm: float, h_over_j: float,
                    omega_rad_s: float) -> float:
        """The smooth law over one fixed step, linearly implicit (docs/actuator.md): the
        friction at the step's mid velocity ``u = (v_half + v⁺)/2``, linearised about the
        velocity ``ω`` at ``t_n``: ``τf = τf(ω) + s·(u − ω)``, ``s = max(dτf/dω, 0)``, solved
        with the step itself, so a narrow width (a steep law) cannot make the step unstable
        [N·m]."""
        tf, slope = self.smooth(omega_rad_s)
        slope = max(slope, 0.0)
        k = 0.5 * h_over_j
        u = (v_half + k * (tau_applied_nm - tf + slope * omega_rad_s)) / (1.0 + k * slope)
        return tf + slope * (u - omega_rad_s)

    def bristle_step(self, z_rad: float, omega_rad_s: float, dt_s: float) -> tuple[float, float]:
        """LuGre over one fixed step at the velocity ``ω`` of ``t_n``: the bristle state a step
        on (``z`` is staggered, as the velocity: ``t_{n−½} → t_{n+½}``), exact for constant
        ``ω`` (``ż = ω − a·z``, ``a = σ0·|ω|/L``: ``z⁺ = z + (ω − a·z)·h·φ(a·h)``,
        ``φ(x) = (1 − e^{−x})/x``), and the step's friction ``σ0·(z + z⁺)/2 + σ1·(z⁺ − z)/h``:
        ``(τf, z⁺)``."""
        s0 = self.bristle_stiffness_nm_per_rad
        assert s0 is not None
        level = self.level(omega_rad_s)
        a = s0 * abs(omega_rad_s) / level if level > 0.0 else 0.0
        x = a * dt_s
        phi = -math.expm1(-x) / x if x > 1e-12 else 1.0
        z_next = z_rad + (omega_rad_s - a * z_rad) * dt_s * phi
        tf = s0 * 0.5 * (z_rad + z_next) + self.bristle_damping_nms_per_rad * (
            z_next - z_rad) / dt_s
        return tf, z_next


class FixedStepFriction:
    """One motor's friction over one run of fixed steps (the PyBullet twin's loop), its law chosen
    once: the loop makes one call a step, whichever the law, and never tests which it is.

    :attr:`step` is the law's step, ``(v_half, τa, ω) → (τf, stuck)``: ``v_half`` the velocity
    the step starts from (half a step behind ``t_n``), ``τa`` the net torque of everything else
    on the motor, ``ω`` the velocity at ``t_n``. The stick-slip law is :meth:`MotorFriction.step`
    at ``L(ω)`` (``stuck`` when it holds the motor), the smooth law
    :meth:`MotorFriction.smooth_step`, the LuGre law :meth:`MotorFriction.bristle_step` with the
    bristle state kept here, staggered like the velocity, from
    :meth:`MotorFriction.bristle_start` of the run's start velocity. The run's first step is
    :meth:`first`.
    """

    def __init__(self, friction: MotorFriction, *, h_over_j: float, dt_s: float,
                 omega0_rad_s: float) -> None:
        self.friction = friction
        self.h_over_j = h_over_j
        self.dt_s = dt_s
        self.z_rad = friction.bristle_start(omega0_rad_s) if friction.law == "lugre" else 0.0
        steps: dict[Law, Callable[[float, float, float], tuple[float, bool]]] = {
            "stick_slip": self._stick_slip, "smooth": self._smooth, "lugre": self._lugre}
        self.step = steps[friction.law]

    def first(self, omega_rad_s: float, tau_applied_nm: float,
              kick: float) -> tuple[float, bool, float]:
        """The run's first step: ``(τf, stuck, v_half)``, ``v_half = ω − kick·(τa − τf0)`` the
        velocity the staggered integration starts from (``kick = h/(2·J)``) with ``τf0`` the
        continuous model's friction at ``ω`` (:meth:`MotorFriction.start`). The stick-slip law
        then steps from ``v_half``; the smooth and LuGre laws apply ``τf0`` (the bristles
        advance over the step)."""
        f = self.friction
        tf = f.start(omega_rad_s, tau_applied_nm)
        v_half = omega_rad_s - kick * (tau_applied_nm - tf)
        if f.law == "stick_slip":
            tf, stuck = self._stick_slip(v_half, tau_applied_nm, omega_rad_s)
            return tf, stuck, v_half
        if f.law == "lugre":
            self.z_rad = f.bristle_step(self.z_rad, omega_rad_s, self.dt_s)[1]
        return tf, False, v_half

    def _stick_slip(self, v_half: float, tau_applied_nm: float,
                    omega_rad_s: float) -> tuple[float, bool]:
        return MotorFriction.step(v_half, tau_applied_nm, self.h_over_j,
                                  self.friction.level(omega_rad_s))

    def _smooth(self, v_half: float, tau_applied_nm: float,
                omega_rad_s: float) -> tuple[float, bool]:
        return self.friction.smooth_step(v_half, tau_applied_nm, self.h_over_j,
                                         omega_rad_s), False

    def _lugre(self, v_half: float, tau_applied_nm: float,
               omega_rad_s: float) -> tuple[float, bool]:
        tf, self.z_rad = self.friction.bristle_step(self.z_rad, omega_rad_s, self.dt_s)
        return tf, False


def implicit_friction_array(
    v_half: FloatArray, tau_applied_nm: FloatArray, h_over_j: FloatArray, level_nm: FloatArray,
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Vectorised :meth:`MotorFriction.step`: ``(τf, stuck)`` for many motors at once."""
    v_star = v_half + h_over_j * tau_applied_nm
    bound = h_over_j * level_nm
    stuck = np.abs(v_star) <= bound
    tau_f = np.where(stuck, v_star / h_over_j, np.copysign(level_nm, v_star))
    return np.asarray(tau_f), np.asarray(stuck)


class FrictionArrays:
    """Many motors' friction laws (:class:`MotorFriction`) as columns, for a batch: each law's
    rows, and :meth:`MotorFriction.smooth_step` and :meth:`MotorFriction.bristle_step`
    vectorised (the same operations, so a row's numbers are the scalar ones)."""

    def __init__(self, frictions: Sequence[MotorFriction]) -> None:
        laws = [f.law for f in frictions]
        on = np.array([f.is_on for f in frictions], dtype=bool)
        self.sticks = on & np.array([law == "stick_slip" for law in laws])
        self.smooth_rows = on & np.array([law == "smooth" for law in laws])
        self.lugre_rows = on & np.array([law == "lugre" for law in laws])
        self.any_smooth = bool(self.smooth_rows.any())
        self.any_lugre = bool(self.lugre_rows.any())
        self.fc = np.array([f.coulomb_nm for f in frictions])
        self.hump = np.array([f.static_nm - f.coulomb_nm for f in frictions])
        self.inv_vs = np.array([1.0 / f.stribeck_velocity_rad_s for f in frictions])
        self.inv_w = np.array([0.0 if f.width_rad_s is None else 1.0 / f.width_rad_s
                               for f in frictions])
        self.s0 = np.array([f.bristle_stiffness_nm_per_rad or 0.0 for f in frictions])
        self.s1 = np.array([f.bristle_damping_nms_per_rad for f in frictions])

    def level(self, omega: FloatArray) -> FloatArray:
        """``L(ω)`` of every row [N·m]."""
        return np.asarray(self.fc + self.hump * np.exp(-np.square(omega * self.inv_vs)))

    def smooth_step(self, v_half: FloatArray, tau_applied: FloatArray, h_over_j: FloatArray,
                    omega: FloatArray) -> FloatArray:
        """:meth:`MotorFriction.smooth_step` of every row (0 where the law is not smooth)."""
        t = np.tanh(omega * self.inv_w)
        e = self.hump * np.exp(-np.square(omega * self.inv_vs))
        level = self.fc + e
        tf = t * level
        slope = np.maximum((1.0 - t * t) * self.inv_w * level
                           - t * 2.0 * omega * np.square(self.inv_vs) * e, 0.0)
        k = 0.5 * h_over_j
        u = (v_half + k * (tau_applied - tf + slope * omega)) / (1.0 + k * slope)
        return np.where(self.smooth_rows, tf + slope * (u - omega), 0.0)

    def bristle_step(self, z: FloatArray, omega: FloatArray, dt_s: float
                     ) -> tuple[FloatArray, FloatArray]:
        """:meth:`MotorFriction.bristle_step` of every row: ``(τf, z⁺)`` (0 and ``z`` where the
        law is not LuGre)."""
        level = self.level(omega)
        safe = np.where(level > 0.0, level, 1.0)
        a = np.where(level > 0.0, self.s0 * np.abs(omega) / safe, 0.0)
        x = a * dt_s
        big = x > 1e-12
        phi = np.where(big, -np.expm1(-x) / np.where(big, x, 1.0), 1.0)
        z_next = z + (omega - a * z) * dt_s * phi
        tf = self.s0 * 0.5 * (z + z_next) + self.s1 * (z_next - z) / dt_s
        return (np.where(self.lugre_rows, tf, 0.0),
                np.asarray(np.where(self.lugre_rows, z_next, z)))

    def bristle_start(self, omega: FloatArray) -> FloatArray:
        """:meth:`MotorFriction.bristle_start` of every row (0 where not LuGre)."""
        steady = np.sign(omega) * self.level(omega)
        return np.where(self.lugre_rows, steady / np.where(self.s0 > 0, self.s0, 1.0), 0.0)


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
            if fr.law != "stick_slip":  # the default law's record stays as it was
                info[f"{side}_friction"].update({
                    "law": fr.law, "width_rad_s": fr.width_rad_s,
                    "bristle_stiffness_nm_per_rad": fr.bristle_stiffness_nm_per_rad,
                    "bristle_damping_nms_per_rad": fr.bristle_damping_nms_per_rad})
    loop = ControllerLoop.of(params)
    if loop.is_on:
        info["controller"] = {"period_s": loop.period_s, "delay_periods": loop.delay_periods,
                              "velocity_average_samples": loop.average_samples,
                              "torque_limit_nm": loop.torque_limit_nm}
    return info
