"""Model 2 (docs/rig.md, "the physical rig") as an ODE integrated by scipy — the twin's cross-check.

State ``x = [θr, θ̇r, θe, θ̇e]`` (in a replay ``[θr, θ̇r]``, the plate following the recording):

- robot ``Jr·θ̈r = τr,cmd − cir·θ̇r − r·F``, ``τr,cmd = −kr·θr − c(θr)·θ̇r``;
- environment ``Je·θ̈e = ke·(θe* − θe) + ce·(θ̇e* − θ̇e) + ĉie·θ̇e* − cie·θ̇e + r·F``
  (``ĉie = params.cie_ff_nms_per_rad``, ``cie`` the plant's, per cycle);
- contact ``δ = r·(θr − θe + ε)``; ``F = kc·δ + dc·δ̇`` while ``δ > 0`` and ``kc·δ + dc·δ̇ > 0``,
  else 0 (the unilateral spring–damper; it releases when it would pull).

The right-hand side is smooth inside each *phase* (free or in contact), so the integration is
split at the phase switches by terminal events on ``g = min(δ, kc·δ + dc·δ̇)`` (contact begins at
``g = 0`` rising: at ``δ = 0`` on impact, where ``F`` jumps to ``dc·δ̇``; contact ends at ``g = 0``
falling: ``δ = 0`` or the ``F = 0`` release) and ``δ = 0`` falling after a release, and at the
cycle boundaries where ``kc``, ``dc``, ``cie``, ``ε`` change
(``rigtwin.twin.model2.CycleSchedule``). The hyperbolic profile's θ0 is latched to θr at each
collision's inception, the event where δ rises through 0. No momentum jumps: the contact is
compliant, so the state is continuous.

Actuator terms (docs/actuator.md, ``rigtwin.twin.actuator``), each off by default (and then the
integration is exactly the one above):

- gearhead friction ``τf = sgn(ω)·(Fc + (Fs − Fc)·exp(−(ω/vs)²))`` per motor, as the non-smooth
  model itself: each motor is slipping in a direction ``s = ±1`` or stuck (``ω = 0`` exactly, its
  equation replaced by ``θ̈ = 0``). Terminal events switch it: slipping, ``s·ω`` falling through
  ``−1e-9`` rad/s (then ``ω`` is set to 0 and the motor sticks if the net torque of everything
  else ``|τa| ≤ Fs``, else slips on in the direction of ``τa``); stuck, ``τa`` reaching ``±Fs``
  (breakaway). The 1e-9 rad/s margin keeps a motor that has just broken away, with ``τa`` at
  ``Fs`` to the event's tolerance, from sticking again at once. After every other switch (contact,
  cycle, loop instant) a stuck motor whose ``|τa|`` now exceeds ``Fs`` breaks away. The smooth
  law ``tanh(ω/w)·L(ω)`` and the LuGre law (its bristle state ``z`` integrated with the motion,
  ``ż = ω − σ0·|ω|·z/L(ω)``, ``τf = σ0·z + σ1·ż``) are smooth and need no switching;
- the robot's EPOS loop: with ``controller_period_s`` the integration also stops at every loop
  instant, samples the state there and holds the command (``rigtwin.twin.actuator.HeldCommand``)
  until the next; the torque limit clips the command (the continuous one too).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from rigtwin.twin.actuator import ControllerLoop, HeldCommand, MotorFriction, actuator_info
from rigtwin.twin.damping import DampingProfile
from rigtwin.twin.errors import IntegrationError
from rigtwin.twin.model2 import CycleSchedule, CycleValues, initial_state, sample_times
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import PrescribedMotion, Signals
from rigtwin.twin.variation import StrikeVariation

__all__ = ["PhysicalModel", "simulate_physical"]

_FREE, _CONTACT = 0, 1
_STOP_MARGIN_RAD_S = 1e-9
"""How far past 0 a slipping motor's velocity must go before it is stopped (see the module doc)."""
_SAME_TIME_S = 1e-12
"""Boundaries closer than this (a loop instant and a cycle start) are one boundary."""


