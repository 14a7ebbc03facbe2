"""Plants beyond every structure ``rigtwin identify`` fits: Model 2 with laws the twin lacks.

The identification's candidates (docs/actuator.md) are Model 2 with viscous, Coulomb and
Coulomb–Stribeck gearhead friction and the EPOS loop. A real rig may differ from all of them. This
module emulates such a rig, so that the fit's verdict on whether the twin explains the logs
(``identification.json["adequacy"]``) and its intervals can be tested against a known truth. Any
of these laws, each off by default, on top of Model 2 (docs/rig.md):

- **friction per joint** (:class:`FrictionLaw`, robot and plate, beside the viscous ``cir``,
  ``cie``): ``tanh``, a smooth Coulomb level ``Fc·tanh(ω/w)`` reached over a width ``w``, as
  pre-sliding and lubrication make it on a gearhead; ``dahl``, a dynamic friction
  ``τ = σ0·z``, ``ż = ω·(1 − σ0·z·sgn(ω)/Fc)`` (Dahl's model, exponent 1); ``lugre``, the LuGre
  model ``τ = σ0·z + σ1·ż``, ``ż = ω − σ0·|ω|·z/g(ω)``,
  ``g(ω) = Fc + (Fs − Fc)·exp(−(ω/vs)²)``. The bristle state ``z`` is stepped implicitly
  (``z⁺ = (z + h·ω)/(1 + h·σ0·|ω|/g)``), so a stiff bristle stays stable at the step;
- **a compliant gearhead** (:class:`Gearhead`): the robot is two bodies, the motor with its
  pinion (``robot_rotor_inertia_kgm2 + pinion_inertia_kgm2``) and the carriage
  (``robot_mass_kg·r²``), coupled by a spring and damper with an optional backlash (a dead zone
  of ``±backlash_rad``, no torque across the gap). The encoder reads the motor side, and the
  controller closes its loop on it; the contact is on the carriage's side;
- **a Hunt–Crossley contact** (:class:`ContactLaw`): ``F = kc·δ0·(δ/δ0)ⁿ + dc·(δ/δ0)ⁿ·δ̇``
  while positive, equal to Model 2's linear law at the reference depth ``δ0``;
- **load-cell dynamics**: the reading is the contact force through a first-order low-pass of
  time constant ``load_cell_time_constant_s``;
- **the EPOS loop** as docs/actuator.md has it (``controller_period_s``, delay, averaging,
  torque limit in the plant's ``params``), closed on the encoder's reading.

The state is stepped by semi-implicit Euler at ``step_s`` (0.1 ms by default, ten steps per
loop period) and sampled at the log's rate. With every law off the result is Model 2: it agrees
with the scipy ODE (:mod:`rigtwin.twin.physical`) to the step's accuracy (a test checks the
peak forces to 0.5 %). Strike-to-strike variation (``kc``, ``dc``, ``cie``, the contact offset
``ε``) comes from the twin's own :class:`rigtwin.twin.model2.CycleSchedule`, so it is the
variation the shipped campaign has. The physics has no I/O: signals in, signals out.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from rigtwin.twin.damping import DampingProfile
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.model2 import CycleSchedule
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import Signals
from rigtwin.twin.variation import StrikeVariation

__all__ = ["ContactLaw", "FrictionLaw", "Gearhead", "UnseenPlant", "simulate_unseen"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class FrictionLaw:
    """One joint's friction beyond its viscous term [N·m at the pinion] (module docstring)."""

    kind: Literal["tanh", "dahl", "lugre"]
    coulomb_nm: float
    width_rad_s: float = 0.02
    """``tanh``: the velocity over which the level is reached (``τ = Fc·tanh(ω/w)``)."""
    bristle_stiffness_nm_per_rad: float = 500.0
    """``dahl``, ``lugre``: ``σ0``; the pre-sliding displacement is about ``Fc/σ0``."""
    bristle_damping_nms_per_rad: float = 0.0
    """``lugre``: ``σ1``."""
    static_nm: float | None = None
    """``lugre``: ``Fs ≥ Fc`` (``None``: ``Fc``)."""
    stribeck_velocity_rad_s: float = 0.05
    """``lugre``: ``vs``."""

    def __post_init__(self) -> None:
        if self.kind not in ("tanh", "dahl", "lugre"):
            raise ParameterError(f"friction kind {self.kind!r}: use tanh, dahl or lugre")
        if not self.coulomb_nm > 0:
            raise ParameterError(f"coulomb_nm = {self.coulomb_nm!r} must be > 0")
        if self.static_nm is not None and self.static_nm < self.coulomb_nm:
            raise ParameterError(f"static_nm = {self.static_nm!r} must be >= coulomb_nm")

    def level(self, omega: float) -> float:
        """LuGre's ``g(ω)``; Dahl's ``Fc`` [N·m]."""
        fs = self.coulomb_nm if self.static_nm is None else self.static_nm
        if self.kind != "lugre" or fs == self.coulomb_nm:
            return self.coulomb_nm
        x = omega / self.stribeck_velocity_rad_s
        return self.coulomb_nm + (fs - self.coulomb_nm) * math.exp(-x * x)

    def step(self, omega: float, z: float, h: float) -> tuple[float, float]:
        """``(τ, z⁺)``: the friction torque over a step of ``h`` at velocity ``omega``, and the
        bristle state after it (``z`` unused by ``tanh``)."""
        if self.kind == "tanh":
            return self.coulomb_nm * math.tanh(omega / self.width_rad_s), z
        s0 = self.bristle_stiffness_nm_per_rad
        z_new = (z + h * omega) / (1.0 + h * s0 * abs(omega) / self.level(omega))
        tau = s0 * z_new
        if self.kind == "lugre":
            tau += self.bristle_damping_nms_per_rad * (z_new - z) / h
        return tau, z_new


