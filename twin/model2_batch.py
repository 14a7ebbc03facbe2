"""Model 2's robot side over many collision windows at once: numpy, the twin's own step scheme.

What a replay computes (``rigtwin.pipeline.fit.replay.replay_run``), window by window and
vectorised across windows: the robot of Model 2 (docs/rig.md) driven by a *prescribed* plate
motion ``θe(t)``, ``θ̇e(t)`` (a recording, each strike's contact offset ε already subtracted, as
``CollisionWindow.prescribed(ε)`` gives it), from a recorded start state:

- robot ``Jr·θ̈r = τr,cmd − cir·θ̇r − τf − r·F`` with the controller ``τr,cmd = −kr·θr − c(θr)·θ̇r``
  (continuous, or the EPOS loop: sampled, averaged, delayed, held, limited) and the gearhead
  friction ``τf`` (Coulomb–Stribeck, stick-slip), ``rigtwin.twin.actuator``;
- contact ``δ = r·(θr − θe)``, ``F = max(0, kc·δ + dc·δ̇)`` while ``δ > 0``; θ0 of the hyperbolic
  profile latched to θr on the step where δ turns positive.

The scheme is the PyBullet twin's step, written out (``rigtwin.twin.pybullet_twin``, "Integration"):
semi-implicit Euler ``v⁺ = v + h·a``, ``θ⁺ = θ + h·v⁺`` with the model evaluated at the velocity at
``t_n``, ``v_n = v_{n−½} + (h/2)·a_{n−1}``, Bullet's velocity started half a step early, the held
command's jump at a loop instant split over the step, and the implicit friction step. It is the
same discrete model as the twin's (second order; at the default 1 ms step it agrees with the
twin's replays to round-off of Bullet's constraint solver and with the ODE to the twin's own
tolerances; ``tests/twin/test_model2_batch.py``), only without PyBullet: one numpy operation per
term for every window, so a few hundred windows cost about what one twin replay does (benchmark
``model2_batch_speedup``).

Each window has its own parameters (``RigParams``: ``Jr``, ``kr``, ``cir``, ``kc``, ``dc``, ``r``,
friction, loop), profile, start state, θ0 latch and length; all share the sample rate and step.
Shorter windows are padded by holding their last plate sample; their outputs past their own length
are NaN.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rigtwin.twin.actuator import (
    ControllerLoop,
    FrictionArrays,
    MotorFriction,
    implicit_friction_array,
    steps_per_period,
)
from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.model2 import fixed_step
from rigtwin.twin.params import RigParams

__all__ = ["RobotWindow", "RobotWindows", "simulate_robot_windows"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, kw_only=True, eq=False)
class RobotWindow:
    """One window of the batch: the plate's motion on the window's grid and the robot's start.

    ``theta_e_rad`` / ``omega_e_rad_s`` are samples ``k/fs`` from the window's start (ε already
    applied: ``δ = r·(θr − θe)``). ``theta0_rad`` is the hyperbolic profile's latch in force at the
    start: ``None`` latches at the first step in contact (0 before), as the twin and the ODE do; a
    value is kept if the window starts in contact (its collision began before the window).
    """

    params: RigParams
    profile: Hyperbolic | Constant
    theta_e_rad: FloatArray
    omega_e_rad_s: FloatArray
    theta_r0_rad: float
    omega_r0_rad_s: float
    theta0_rad: float | None = None

    def __post_init__(self) -> None:
        n = len(self.theta_e_rad)
        if n < 1 or len(self.omega_e_rad_s) != n:
            raise ParameterError(
                f"robot window: theta_e_rad has {n} samples and omega_e_rad_s "
                f"{len(self.omega_e_rad_s)}; give the same number (at least 1) of each")
        if not (np.isfinite(self.theta_e_rad).all() and np.isfinite(self.omega_e_rad_s).all()
                and math.isfinite(self.theta_r0_rad) and math.isfinite(self.omega_r0_rad_s)):
            raise ParameterError("robot window: the plate motion and the start state must be "
                                 "finite (fill the recording's gaps first)")


@dataclass(frozen=True, kw_only=True, eq=False)
class RobotWindows:
    """The batch's outputs, ``(n_windows, n_samples)`` on the common grid, NaN past each window's
    ``lengths[i]``: robot angle [rad], velocity [rad/s], contact force [N] (compressive
    positive), the commanded torque in effect [N·m]."""

    theta_r_rad: FloatArray
    omega_r_rad_s: FloatArray
    force_n: FloatArray
    tau_r_nm: FloatArray
    lengths: npt.NDArray[np.intp]
    sample_rate_hz: float
    dt_s: float

    def __len__(self) -> int:
        return len(self.lengths)

    def window(self, i: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(θr, θ̇r, F)`` of window ``i``, its own length."""
        n = int(self.lengths[i])
        return self.theta_r_rad[i, :n], self.omega_r_rad_s[i, :n], self.force_n[i, :n]


