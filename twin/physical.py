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
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from rigtwin.twin.damping import DampingProfile
from rigtwin.twin.errors import IntegrationError
from rigtwin.twin.model2 import CycleSchedule, CycleValues, initial_state, sample_times
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import PrescribedMotion, Signals
from rigtwin.twin.variation import StrikeVariation

__all__ = ["PhysicalModel", "simulate_physical"]

_FREE, _CONTACT = 0, 1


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
        self.duration_s = duration_s
        self.t = sample_times(duration_s, sample_rate_hz)
        self.schedule = CycleSchedule.build(params, variation, duration_s)
        self.y0 = initial_state(params, prescribed, initial)
        self.sample_rate_hz = sample_rate_hz
        self.n_events = 0
        # In a replay the robot may rest while the plate moves: without a step bound the
        # integrator would stride over a whole strike (the events only see step ends).
        self.max_step = math.inf
        if prescribed is not None and len(prescribed.t_s) > 1:
            self.max_step = max(float(np.min(np.diff(prescribed.t_s))), 1e-5)

    # ---------------------------------------------------------------- plate kinematics

    def _plate(self, t: float, y: Any) -> tuple[float, float]:
        if self.prescribed is None:
            return float(y[2]), float(y[3])
        return self.prescribed.at(t)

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

    def _rhs(
        self, v: CycleValues, phase: int, theta0: float
    ) -> Callable[[float, Any], list[float]]:
        p, prof, traj = self.p, self.profile, self.p.trajectory
        r, Jr, Je = p.pinion_radius_m, p.Jr_kgm2, p.Je_kgm2
        kr, cir, ke, ce, cff = (p.kr_nm_per_rad, p.cir_nms_per_rad, p.ke_nm_per_rad,
                                p.ce_nms_per_rad, p.cie_ff_nms_per_rad)
        kc, dc, cie, eps = v.kc_n_per_m, v.dc_ns_per_m, v.cie_nms_per_rad, v.offset_rad
        replay = self.prescribed is not None
        damping = prof.damping

        def rhs(t: float, y: Any) -> list[float]:
            theta_r, omega_r = float(y[0]), float(y[1])
            theta_e, omega_e = self._plate(t, y)
            force = 0.0
            if phase == _CONTACT:
                force = kc * r * (theta_r - theta_e + eps) + dc * r * (omega_r - omega_e)
            tau_r = -kr * theta_r - damping(theta_r, theta0) * omega_r
            acc_r = (tau_r - cir * omega_r - r * force) / Jr
            if replay:
                return [omega_r, acc_r]
            tau_e = (ke * (traj.theta(t) - theta_e) + ce * (traj.omega(t) - omega_e)
                     + cff * traj.omega(t))
            return [omega_r, acc_r, omega_e, (tau_e - cie * omega_e + r * force) / Je]

        return rhs

    # ---------------------------------------------------------------- integration

    def signals(self) -> Signals:
        n = len(self.t)
        out = {k: np.zeros(n) for k in ("tr", "wr", "te", "we", "f", "tau", "c")}
        y = np.array(self.y0 if self.prescribed is None else self.y0[:2], dtype=float)
        starts = (*self.schedule.starts_s[1:], math.inf)
        t0, seg = 0.0, 0
        values = self.schedule.values[0]
        delta, gap = self._gap_functions(values)
        theta0 = 0.0
        in_collision = delta(0.0, y) > 0
        phase = _CONTACT if gap(0.0, y) > 0 else _FREE
        while t0 < self.duration_s:
            t_end = min(starts[seg], self.duration_s)
            events = self._events(phase, in_collision, delta, gap)
            sol = solve_ivp(
                self._rhs(values, phase, theta0), (t0, t_end), y, method="DOP853",
                dense_output=True, events=events, rtol=self.model.rtol, atol=self.model.atol,
                max_step=self.max_step,
            )
            if sol.status < 0:
                raise IntegrationError(
                    f"Model 2 integration failed at t = {t0:.6f} s: {sol.message}")
            t1 = float(sol.t[-1])
            self._fill(out, sol.sol, t0, t1, values, phase, theta0, final=t1 >= self.duration_s)
            y = sol.y[:, -1].copy()
            if sol.status == 1:  # a phase switch
                self.n_events += 1
                fired = next(i for i, te in enumerate(sol.t_events) if len(te))
                if phase == _CONTACT:
                    phase = _FREE
                    in_collision = delta(t1, y) > 1e-15
                elif fired == 0:
                    phase = _CONTACT
                    if not in_collision:  # inception: δ rose through 0
                        in_collision = True
                        theta0 = float(y[0])
                else:
                    in_collision = False
            elif t1 < self.duration_s:  # a cycle boundary: new kc, dc, cie, ε
                seg += 1
                values = self.schedule.values[seg]
                delta, gap = self._gap_functions(values)
                now_in = delta(t1, y) > 0
                if now_in and not in_collision:
                    theta0 = float(y[0])
                in_collision = now_in
                phase = _CONTACT if gap(t1, y) > 0 else _FREE
            t0 = t1
        return Signals(
            t_s=self.t, theta_r_rad=out["tr"], omega_r_rad_s=out["wr"], theta_e_rad=out["te"],
            omega_e_rad_s=out["we"], force_n=out["f"], tau_r_nm=out["tau"],
            damping_nms_per_rad=out["c"],
            info={"model": "physical", "integrator": "scipy DOP853", "rtol": self.model.rtol,
                  "atol": self.model.atol, "phase_switches": self.n_events,
                  "replay": self.prescribed is not None},
        )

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
        phase: int, theta0: float, *, final: bool,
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
        if phase == _CONTACT:
            force = np.where(d > 0, np.maximum(0.0, v.kc_n_per_m * d
                                               + v.dc_ns_per_m * r * (omega_r - omega_e)), 0.0)
        c = self.profile.damping_array(theta_r, theta0)
        out["tr"][lo:hi], out["wr"][lo:hi] = theta_r, omega_r
        out["te"][lo:hi], out["we"][lo:hi] = theta_e, omega_e
        out["f"][lo:hi] = force
        out["c"][lo:hi] = c
        out["tau"][lo:hi] = -self.p.kr_nm_per_rad * theta_r - c * omega_r