@dataclass(frozen=True, kw_only=True)
class Gearhead:
    """A compliant robot drive between motor and carriage, encoder on the motor side."""

    stiffness_nm_per_rad: float
    damping_nms_per_rad: float = 0.05
    backlash_rad: float = 0.0
    """Half the gap: no torque while ``|θm − θl| ≤ backlash_rad``."""

    def torque(self, phi: float, dphi: float) -> float:
        """The coupling torque at twist ``phi`` and twist rate ``dphi`` [N·m]."""
        b = self.backlash_rad
        if phi > b:
            return self.stiffness_nm_per_rad * (phi - b) + self.damping_nms_per_rad * dphi
        if phi < -b:
            return self.stiffness_nm_per_rad * (phi + b) + self.damping_nms_per_rad * dphi
        return 0.0


@dataclass(frozen=True, kw_only=True)
class ContactLaw:
    """The load cell's contact: ``linear`` (Model 2) or ``hunt_crossley`` (module docstring)."""

    kind: Literal["linear", "hunt_crossley"] = "linear"
    exponent: float = 1.5
    reference_depth_m: float = 5e-3

    def force(self, kc: float, dc: float, delta: float, ddelta: float) -> float:
        """The contact force at penetration ``delta`` [m] and its rate [m/s] (0 when apart or
        pulling) [N]."""
        if delta <= 0.0:
            return 0.0
        if self.kind == "linear":
            return max(0.0, kc * delta + dc * ddelta)
        g = (delta / self.reference_depth_m) ** self.exponent
        return max(0.0, kc * self.reference_depth_m * g + dc * g * ddelta)


@dataclass(frozen=True, kw_only=True)
class UnseenPlant:
    """A plant: Model 2's ``params`` (its viscous terms, contact, EPOS loop keys; hard
    Coulomb–Stribeck friction keys are not read) and the laws beyond it."""

    params: RigParams
    robot_friction: FrictionLaw | None = None
    environment_friction: FrictionLaw | None = None
    gearhead: Gearhead | None = None
    contact: ContactLaw = field(default_factory=ContactLaw)
    load_cell_time_constant_s: float = 0.0

    @property
    def laws(self) -> list[str]:
        """What is beyond Model 2, in words (for a test's message)."""
        out = []
        if self.robot_friction:
            out.append(f"robot {self.robot_friction.kind} friction")
        if self.environment_friction:
            out.append(f"plate {self.environment_friction.kind} friction")
        if self.gearhead:
            out.append("compliant gearhead" + (" with backlash" if self.gearhead.backlash_rad
                                               else ""))
        if self.contact.kind != "linear":
            out.append(f"{self.contact.kind} contact")
        if self.load_cell_time_constant_s:
            out.append("load-cell low-pass")
        if self.params.controller_period_s:
            out.append("EPOS loop")
        return out