def _profile_column(windows: Sequence[RobotWindow], hyperbolic: Callable[[Hyperbolic], float],
                    constant: Callable[[Constant], float]) -> FloatArray:
    return np.array([hyperbolic(w.profile) if isinstance(w.profile, Hyperbolic)
                     else constant(w.profile) for w in windows], dtype=float)


def simulate_robot_windows(
    windows: Sequence[RobotWindow],
    *,
    sample_rate_hz: float = 1000.0,
    dt_s: float | None = None,
) -> RobotWindows:
    """Integrate every window's robot side at once (module docstring) and sample it at
    ``sample_rate_hz``.

    ``dt_s`` (default: the largest step not above the twin's 1 ms that divides the sample period)
    must divide the sample period and every sampled loop's ``controller_period_s``. Between
    samples the plate motion is interpolated linearly, as the twin does.
    """
    n = len(windows)
    if n == 0:
        raise ParameterError("simulate_robot_windows: no windows")
    if not (sample_rate_hz > 0 and math.isfinite(sample_rate_hz)):
        raise ParameterError(f"sample_rate_hz = {sample_rate_hz!r} must be finite and > 0")
    h = fixed_step(sample_rate_hz) if dt_s is None else float(dt_s)
    if not (h > 0 and math.isfinite(h)):
        raise ParameterError(f"dt_s = {dt_s!r} must be finite and > 0")
    stride_f = 1.0 / (sample_rate_hz * h)
    stride = round(stride_f)
    if stride < 1 or abs(stride_f - stride) > 1e-6 * stride_f:
        raise ParameterError(
            f"sample period 1/{sample_rate_hz} Hz is not a whole number of steps of {h} s; "
            "choose dt_s = 1/(k·sample_rate_hz)")

    lengths = np.array([len(w.theta_e_rad) for w in windows], dtype=np.intp)
    n_samples = int(lengths.max())
    n_steps = (n_samples - 1) * stride + 1
    theta_e = _steps(windows, lengths, n_samples, stride, "theta_e_rad")
    omega_e = _steps(windows, lengths, n_samples, stride, "omega_e_rad_s")

    params = [w.params for w in windows]
    r = np.array([p.pinion_radius_m for p in params])
    Jr = np.array([p.Jr_kgm2 for p in params])
    kr = np.array([p.kr_nm_per_rad for p in params])
    cir = np.array([p.cir_nms_per_rad for p in params])
    kc_r = np.array([p.contact_stiffness_n_per_m for p in params]) * r
    dc_r = np.array([p.contact_damping_ns_per_m for p in params]) * r
    c0 = _profile_column(windows, lambda h: h.c0_nms_per_rad, lambda c: c.c_nms_per_rad)
    span = _profile_column(windows, lambda h: h.cmax_nms_per_rad - h.c0_nms_per_rad,
                           lambda c: 0.0)
    eta = _profile_column(windows, lambda h: h.eta, lambda c: 0.0)
    any_hyper = any(isinstance(w.profile, Hyperbolic) for w in windows)

    friction = [MotorFriction.of(p, "robot") for p in params]
    laws = FrictionArrays(friction)
    fric = laws.sticks
    soft = laws.any_smooth or laws.any_lugre
    any_fric = bool(fric.any())
    fc = np.array([f.coulomb_nm for f in friction])
    hump = np.array([f.static_nm - f.coulomb_nm for f in friction])
    fs = fc + hump
    inv_vs = np.array([1.0 / f.stribeck_velocity_rad_s for f in friction])
    loops = [ControllerLoop.of(p) for p in params]
    limit = np.array([np.inf if lp.torque_limit_nm is None else lp.torque_limit_nm
                      for lp in loops])
    any_limit = bool(np.isfinite(limit).any())
    ctl = _Loops(loops, h, n) if any(lp.sampled for lp in loops) else None

    kick = 0.5 * h / Jr
    h_j = h / Jr
    thr = np.array([w.theta_r0_rad for w in windows])
    v_half = np.array([w.omega_r0_rad_s for w in windows])
    z = laws.bristle_start(v_half) if laws.any_lugre else np.zeros(n)
    latch = np.array([0.0 if w.theta0_rad is None else w.theta0_rad for w in windows])
    touching = np.array([w.theta0_rad is not None for w in windows]) & (thr - theta_e[:, 0] > 0)
    theta0 = latch.copy()
    net = np.zeros(n)

    out_th = np.empty((n, n_samples))
    out_om = np.empty((n, n_samples))
    out_f = np.empty((n, n_samples))
    out_tau = np.empty((n, n_samples))
    zeros = np.zeros(n)
    for i in range(n_steps):
        the, we = theta_e[:, i], omega_e[:, i]
        wr = v_half + kick * net
        gap = thr - the
        contact = gap > 0.0
        theta0 = np.where(contact & ~touching, thr, theta0)
        touching = contact
        force = np.where(contact, np.maximum(kc_r * gap + dc_r * (wr - we), 0.0), 0.0)
        c = c0 + span * (1.0 - np.exp(-eta * np.abs(thr - theta0))) if any_hyper else c0
        tau = -kr * thr - c * wr
        if any_limit:
            tau = np.clip(tau, -limit, limit)
        jump = zeros
        if ctl is not None:
            tau, jump = ctl.step(i, tau, thr, wr, np.broadcast_to(c, thr.shape), kr, limit)
        net = tau - cir * wr - r * force
        applied = net + jump
        if i == 0:  # the staggered velocity starts half a step early
            start = zeros
            if any_fric:  # with the friction of the continuous model
                start = np.where(wr == 0.0, np.clip(applied, -fs, fs),
                                 np.copysign(fc + hump * np.exp(-np.square(wr * inv_vs)), wr))
                start = np.where(fric, start, 0.0)
            if soft:  # the smooth and LuGre laws start with the continuous model's friction
                t_soft = np.where(laws.smooth_rows, np.tanh(wr * laws.inv_w) * laws.level(wr),
                                  np.where(laws.lugre_rows, laws.s0 * z, 0.0))
                if laws.any_lugre:
                    z = laws.bristle_step(z, wr, h)[1]
                net, applied = net - t_soft, applied - t_soft
            v_half = wr - kick * (net - start)
        elif soft:
            t_soft = laws.smooth_step(v_half, applied, h_j, wr) if laws.any_smooth else zeros
            if laws.any_lugre:
                t_lugre, z = laws.bristle_step(z, wr, h)
                t_soft = t_soft + t_lugre
            net, applied = net - t_soft, applied - t_soft
        if any_fric:
            level = fc + hump * np.exp(-np.square(wr * inv_vs))
            tf, stuck = implicit_friction_array(v_half, applied, h_j, level)
            tf = np.where(fric, tf, 0.0)
            net = np.where(stuck & fric, 0.0, net - tf)
            applied = applied - tf
        if i % stride == 0:
            k = i // stride
            out_th[:, k], out_om[:, k], out_f[:, k], out_tau[:, k] = thr, wr, force, tau
        v_half = v_half + h_j * applied
        thr = thr + h * v_half
    past = np.arange(n_samples)[None, :] >= lengths[:, None]
    for arr in (out_th, out_om, out_f, out_tau):
        arr[past] = np.nan
    return RobotWindows(theta_r_rad=out_th, omega_r_rad_s=out_om, force_n=out_f,
                        tau_r_nm=out_tau, lengths=lengths, sample_rate_hz=sample_rate_hz, dt_s=h)


