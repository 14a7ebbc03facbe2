"""Model 2 over many free strikes at once: the batched robot side coupled to the plate's exact
linear response.

A prediction of what the rig will measure under a condition asks for many strikes, each with
its own parameters (drawn from a fit's uncertainty) and its own strike-to-strike draws (contact
stiffness, plate drag, contact offset: :mod:`rigtwin.twin.variation`). Each strike here is one
cycle of the commanded trajectory, run on its own:

- the plate (docs/rig.md, Model 2's environment) from docs/rig.md's start through one whole
  cycle to the end of the second cycle's collision window, by its exact linear response
  (:class:`rigtwin.twin.environment.PlateInput`) to the contact force, with the strike's drag
  ``cie``; the controller's feed-forward ``ĉie`` stays nominal;
- the robot from rest at 0 over the collision window (``pre_s`` before the plate, shifted by the
  strike's offset ε, first reaches it, to ``post_s`` after), every strike in one numpy batch
  (:func:`rigtwin.twin.model2_batch.simulate_robot_windows`: the twin's own step scheme, with the
  gearhead friction and the EPOS loop of the parameters);
- the two are coupled by waveform relaxation: the robot is driven by the plate's last motion,
  the plate by the robot's last contact force, until the force changes by less than
  ``tol_n`` (the plate is stiffly held by its controller, so a few sweeps suffice; the number of
  sweeps and the last change are returned).

Starting each strike's plate at docs/rig.md's start and its robot at rest leaves out what one
strike hands the next (the robot's ring-down is over long before the next strike on the rig's
1 Hz trajectory; the plate's state at the strike's cycle start is its steady free motion up to
the decay of one cycle). The plate's Coulomb friction is not modelled (the environment side is
linear, as identification fits it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.model2_batch import RobotWindow, simulate_robot_windows
from rigtwin.twin.params import RigParams

__all__ = ["Strike", "StrikeRuns", "simulate_strikes"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, kw_only=True, eq=False)
class Strike:
    """One strike: the rig's parameters in force, the profile, and the strike's draws."""

    params: RigParams
    profile: Hyperbolic | Constant
    contact_stiffness_factor: float = 1.0
    """``kc`` and ``dc`` × this."""
    friction_factor: float = 1.0
    """The plate's drag ``cie`` × this."""
    contact_offset_rad: float = 0.0
    """ε of ``δ = r·(θr − θe + ε)``."""


@dataclass(frozen=True, kw_only=True, eq=False)
class StrikeRuns:
    """Per strike its collision window ``(n_strikes, n_samples)`` on a common grid of times from
    the window's start (NaN past a window's length, all NaN for a strike whose plate never
    reached the robot): robot angle, velocity, contact force, the plate's angle (ε applied)."""

    t_s: FloatArray
    theta_r_rad: FloatArray
    omega_r_rad_s: FloatArray
    force_n: FloatArray
    theta_e_rad: FloatArray
    reached: npt.NDArray[np.bool_]
    sweeps: int
    change_n: float
    """The largest change of any strike's force in the last sweep [N]."""

    def __len__(self) -> int:
        return len(self.reached)


def _plate_matrices(strikes: Sequence[Strike], dt: float) -> tuple[FloatArray, FloatArray]:
    """Per strike ``(Ad, Bd)``: Model 2's environment ``Je·θ̈ + (ce + cie)·θ̇ + ke·θ = u``
    discretised exactly for an input held over each period at its mid-period value (as
    :class:`rigtwin.twin.environment.PlateInput` does). The 2×2 exponential in closed form,
    ``e^{At} = e^{τt}·(cosh(st)·I + sinh(st)/s·(A − τI))``, ``τ = tr A/2``, ``s² = τ² − det A``,
    and ``Bd = A⁻¹·(Ad − I)·b``."""
    Je = np.array([s.params.Je_kgm2 for s in strikes])
    ke = np.array([s.params.ke_nm_per_rad for s in strikes])
    c = np.array([s.params.ce_nms_per_rad + s.params.cie_nms_per_rad * s.friction_factor
                  for s in strikes])
    n = len(strikes)
    A = np.zeros((n, 2, 2))
    A[:, 0, 1] = 1.0
    A[:, 1, 0] = -ke / Je
    A[:, 1, 1] = -c / Je
    tau = -0.5 * c / Je
    root = np.sqrt((tau * tau - ke / Je).astype(complex))
    small = np.abs(root) * dt < 1e-8
    safe = np.where(small, 1.0, root)
    ch = np.cosh(root * dt)
    sh = np.where(small, dt, np.sinh(safe * dt) / safe)
    eye = np.eye(2)[None]
    Ad = (np.exp(tau * dt)[:, None, None]
          * (ch[:, None, None] * eye + sh[:, None, None] * (A - tau[:, None, None] * eye))).real
    b = np.zeros((n, 2))
    b[:, 1] = 1.0 / Je
    Bd = np.linalg.solve(A, np.einsum("nij,nj->ni", Ad - eye, b)[..., None])[..., 0]
    return np.ascontiguousarray(Ad), np.ascontiguousarray(Bd)