class PhysicalModel:
    """The Model 2 ODE as a :class:`rigtwin.twin.signals.Simulator` (``source = "physical"``).

    ``rtol``/``atol`` go to ``solve_ivp`` (DOP853); the defaults keep the result within ~1e-7 of
    the exact solution, far below anything the twin comparison resolves.
    """

    name = "physical"

    def __init__(self, *, rtol: float = 1e-9, atol: float = 1e-11) -> None:
        self.rtol = rtol
        self.atol = atol

    def __call__(
        self,
        params: RigParams,
        profile: DampingProfile,
        *,
        duration_s: float,
        variation: StrikeVariation | None = None,
        sample_rate_hz: float = 1000.0,
        prescribed: PrescribedMotion | None = None,
        initial: tuple[float, float, float, float] | None = None,
    ) -> Signals:
        """Simulate ``duration_s`` of Model 2 and sample it at ``sample_rate_hz``.

        ``initial`` overrides docs/rig.md's start ``(θr, θ̇r, θe, θ̇e)``; ``prescribed`` makes the
        plate follow a recorded motion (replay) instead of its controller.
        """
        return _Run(self, params, profile, duration_s, variation, sample_rate_hz, prescribed,
                    initial).signals()


simulate_physical = PhysicalModel()
"""Model 2 integrated by scipy (see the module docstring) at :class:`PhysicalModel`'s defaults,
as a ``Simulator``."""


class _Linear:
    """``PrescribedMotion.at`` (``np.interp`` of θe and θ̇e, held at the ends) with the same
    arithmetic, bit for bit, without numpy's per-call cost: the ODE asks for the plate at every
    right-hand side evaluation."""

    def __init__(self, motion: PrescribedMotion) -> None:
        self.t = [float(x) for x in motion.t_s]
        self.theta = [float(x) for x in motion.theta_e_rad]
        self.omega = [float(x) for x in motion.omega_e_rad_s]

    def __call__(self, t: float) -> tuple[float, float]:
        ts, th, om = self.t, self.theta, self.omega
        if t <= ts[0]:
            return th[0], om[0]
        if t >= ts[-1]:
            return th[-1], om[-1]
        j = bisect_right(ts, t) - 1
        if ts[j] == t:
            return th[j], om[j]
        dt = ts[j + 1] - ts[j]
        return ((th[j + 1] - th[j]) / dt * (t - ts[j]) + th[j],
                (om[j + 1] - om[j]) / dt * (t - ts[j]) + om[j])


@dataclass(kw_only=True)
class _Mode:
    """What holds between two switches: the contact phase, the θ0 latch, each motor's friction
    state (``±1`` slipping that way, ``0`` stuck) and the held command of a sampled loop."""

    phase: int
    in_collision: bool
    theta0: float = 0.0
    s_r: int = 1
    s_e: int = 1
    u_nm: float = 0.0
    c_nms_per_rad: float = 0.0