def _steps(windows: Sequence[RobotWindow], lengths: npt.NDArray[np.intp], n_samples: int,
           stride: int, name: str) -> FloatArray:
    """A plate signal of every window on the step grid ``(n, n_steps)``: linear between samples,
    held past the window's end."""
    padded = np.empty((len(windows), n_samples))
    for i, w in enumerate(windows):
        x = np.asarray(getattr(w, name), dtype=float)
        padded[i, :len(x)] = x
        padded[i, len(x):] = x[-1]
    if stride == 1:
        return padded
    j = np.arange((n_samples - 1) * stride + 1)
    lo = np.minimum(j // stride, n_samples - 1)
    hi = np.minimum(lo + 1, n_samples - 1)
    frac = (j - lo * stride) / stride
    return np.asarray(padded[:, lo] * (1.0 - frac) + padded[:, hi] * frac)


class _Loops:
    """The sampled EPOS loops of a batch (``rigtwin.twin.actuator.HeldCommand``, vectorised):
    ring buffers of velocity samples and of commands not yet in effect. When every window runs
    the same loop (the usual batch: one structure, many windows) the rings advance together and
    are indexed by slices."""

    def __init__(self, loops: Sequence[ControllerLoop], h: float, n: int) -> None:
        self.sampled = np.array([lp.sampled for lp in loops])
        self.per_tick = np.array([
            steps_per_period(lp.period_s, h, what="batch") if lp.period_s is not None else 1
            for lp in loops], dtype=np.intp)
        self.n_avg = np.array([lp.average_samples for lp in loops], dtype=np.intp)
        self.depth = np.array([lp.delay_periods + 1 for lp in loops], dtype=np.intp)
        self.same_period = bool(self.sampled.all()) and len(set(self.per_tick.tolist())) == 1
        self.uniform = self.same_period and all(
            len(set(x.tolist())) == 1 for x in (self.n_avg, self.depth))
        self.avg_mask = np.arange(int(self.n_avg.max()))[None, :] < self.n_avg[:, None]
        self.velocities = np.zeros((n, int(self.n_avg.max())))
        self.commands = np.zeros((n, int(self.depth.max())))
        self.ticks = np.zeros(n, dtype=np.intp)
        self.u_now = np.zeros(n)
        self.u_prev = np.zeros(n)

    def step(self, i: int, tau: FloatArray, thr: FloatArray, wr: FloatArray, c: FloatArray,
             kr: FloatArray, limit: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The torque each window's controller applies on step ``i`` (the continuous ``tau``
        where the loop is not sampled) and the hold's jump correction ``½·(u⁻ − u⁺)``; ``c`` is
        the profile's damping at this step's θr."""
        if self.same_period:
            if i % int(self.per_tick[0]) == 0:
                if self.uniform:
                    self._tick_all(i, thr, wr, c, kr, limit)
                else:
                    self._tick_mixed(i, thr, wr, c, kr, limit)
            jump = 0.5 * (self.u_prev - self.u_now)
            self.u_prev = self.u_now.copy()
            return self.u_now, jump
        due = self.sampled & (i % self.per_tick == 0)
        if due.any():
            rows = np.flatnonzero(due)
            k = self.ticks[rows]
            if i == 0:  # the history before the run: at rest in the start state
                self.velocities[rows] = wr[rows, None]
            else:
                self.velocities[rows, k % self.n_avg[rows]] = wr[rows]
            mean = (np.sum(np.where(self.avg_mask[rows], self.velocities[rows], 0.0), axis=1)
                    / self.n_avg[rows])
            u = np.clip(-kr[rows] * thr[rows] - c[rows] * mean, -limit[rows], limit[rows])
            depth = self.depth[rows]
            if i == 0:
                self.commands[rows] = u[:, None]
            else:
                self.commands[rows, k % depth] = u
            # the ring holds the last ``d + 1`` commands: the one in effect is ``d`` ticks old
            self.u_now[rows] = self.commands[rows, (k + 1) % depth]
            self.ticks[rows] = k + 1
            if i == 0:
                self.u_prev[rows] = self.u_now[rows]
        jump = np.where(self.sampled, 0.5 * (self.u_prev - self.u_now), 0.0)
        self.u_prev = self.u_now.copy()
        return np.where(self.sampled, self.u_now, tau), jump

    def _tick_all(self, i: int, thr: FloatArray, wr: FloatArray, c: FloatArray, kr: FloatArray,
                  limit: FloatArray) -> None:
        """A loop instant of every window at once (all windows run the same loop)."""
        k = int(self.ticks[0])
        n_avg, depth = int(self.n_avg[0]), int(self.depth[0])
        if i == 0:
            self.velocities[:] = wr[:, None]
        else:
            self.velocities[:, k % n_avg] = wr
        mean = self.velocities.sum(axis=1) / n_avg if n_avg > 1 else wr
        u = np.clip(-kr * thr - c * mean, -limit, limit)
        if i == 0:
            self.commands[:] = u[:, None]
        else:
            self.commands[:, k % depth] = u
        self.u_now = self.commands[:, (k + 1) % depth].copy()
        self.ticks += 1
        if i == 0:
            self.u_prev = self.u_now.copy()

    def _tick_mixed(self, i: int, thr: FloatArray, wr: FloatArray, c: FloatArray,
                    kr: FloatArray, limit: FloatArray) -> None:
        """A loop instant of every window at once, the windows on one period but with their own
        averaging and delay (a grid of loop candidates in one batch): rings as wide as the
        largest, the tick ``k`` in column ``k mod width``; a window averages the columns of its
        last ``N`` ticks and applies the command of ``d`` ticks ago."""
        k = int(self.ticks[0])
        width_v, width_c = self.velocities.shape[1], self.commands.shape[1]
        if i == 0:
            self.velocities[:] = wr[:, None]
        else:
            self.velocities[:, k % width_v] = wr
        age = (k - np.arange(width_v)) % width_v  # ticks since each column was written
        mask = age[None, :] < self.n_avg[:, None]
        mean = np.where(mask, self.velocities, 0.0).sum(axis=1) / self.n_avg
        u = np.clip(-kr * thr - c * mean, -limit, limit)
        if i == 0:
            self.commands[:] = u[:, None]
        else:
            self.commands[:, k % width_c] = u
        col = (k - (self.depth - 1)) % width_c
        self.u_now = self.commands[np.arange(len(col)), col].copy()
        self.ticks += 1
        if i == 0:
            self.u_prev = self.u_now.copy()