class _Plates:
    """The plates of a batch of strikes, stepped together (:func:`_plate_matrices`)."""

    def __init__(self, strikes: Sequence[Strike], dt: float) -> None:
        self.dt = dt
        self.Ad, self.Bd = _plate_matrices(strikes, dt)
        ps = [s.params for s in strikes]
        self.l0 = np.array([p.trajectory.l0_rad for p in ps])
        self.amp = np.array([p.trajectory.amplitude_rad for p in ps])
        self.w = np.array([2.0 * math.pi * p.trajectory.frequency_hz for p in ps])
        self.ke = np.array([p.ke_nm_per_rad for p in ps])
        self.cff = np.array([p.ce_nms_per_rad + p.cie_ff_nms_per_rad for p in ps])
        self.r = np.array([p.pinion_radius_m for p in ps])
        self.Je = np.array([p.Je_kgm2 for p in ps])
        self.c = np.array([p.ce_nms_per_rad + p.cie_nms_per_rad * s.friction_factor
                           for p, s in zip(ps, strikes, strict=True)])

    def steady(self, k: npt.NDArray[np.intp]) -> tuple[FloatArray, FloatArray]:
        """θe and θ̇e of each row's steady free motion (no contact) at samples ``k`` (a
        ``(n, m)`` array): ``θe = l0 + A·Im(H·e^{jωt})``, ``H = (ke + jω·(ce + ĉie)) /
        (ke − Je·ω² + jω·(ce + cie))``."""
        t = np.asarray(k, dtype=float) * self.dt
        w = self.w[:, None]
        H = ((self.ke + 1j * self.w * self.cff)
             / (self.ke - self.Je * self.w ** 2 + 1j * self.w * self.c))[:, None]
        z = H * np.exp(1j * w * t)
        amp = self.amp[:, None]
        return (np.asarray(self.l0[:, None] + amp * z.imag),
                np.asarray(amp * (1j * w * z).imag))

    def input(self, k: npt.NDArray[np.intp] | int, rows: npt.NDArray[np.intp]) -> FloatArray:
        """The controller's part of ``u`` over sample period ``k`` (per row) of ``rows``:
        ``ke·θe* + (ce + ĉie)·θ̇e*`` at the period's middle."""
        tm = (np.asarray(k, dtype=float) + 0.5) * self.dt
        shape = (-1,) + (1,) * (tm.ndim - 1)  # a row's values along k's later axes
        w = self.w[rows].reshape(shape)
        amp = self.amp[rows].reshape(shape)
        return np.asarray(self.ke[rows].reshape(shape) * (self.l0[rows].reshape(shape)
                                                          + amp * np.sin(w * tm))
                          + self.cff[rows].reshape(shape) * amp * w * np.cos(w * tm))

    def stepper(self, rows: npt.NDArray[np.intp]
                ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(a00, a01, a10, a11, b0, b1)`` of ``rows``: one period is
        ``θ⁺ = a00·θ + a01·θ̇ + b0·u``, ``θ̇⁺ = a10·θ + a11·θ̇ + b1·u``."""
        A, B = self.Ad[rows], self.Bd[rows]
        return A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1], B[:, 0], B[:, 1]


def simulate_strikes(
    strikes: Sequence[Strike],
    *,
    sample_rate_hz: float = 1000.0,
    pre_s: float = 0.15,
    post_s: float = 0.6,
    tol_n: float = 1e-2,
    max_sweeps: int = 12,
    follows: Sequence[bool] | None = None,
) -> StrikeRuns:
    """Run every strike (module docstring); the windows are ``pre_s`` + ``post_s`` long.

    ``follows[i]``: strike ``i`` comes after strike ``i − 1`` in one series (a log), so its robot
    starts where the one before left it (at rest: the robot's gearhead friction holds it a few
    milliradians off 0, which moves the next strike's peak velocity by several per cent); the
    strikes are then run twice, the second time from the first run's end states. By default
    every strike starts from rest at 0, as a log's first strike does.
    """
    if not strikes:
        raise ParameterError("simulate_strikes: no strikes")
    if not (sample_rate_hz > 0 and math.isfinite(sample_rate_hz)):
        raise ParameterError(f"sample_rate_hz = {sample_rate_hz!r} must be finite and > 0")
    n = len(strikes)
    if follows is not None and len(follows) != n:
        raise ParameterError(f"simulate_strikes: follows has {len(follows)} entries for {n} "
                             "strikes")
    dt = 1.0 / sample_rate_hz
    n_pre, n_post = round(pre_s * sample_rate_hz), round(post_s * sample_rate_hz)
    width = n_pre + n_post
    plates = _Plates(strikes, dt)
    # the plate's free motion before the contact: its steady periodic response to θe*, exact
    # for the linear environment (the start's transient has decayed by the second cycle, its
    # slowest time constant a tenth of a second on the rig); the second cycle's first contact
    # (from a maximum of θe*: the plate farthest from the robot) on the sample grid
    period_k = np.array([round(sample_rate_hz / s.params.trajectory.frequency_hz)
                         for s in strikes])
    first = np.round(1.25 * period_k).astype(np.intp)
    eps = np.array([s.contact_offset_rad for s in strikes])
    k = first[:, None] + np.arange(int(period_k.max()))[None, :]
    theta_free, _ = plates.steady(k)
    inside = np.arange(k.shape[1])[None, :] < period_k[:, None]
    touch = (theta_free - eps[:, None] <= 0.0) & inside
    hit = np.where(touch.any(axis=1), first + np.argmax(touch, axis=1), -1)
    th0, om0 = plates.steady(np.maximum(hit - n_pre, 0)[:, None])
    start_state = np.column_stack([th0[:, 0], om0[:, 0]])
    reached = hit >= first
    rows = np.flatnonzero(reached)
    out_th = np.full((n, width), np.nan)
    out_om = np.full((n, width), np.nan)
    out_f = np.full((n, width), np.nan)
    out_te = np.full((n, width), np.nan)
    sweeps, change = 0, 0.0
    chained = follows is not None and any(follows)
    start = np.zeros(len(rows))
    forces = np.zeros((len(rows), width))
    params: list[RigParams] = []
    for i in rows.tolist():
        s = strikes[i]
        p = s.params
        if s.contact_stiffness_factor != 1.0:
            p = p.with_overrides(
                contact_stiffness_n_per_m=p.contact_stiffness_n_per_m * s.contact_stiffness_factor,
                contact_damping_ns_per_m=p.contact_damping_ns_per_m * s.contact_stiffness_factor)
        params.append(p)
    for run in range(2 if chained else 1):
        if run == 1:
            assert follows is not None
            ends = out_th[:, -1]
            start = np.array([ends[i - 1] if i > 0 and follows[int(i)] and reached[i - 1]
                              and math.isfinite(ends[i - 1]) else 0.0 for i in rows])
        # the first of two runs gives only where each robot comes to rest: a looser tolerance
        tol = tol_n if run == 1 or not chained else max(tol_n, 0.1)
        sweeps_run, change = _sweeps(strikes, plates, rows, hit[rows] - n_pre,
                                     start_state[rows], forces, start, width, sample_rate_hz,
                                     tol, max_sweeps, (out_th, out_om, out_f, out_te), params)
        sweeps += sweeps_run
    return StrikeRuns(t_s=np.arange(width, dtype=np.float64) * dt, theta_r_rad=out_th,
                      omega_r_rad_s=out_om, force_n=out_f, theta_e_rad=out_te, reached=reached,
                      sweeps=sweeps, change_n=change)


def _sweeps(strikes: Sequence[Strike], plates: _Plates, rows: npt.NDArray[np.intp],
            lo: npt.NDArray[np.intp], x0: FloatArray, forces: FloatArray, start: FloatArray,
            width: int, sample_rate_hz: float, tol_n: float, max_sweeps: int,
            out: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
            params: Sequence[RigParams]) -> tuple[int, float]:
    """The waveform relaxation of the strikes ``rows`` (windows from samples ``lo``, the plates
    there in states ``x0``) from the forces ``forces`` (updated in place), the robots started
    at rest at ``start`` (``params``: each row's, its contact scaled); the windows into
    ``out``."""
    out_th, out_om, out_f, out_te = out
    sweeps, change = 0, 0.0
    if not len(rows):
        return sweeps, change
    eps = np.array([strikes[i].contact_offset_rad for i in rows])
    r = plates.r[rows]
    a00, a01, a10, a11, b0, b1 = plates.stepper(rows)
    u_plate = plates.input(lo[:, None] + np.arange(width)[None, :], rows)
    for sweep in range(1, max_sweeps + 1):
        theta = np.empty((len(rows), width))
        omega = np.empty((len(rows), width))
        th, om = x0[:, 0].copy(), x0[:, 1].copy()
        f_next = np.zeros((len(rows), width))
        f_next[:, :-1] = forces[:, 1:]
        u_all = u_plate + r[:, None] * 0.5 * (forces + f_next)
        for k in range(width):
            theta[:, k], omega[:, k] = th, om
            u = u_all[:, k]
            th, om = a00 * th + a01 * om + b0 * u, a10 * th + a11 * om + b1 * u
        windows = [RobotWindow(params=params[j], profile=strikes[i].profile,
                               theta_e_rad=theta[j] - eps[j], omega_e_rad_s=omega[j],
                               theta_r0_rad=float(start[j]), omega_r0_rad_s=0.0)
                   for j, i in enumerate(rows)]
        robot = simulate_robot_windows(windows, sample_rate_hz=sample_rate_hz)
        new = np.nan_to_num(robot.force_n)
        change = float(np.max(np.abs(new - forces)))
        forces[:] = new
        sweeps = sweep
        out_th[rows] = robot.theta_r_rad
        out_om[rows] = robot.omega_r_rad_s
        out_f[rows] = robot.force_n
        out_te[rows] = theta - eps[:, None]
        if change < tol_n:
            break
    return sweeps, change