def simulate_unseen(plant: UnseenPlant, profile: DampingProfile, *, duration_s: float,
                    variation: StrikeVariation | None = None, sample_rate_hz: float = 1000.0,
                    step_s: float = 1e-4) -> Signals:
    """Run ``plant`` for ``duration_s`` under ``profile`` (θ0 latched at each collision's
    inception, as in docs/rig.md) and sample it at ``sample_rate_hz``: the encoder's θr and θ̇r
    (the motor side's with a gearhead), the plate's θe, θ̇e, the load cell's reading, the
    command in effect and the damping."""
    p = plant.params
    per_sample = round(1.0 / (sample_rate_hz * step_s))
    if per_sample < 1 or abs(per_sample * step_s * sample_rate_hz - 1.0) > 1e-9:
        raise ParameterError(f"step_s = {step_s!r} must divide the sample period "
                             f"1/{sample_rate_hz:g} s")
    h = step_s
    per_tick = 0
    if p.controller_period_s is not None:
        per_tick = round(p.controller_period_s / h)
        if per_tick < 1 or abs(per_tick * h - p.controller_period_s) > 1e-9 * h:
            raise ParameterError(f"controller_period_s = {p.controller_period_s!r} must be a "
                                 f"whole number of steps of {h!r} s")
    n_out = math.floor(duration_s * sample_rate_hz + 1e-9) + 1
    n_steps = (n_out - 1) * per_sample
    schedule = CycleSchedule.build(p, variation, duration_s)
    starts = schedule.starts_s
    traj = p.trajectory
    r = p.pinion_radius_m
    kr, cir, ke, ce, cff = (p.kr_nm_per_rad, p.cir_nms_per_rad, p.ke_nm_per_rad,
                            p.ce_nms_per_rad, p.cie_ff_nms_per_rad)
    je = p.Je_kgm2
    gear = plant.gearhead
    jm = p.robot_rotor_inertia_kgm2 + p.pinion_inertia_kgm2 if gear else p.Jr_kgm2
    jl = p.robot_mass_kg * r * r
    fr, fe, contact = plant.robot_friction, plant.environment_friction, plant.contact
    limit = p.robot_torque_limit_nm
    tau_lc = plant.load_cell_time_constant_s
    lc_gain = h / (tau_lc + h) if tau_lc > 0 else 1.0

    th_m = om_m = 0.0          # motor side (the whole robot without a gearhead)
    th_l = om_l = 0.0          # carriage side (with a gearhead)
    th_e, om_e = traj.theta(0.0), traj.omega(0.0)
    z_r = z_e = 0.0
    reading = 0.0
    theta0, in_collision = 0.0, False
    seg = 0
    vals = schedule.values[0]
    velocities: deque[float] = deque([0.0] * p.velocity_average_samples,
                                     maxlen=p.velocity_average_samples)
    pending: deque[float] = deque()
    u_held = 0.0
    c_held = profile.damping(0.0, 0.0)

    def command(theta: float, omega: float) -> tuple[float, float]:
        c = profile.damping(theta, theta0)
        u = -kr * theta - c * omega
        if limit is not None:
            u = min(max(u, -limit), limit)
        return u, c

    if per_tick:
        u0, c_held = command(0.0, 0.0)
        pending.extend([u0] * p.controller_delay_periods)
    out = np.zeros((8, n_out))
    for k in range(n_steps + 1):
        t = k * h
        while seg + 1 < len(starts) and t >= starts[seg + 1]:
            seg += 1
            vals = schedule.values[seg]
        th_c = th_l if gear else th_m
        om_c = om_l if gear else om_m
        delta = r * (th_c - th_e + vals.offset_rad)
        if delta > 0.0 and not in_collision:
            in_collision, theta0 = True, th_m
        elif delta <= 0.0:
            in_collision = False
        force = contact.force(vals.kc_n_per_m, vals.dc_ns_per_m, delta, r * (om_c - om_e))
        if per_tick and k % per_tick == 0:
            velocities.append(om_m)
            u_k, c_k = command(th_m, sum(velocities) / len(velocities))
            pending.append(u_k)
            u_held = pending.popleft()
            c_held = c_k
        elif not per_tick:
            u_held, c_held = command(th_m, om_m)
        reading += lc_gain * (force - reading)
        if k % per_sample == 0:
            out[:, k // per_sample] = (t, th_m, om_m, th_e, om_e, reading, u_held, c_held)
        if k == n_steps:
            break
        tau_fr, z_r = fr.step(om_m, z_r, h) if fr else (0.0, z_r)
        tau_fe, z_e = fe.step(om_e, z_e, h) if fe else (0.0, z_e)
        t_cmd_e = ke * (traj.theta(t) - th_e) + ce * (traj.omega(t) - om_e) + cff * traj.omega(t)
        acc_e = (t_cmd_e - vals.cie_nms_per_rad * om_e + r * force - tau_fe) / je
        if gear:
            tau_g = gear.torque(th_m - th_l, om_m - om_l)
            acc_m = (u_held - cir * om_m - tau_fr - tau_g) / jm
            acc_l = (tau_g - r * force) / jl
            om_l += h * acc_l
            th_l += h * om_l
        else:
            acc_m = (u_held - cir * om_m - tau_fr - r * force) / jm
        om_m += h * acc_m
        th_m += h * om_m
        om_e += h * acc_e
        th_e += h * om_e
    return Signals(t_s=np.arange(n_out, dtype=float) / sample_rate_hz, theta_r_rad=out[1],
                   omega_r_rad_s=out[2], theta_e_rad=out[3], omega_e_rad_s=out[4],
                   force_n=out[5], tau_r_nm=out[6], damping_nms_per_rad=out[7],
                   info={"model": "unseen plant", "laws": plant.laws, "step_s": h})