class _Run:
    """One integration: the phase loop and the sampled outputs."""

    def __init__(
        self,
        model: PhysicalModel,
        params: RigParams,
        profile: DampingProfile,
        duration_s: float,
        variation: StrikeVariation | None,
        sample_rate_hz: float,
        prescribed: PrescribedMotion | None,
        initial: tuple[float, float, float, float] | None,
    ) -> None:
        self.model, self.p, self.profile, self.prescribed = model, params, profile, prescribed
        self.t = sample_times(duration_s, sample_rate_hz)
        # the grid's last sample may sit a rounding error past ``duration_s``: integrate to it
        self.duration_s = max(duration_s, float(self.t[-1]))
        self.schedule = CycleSchedule.build(params, variation, duration_s)
        self.y0 = initial_state(params, prescribed, initial)
        self.sample_rate_hz = sample_rate_hz
        self.n_events = 0
        self.n_friction_events = 0
        # In a replay the robot may rest while the plate moves: without a step bound the
        # integrator would stride over a whole strike (the events only see step ends).
        self.max_step = math.inf
        if prescribed is not None and len(prescribed.t_s) > 1:
            self.max_step = max(float(np.min(np.diff(prescribed.t_s))), 1e-5)
        self._plate_at = None if prescribed is None else _Linear(prescribed)
        self.fr_r = MotorFriction.of(params, "robot")
        self.fr_e = MotorFriction.of(params, "environment")
        self.fric_r = self.fr_r.sticks
        self.fric_e = self.fr_e.sticks and prescribed is None
        # the smooth and LuGre laws (docs/actuator.md, "Friction laws") are smooth right-hand
        # sides, no switching; LuGre's bristle states follow the motion states in ``y``
        self.soft_r = self.fr_r.is_on and not self.fr_r.sticks
        self.soft_e = self.fr_e.is_on and not self.fr_e.sticks and prescribed is None
        n_motion = 2 if prescribed is not None else 4
        self.iz_r = n_motion if self.soft_r and self.fr_r.law == "lugre" else None
        self.iz_e = ((n_motion + (self.iz_r is not None)) if self.soft_e
                     and self.fr_e.law == "lugre" else None)
        self.loop = ControllerLoop.of(params)
        self.held = HeldCommand(self.loop, params.kr_nm_per_rad, profile)

    # ---------------------------------------------------------------- plate kinematics

    def _plate(self, t: float, y: Any) -> tuple[float, float]:
        if self._plate_at is None:
            return float(y[2]), float(y[3])
        return self._plate_at(t)

    def _gap_functions(
        self, v: CycleValues
    ) -> tuple[Callable[[float, Any], float], Callable[[float, Any], float]]:
        r, kc, dc, eps = self.p.pinion_radius_m, v.kc_n_per_m, v.dc_ns_per_m, v.offset_rad

        def delta(t: float, y: Any) -> float:
            theta_e, _ = self._plate(t, y)
            return r * (float(y[0]) - theta_e + eps)

        def gap(t: float, y: Any) -> float:
            theta_e, omega_e = self._plate(t, y)
            d = r * (float(y[0]) - theta_e + eps)
            return min(d, kc * d + dc * r * (float(y[1]) - omega_e))

        return delta, gap

    def _command(self, mode: _Mode) -> Callable[[float, float], float]:
        """The robot's commanded torque ``τr,cmd(θr, θ̇r)`` in ``mode`` [N·m]."""
        if self.loop.sampled:
            u = mode.u_nm
            return lambda theta_r, omega_r: u
        kr, damping, theta0 = self.p.kr_nm_per_rad, self.profile.damping, mode.theta0
        if self.loop.torque_limit_nm is None:
            return lambda theta_r, omega_r: -kr * theta_r - damping(theta_r, theta0) * omega_r
        clip = self.loop.clip
        return lambda theta_r, omega_r: clip(-kr * theta_r - damping(theta_r, theta0) * omega_r)

    def _rhs(self, v: CycleValues, mode: _Mode) -> Callable[[float, Any], list[float]]:
        p, traj = self.p, self.p.trajectory
        r, Jr, Je = p.pinion_radius_m, p.Jr_kgm2, p.Je_kgm2
        cir, ke, ce, cff = (p.cir_nms_per_rad, p.ke_nm_per_rad, p.ce_nms_per_rad,
                            p.cie_ff_nms_per_rad)
        kc, dc, cie, eps = v.kc_n_per_m, v.dc_ns_per_m, v.cie_nms_per_rad, v.offset_rad
        replay = self.prescribed is not None
        phase, command = mode.phase, self._command(mode)
        fric_r, s_r, level_r = self.fric_r, mode.s_r, self.fr_r.level
        fric_e, s_e, level_e = self.fric_e, mode.s_e, self.fr_e.level
        stuck_r, stuck_e = fric_r and s_r == 0, fric_e and s_e == 0
        fr_r, fr_e, soft_r, soft_e = self.fr_r, self.fr_e, self.soft_r, self.soft_e
        iz_r, iz_e = self.iz_r, self.iz_e

        def rhs(t: float, y: Any) -> list[float]:
            theta_r, omega_r = float(y[0]), float(y[1])
            theta_e, omega_e = self._plate(t, y)
            force = 0.0
            if phase == _CONTACT:
                force = kc * r * (theta_r - theta_e + eps) + dc * r * (omega_r - omega_e)
            acc_r = 0.0
            bristles: list[float] = []
            if not stuck_r:
                net_r = command(theta_r, omega_r) - cir * omega_r - r * force
                if fric_r:
                    net_r -= s_r * level_r(omega_r)
                elif iz_r is not None:
                    net_r -= fr_r.bristle_torque(omega_r, float(y[iz_r]))
                    bristles.append(fr_r.bristle_rate(omega_r, float(y[iz_r])))
                elif soft_r:
                    net_r -= fr_r.smooth(omega_r)[0]
                acc_r = net_r / Jr
            if replay:
                return [omega_r, acc_r, *bristles]
            if stuck_e:
                return [omega_r, acc_r, 0.0, 0.0, *bristles]
            tau_e = (ke * (traj.theta(t) - theta_e) + ce * (traj.omega(t) - omega_e)
                     + cff * traj.omega(t))
            net_e = tau_e - cie * omega_e + r * force
            if fric_e:
                net_e -= s_e * level_e(omega_e)
            elif iz_e is not None:
                net_e -= fr_e.bristle_torque(omega_e, float(y[iz_e]))
                bristles.append(fr_e.bristle_rate(omega_e, float(y[iz_e])))
            elif soft_e:
                net_e -= fr_e.smooth(omega_e)[0]
            return [omega_r, acc_r, omega_e, net_e / Je, *bristles]

        return rhs

    def _applied(self, v: CycleValues, mode: _Mode, t: float, y: Any) -> tuple[float, float]:
        """``(τa,r, τa,e)``: each motor's net torque other than its Coulomb friction [N·m]."""
        p, traj, r = self.p, self.p.trajectory, self.p.pinion_radius_m
        theta_r, omega_r = float(y[0]), float(y[1])
        theta_e, omega_e = self._plate(t, y)
        force = 0.0
        if mode.phase == _CONTACT:
            force = r * (v.kc_n_per_m * (theta_r - theta_e + v.offset_rad)
                         + v.dc_ns_per_m * (omega_r - omega_e))
        tau_r = self._command(mode)(theta_r, omega_r) - p.cir_nms_per_rad * omega_r - r * force
        if self.prescribed is not None:
            return tau_r, 0.0
        tau_e = (p.ke_nm_per_rad * (traj.theta(t) - theta_e)
                 + p.ce_nms_per_rad * (traj.omega(t) - omega_e)
                 + p.cie_ff_nms_per_rad * traj.omega(t) - v.cie_nms_per_rad * omega_e
                 + r * force)
        return tau_r, tau_e

    # ---------------------------------------------------------------- friction switches

    def _friction_events(
        self, v: CycleValues, mode: _Mode
    ) -> list[tuple[Callable[[float, Any], float], float, Callable[[float, Any], None]]]:
        """``(event, direction, on_fire)`` for each motor's next stick/slip switch."""
        out: list[tuple[Callable[[float, Any], float], float, Callable[[float, Any], None]]] = []
        for motor, on in ((0, self.fric_r), (1, self.fric_e)):
            if not on:
                continue
            s = mode.s_r if motor == 0 else mode.s_e
            fs = (self.fr_r if motor == 0 else self.fr_e).static_nm
            w = 1 if motor == 0 else 3

            if s != 0:
                def stops(t: float, y: Any, s: int = s, w: int = w) -> float:
                    return s * float(y[w]) + _STOP_MARGIN_RAD_S

                def on_stop(t: float, y: Any, motor: int = motor, w: int = w) -> None:
                    y[w] = 0.0
                    self._set_s(mode, motor, self._rest_direction(v, mode, motor, t, y))

                out.append((stops, -1.0, on_stop))
                continue

            def torque(t: float, y: Any, motor: int = motor) -> float:
                return self._applied(v, mode, t, y)[motor]

            for sign in (1, -1):
                def breaks(t: float, y: Any, sign: int = sign, fs: float = fs,
                           torque: Callable[[float, Any], float] = torque) -> float:
                    return torque(t, y) - sign * fs

                def on_break(t: float, y: Any, sign: int = sign, motor: int = motor) -> None:
                    self._set_s(mode, motor, sign)

                out.append((breaks, float(sign), on_break))
        return out

    @staticmethod
    def _set_s(mode: _Mode, motor: int, s: int) -> None:
        if motor == 0:
            mode.s_r = s
        else:
            mode.s_e = s

    def _rest_direction(self, v: CycleValues, mode: _Mode, motor: int, t: float, y: Any) -> int:
        """A motor at ``ω = 0``: 0 if friction holds it (``|τa| ≤ Fs``), else ``sgn(τa)``."""
        tau = self._applied(v, mode, t, y)[motor]
        fs = (self.fr_r if motor == 0 else self.fr_e).static_nm
        if abs(tau) <= fs:
            return 0
        return 1 if tau > 0 else -1

    def _settle(self, v: CycleValues, mode: _Mode, t: float, y: Any, *, start: bool) -> None:
        """At ``start``: each motor's friction state from its velocity (at rest: stuck or breaking
        away); after a switch: a stuck motor whose ``|τa|`` now exceeds ``Fs`` breaks away."""
        for motor, on, w in ((0, self.fric_r, 1), (1, self.fric_e, 3)):
            if not on:
                continue
            s = mode.s_r if motor == 0 else mode.s_e
            if start and float(y[w]) != 0.0:
                self._set_s(mode, motor, 1 if float(y[w]) > 0 else -1)
            elif start or s == 0:
                self._set_s(mode, motor, self._rest_direction(v, mode, motor, t, y))

    # ---------------------------------------------------------------- integration

    def _tick_time(self, k: int) -> float:
        """Loop instant ``k·T`` [s], put on the sample grid when it falls on a sample (the twin
        ticks on a step, so ``k·T`` a rounding error after a sample is that sample)."""
        assert self.loop.period_s is not None
        t = k * self.loop.period_s
        j = round(t * self.sample_rate_hz)
        return j / self.sample_rate_hz if abs(t * self.sample_rate_hz - j) < 1e-6 else t

    def _tick(self, mode: _Mode, y: Any) -> None:
        mode.u_nm, mode.c_nms_per_rad = self.held.tick(float(y[0]), float(y[1]), mode.theta0)

    def signals(self) -> Signals:
        n = len(self.t)
        out = {k: np.zeros(n) for k in ("tr", "wr", "te", "we", "f", "tau", "c")}
        y = np.array(self.y0 if self.prescribed is None else self.y0[:2], dtype=float)
        if self.iz_r is not None:
            y = np.append(y, self.fr_r.bristle_start(float(y[1])))
        if self.iz_e is not None:
            y = np.append(y, self.fr_e.bristle_start(float(y[3])))
        starts = (*self.schedule.starts_s[1:], math.inf)
        t0, seg = 0.0, 0
        values = self.schedule.values[0]
        delta, gap = self._gap_functions(values)
        mode = _Mode(phase=_CONTACT if gap(0.0, y) > 0 else _FREE,
                     in_collision=delta(0.0, y) > 0)
        period, tick = self.loop.period_s, 0
        if period is not None:
            self._tick(mode, y)
            tick = 1
        self._settle(values, mode, 0.0, y, start=True)
        while t0 < self.duration_s:
            next_tick = math.inf if period is None else self._tick_time(tick)
            t_end = min(starts[seg], next_tick, self.duration_s)
            contact_events = self._events(mode.phase, mode.in_collision, delta, gap)
            friction = self._friction_events(values, mode)
            events = list(contact_events)
            for fn, direction, _ in friction:
                fn.terminal = True  # type: ignore[attr-defined]
                fn.direction = direction  # type: ignore[attr-defined]
                events.append(fn)
            sol = solve_ivp(
                self._rhs(values, mode), (t0, t_end), y, method="DOP853",
                dense_output=True, events=events, rtol=self.model.rtol, atol=self.model.atol,
                max_step=self.max_step,
            )
            if sol.status < 0:
                raise IntegrationError(
                    f"Model 2 integration failed at t = {t0:.6f} s: {sol.message}")
            t1 = float(sol.t[-1])
            self._fill(out, sol.sol, t0, t1, values, mode, final=t1 >= self.duration_s)
            y = sol.y[:, -1].copy()
            if sol.status == 1:  # a phase switch or a stick/slip switch
                fired = next(i for i, te in enumerate(sol.t_events) if len(te))
                if fired >= len(contact_events):
                    self.n_friction_events += 1
                    friction[fired - len(contact_events)][2](t1, y)
                else:
                    self.n_events += 1
                    self._switch_contact(mode, fired, delta, t1, y)
            elif t1 < self.duration_s:  # a cycle boundary (new kc, dc, cie, ε), a loop instant
                if starts[seg] <= t1 + _SAME_TIME_S:
                    seg += 1
                    values = self.schedule.values[seg]
                    delta, gap = self._gap_functions(values)
                    now_in = delta(t1, y) > 0
                    if now_in and not mode.in_collision:
                        mode.theta0 = float(y[0])
                    mode.in_collision = now_in
                    mode.phase = _CONTACT if gap(t1, y) > 0 else _FREE
                if next_tick <= t1 + _SAME_TIME_S:
                    self._tick(mode, y)
                    tick += 1
            self._settle(values, mode, t1, y, start=False)
            t0 = t1
        if period is not None and self._tick_time(tick) <= t0 + _SAME_TIME_S:
            # a loop instant on the last sample: the twin's last step ticks before recording it
            self._tick(mode, y)
            out["tau"][-1], out["c"][-1] = mode.u_nm, mode.c_nms_per_rad
        info: dict[str, Any] = {
            "model": "physical", "integrator": "scipy DOP853", "rtol": self.model.rtol,
            "atol": self.model.atol, "phase_switches": self.n_events,
            "replay": self.prescribed is not None,
            **actuator_info(self.p, replay=self.prescribed is not None)}
        if self.fric_r or self.fric_e:
            info["stick_slip_switches"] = self.n_friction_events
        return Signals(
            t_s=self.t, theta_r_rad=out["tr"], omega_r_rad_s=out["wr"], theta_e_rad=out["te"],
            omega_e_rad_s=out["we"], force_n=out["f"], tau_r_nm=out["tau"],
            damping_nms_per_rad=out["c"], info=info,
        )

    @staticmethod
    def _switch_contact(mode: _Mode, fired: int, delta: Callable[[float, Any], float],
                        t1: float, y: Any) -> None:
        if mode.phase == _CONTACT:
            mode.phase = _FREE
            mode.in_collision = delta(t1, y) > 1e-15
        elif fired == 0:
            mode.phase = _CONTACT
            if not mode.in_collision:  # inception: δ rose through 0
                mode.in_collision = True
                mode.theta0 = float(y[0])
        else:
            mode.in_collision = False

    @staticmethod
    def _events(
        phase: int, in_collision: bool, delta: Callable[[float, Any], float],
        gap: Callable[[float, Any], float],
    ) -> list[Callable[[float, Any], float]]:
        def ends(t: float, y: Any) -> float:
            return gap(t, y)

        def begins(t: float, y: Any) -> float:
            return gap(t, y)

        def leaves(t: float, y: Any) -> float:
            return delta(t, y)

        for fn, direction in ((ends, -1.0), (begins, 1.0), (leaves, -1.0)):
            fn.terminal = True  # type: ignore[attr-defined]
            fn.direction = direction  # type: ignore[attr-defined]
        if phase == _CONTACT:
            return [ends]
        return [begins, leaves] if in_collision else [begins]

    def _fill(
        self, out: dict[str, np.ndarray], sol: Any, t0: float, t1: float, v: CycleValues,
        mode: _Mode, *, final: bool,
    ) -> None:
        t = self.t
        lo = int(np.searchsorted(t, t0, side="left"))
        hi = int(np.searchsorted(t, t1, side="right" if final else "left"))
        if hi <= lo:
            return
        ts = t[lo:hi]
        ys = sol(ts)
        theta_r, omega_r = ys[0], ys[1]
        if self.prescribed is None:
            theta_e, omega_e = ys[2], ys[3]
        else:
            theta_e = np.interp(ts, self.prescribed.t_s, self.prescribed.theta_e_rad)
            omega_e = np.interp(ts, self.prescribed.t_s, self.prescribed.omega_e_rad_s)
        r = self.p.pinion_radius_m
        d = r * (theta_r - theta_e + v.offset_rad)
        force = np.zeros_like(ts)
        if mode.phase == _CONTACT:
            force = np.where(d > 0, np.maximum(0.0, v.kc_n_per_m * d
                                               + v.dc_ns_per_m * r * (omega_r - omega_e)), 0.0)
        out["tr"][lo:hi], out["wr"][lo:hi] = theta_r, omega_r
        out["te"][lo:hi], out["we"][lo:hi] = theta_e, omega_e
        out["f"][lo:hi] = force
        if self.loop.sampled:
            out["c"][lo:hi] = mode.c_nms_per_rad
            out["tau"][lo:hi] = mode.u_nm
            return
        c = self.profile.damping_array(theta_r, mode.theta0)
        out["c"][lo:hi] = c
        tau = -self.p.kr_nm_per_rad * theta_r - c * omega_r
        limit = self.loop.torque_limit_nm
        out["tau"][lo:hi] = tau if limit is None else np.clip(tau, -limit, limit)
