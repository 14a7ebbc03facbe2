"""Model 1: the paper's analytical model, eqs. 2–6 verbatim (§IV), with the choices it leaves open.

State ``x = [θr, θ̇r, θe, θ̇e]``, ``ẋ = A·x + B·τs``, ``B = [0, 0, 0, 1/Je]ᵀ`` and

- ``τs = ke·θe* + (ce + cie)·θ̇e*`` (eq. 2), ``θe* = l0 + A·sin(2πft)``;
- free motion, ``A = Ai`` (eq. 6): ``Jr·θ̈r = −kr·θr − (c + cir)·θ̇r``,
  ``Je·θ̈e = −ke·θe − (ce + cie)·θ̇e + τs``;
- contact, ``A = Ac`` (eq. 3): ``Jr·θ̈r = τc``, ``Je·θ̈e = −ke·θe − (ce + cie)·θ̇e + τs − τc`` with the
  collision torque (eq. 4) ``τc = −(c + cir)·(θ̇r − θ̇e) − kr·(θr − θe)`` (Ac's rows written out);
- the controller torque (eq. 5) ``τr = (c + cir)·θ̇r + kr·θr`` and the power ``P = τr·θ̇r``.

``c`` is the active damping profile (``rigtwin.twin.damping``); the hyperbolic one uses ``θ0``
latched at the inception of each collision (0 before the first one). The model is not physically
coherent — in contact the robot's PD spring and damper act between robot and plate instead of robot
and ground — but it is what the paper simulated (with MATLAB's ode113, §VII-A) for Table II, so it
is kept as is.

Sign conventions (docs/rig.md)
-------------------------
``τc`` is the torque the plate exerts on the robot. Contact means penetration ``δ > 0`` with ``δ =
r·(θr − θe + ε)``, so ``τc < 0`` during a compressive contact: the plate pushes the robot towards
−θ. The paper writes ``Fc = τc/r``; this project reports the *compressive* force, positive when the
surfaces push each other apart, so ``force_n = F = −τc/r`` (the magnitude of the paper's ``Fc``).
``tau_r_nm`` is eq. 5 as the paper writes it, ``τr = (c + cir)·θ̇r + kr·θr``; it is the negative of
the torque the PD controller commands (Model 2's ``τr,cmd = −kr·θr − c·θ̇r``), and ``P = τr·θ̇r``
and its RMS are what docs/metrics.md uses.

What the paper leaves open (:class:`PaperOptions`)
--------------------------------------------------
- ``impact``: the momentum transfer at contact inception. ``"plastic"``: both velocities are set to
  the common velocity that conserves ``Jr·θ̇r + Je·θ̇e`` ("the conservation of momentum is applied …
  during the transition", §IV-A; "modelled as an inelastic collision", §VI). ``"none"``: the state
  is continuous and only the dynamics switch from Ai to Ac.
- ``separation``: when contact ends. ``"position"``: when the surfaces are level again, ``δ ≤ 0``.
  ``"force"``: when the compressive force ``F`` falls to 0 (a unilateral contact, which cannot
  pull). After a separation, contact is re-armed only once the surfaces have separated (``δ <
  0``), so a robot left "inside" the plate by a force separation does not re-collide at once.

The paper's protocol (:data:`PAPER_PROTOCOL`, equal to ``PaperOptions()``): ``impact="none",
separation="position"``. It is the default of :class:`PaperModel`, :func:`simulate_paper` and
:func:`simulate_paper_batch`, so every command's ``--model paper`` runs it: ``rigtwin simulate``,
``rigtwin sweep`` and ``rigtwin calibrate`` (the last two through the batched integrator). Why:

- *How contact ends.* §IV-A defines the two phases by the bodies, "when the robot and the
  environmental object are independent, and when they are coupled during impact", the coupling
  being "a spring and a damper in parallel acting between the two objects", and says that the
  equations of the contact phase "can be used to find the collision force": ``Fc = τc/r`` (eq. 4)
  is an output of the phase, not what ends it, and eq. 4 has no bound at 0 (the coupling of Ac is
  bilateral). The bodies are coupled while they overlap, ``δ = r·(θr − θe) > 0``, which is also
  how docs/rig.md defines contact; so Ac holds until the surfaces are level again. The force rule
  is a load cell's reading of the contact, which Model 1 does not have.
- *RMS power.* ``P = τr·θ̇r`` with eq. 5's ``τr`` is averaged over the collision's window (0.5 s
  from onset, docs/metrics.md), which spans the whole contact and what follows it, so the rule
  that ends the contact shapes it. The force rule ends the contact while the plate is still inside
  the robot, when the robot has travelled about half as far (peak displacement ≈ 0.15 rad against
  ≈ 0.27 rad) and the rest of the window is eq. 6's free motion; α of the RMS power is then 20–30
  pp below Table II at η = 1, 1.5. With contact until the surfaces are level, it is within 19 pp.
- *Momentum.* The contact phase is a spring and a damper between the bodies, which need no
  common velocity at inception; with the plastic jump the peak force's α, β are about half
  Table II's, and with ``"position"`` as well the RMS power's α, β turn positive (+17 … +103 %),
  against Table II's negative signs.

With the paper's parameters, Table I's ``cp``, ``cm`` (``rigtwin simulate --constants published``),
3 collisions per condition on common strikes, docs/metrics.md on 1 kHz signals: α / β [%] of the
mean peak force (F) and of the mean RMS power (P), the paper's Table II in the last row; "off":
the largest and the mean distance from Table II over its 24 α, β (mean peak force, velocity,
displacement and RMS power):

=================  ===================  ===================  ===================  ===============
options            η = 0.5: F, P        η = 1: F, P          η = 1.5: F, P        off [pp]
=================  ===================  ===================  ===================  ===============
none, position     −29/−44, −17/−36     −41/−58, −22/−45     −49/−66, −21/−47     25 max, 11.9
none, force        −29/−44, −20/−38     −41/−58, −28/−49     −50/−66, −33/−54     30 max, 14.9
plastic, force     −18/−31, −15/−32     −25/−40, −22/−42     −29/−44, −25/−46     33 max, 18.0
plastic, position  −12/−22, +35/+19     −15/−28, +43/+17     −3/−18, +103/+56     106 max, 37.3
Table II           −42/−59, −7/−28      −56/−71, −7/−36      −63/−76, −3/−37
=================  ===================  ===================  ===================  ===============

With the protocol every α and β of the mean peak force and RMS power is within 20 pp of Table II
(at most 18.5 pp, RMS power α at η = 1.5; a test keeps it so) and the peak displacement's α, β are
within 9 pp (the force rule: up to 23 pp, β +11 … +23 % where Table II has ch and cp travelling
alike, −1.3 … +0.8 %). The model's own Table I (``--constants derived``) also comes closer to the
paper's: ``cp`` = 0.82, 1.32, 1.78 against 1, 1.6, 2.18 (the force rule: 0.57, 0.87, 1.14). The
peak velocity's α stays 19–25 pp short of Table II with every option.

With ``"none"`` the force jumps at inception to ``(c + cir)·|θ̇r − θ̇e|/r`` (eq. 4 with a relative
velocity and no penetration yet) and that jump is the collision's peak, so the peak force scales
with the damping *at impact*: the hyperbolic profile starts every collision at ``c0`` and its peak
is flat across ``η`` (≈ 265 N), while ``cp(η)`` and ``cm(η)`` rise with ``η`` (Fig. 4(a): "no
matter what the value of η the peak collision force will stay constant").

The force rule, the unilateral contact, stays available explicitly,
``PaperOptions(separation="force")``, to either integrator; every option stays switchable so the
choice can be revisited.

A 1 kHz grid would miss the top of the inception jump (the force relaxes within ≈ 8 ms) and read
the peak up to ≈ 12 % low, depending on where the strike falls between samples. So ``force_n`` is
*peak-preserving*, as ingest's resampling of a load cell is: the sample whose bin (± half a period)
holds a contact's exact peak, found on the dense output, carries that peak; every other sample is
``F`` at its instant (with ``"position"``, negative where the coupling pulls).
``Signals.info["contacts"]`` lists each contact's (start, end, exact peak), and
:func:`simulate_paper_batch` locates the jump exactly.

Strike variation (``rigtwin.twin.variation.StrikeVariation``)
-----------------------------------------------------
Drawn per cycle (``Trajectory.cycle``): the contact offset ``ε`` shifts the plate's contact surface,
``δ = r·(θr − θe + ε)``, and the coupling of eq. 3/4 acts on that shifted surface
(``θr − θe`` → ``θr − θe + ε``), so a collision still starts with zero penetration;
``friction_factor`` scales the plant's ``cie`` in the ``−(ce + cie)·θ̇e`` term of eqs. 3 and 6 while
``τs`` keeps the controller's nominal feed-forward (``params.cie_ff_nms_per_rad``). The contact
stiffness factor does not apply: Model 1 has no contact spring (the coupling is the robot's own
``kr`` and ``c + cir``).

Replay (``prescribed``): the plate follows the recorded ``θe``, ``θ̇e`` and only the robot rows of
eqs. 3/6 are integrated; a plastic impact then gives the robot the plate's velocity (the ``Je → ∞``
limit of momentum conservation).

Two integrators: :func:`simulate_paper`, the reference (scipy ``solve_ivp``, DOP853 by default,
tight tolerances, terminal events at every phase switch), and :func:`simulate_paper_batch`, a
fixed-step RK4 over many trials at once (numpy arrays of shape ``(n_trials,)``, per-trial phase
masks, each phase switch located inside its step and the step split there) that returns per-strike
metrics.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from rigtwin.twin.damping import Constant, DampingProfile, Hyperbolic
from rigtwin.twin.errors import IntegrationError, ParameterError
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import PrescribedMotion, Signals
from rigtwin.twin.variation import StrikeVariation

__all__ = [
    "PAPER_PROTOCOL",
    "PaperBatchResult",
    "PaperModel",
    "PaperOptions",
    "simulate_paper",
    "simulate_paper_batch",
]

FloatArray = npt.NDArray[np.float64]
_Consts = dict[str, FloatArray]
_REARM_GAP_RAD = 1e-9
"""How far apart [rad] the surfaces must be after a separation before contact is re-armed; the
hysteresis stops a plastic impact followed by instant separation from chattering (Zeno)."""
ImpactRule = Literal["plastic", "none"]
SeparationRule = Literal["force", "position"]


@dataclass(frozen=True, kw_only=True)
class PaperOptions:
    """The choices the paper leaves open (module docstring) and the reference solver's settings.

    The defaults are the paper's protocol (:data:`PAPER_PROTOCOL`); the force rule is
    ``PaperOptions(separation="force")``."""

    impact: ImpactRule = "none"
    separation: SeparationRule = "position"
    method: str = "DOP853"
    rtol: float = 1e-9
    atol: float = 1e-11
    max_step_s: float = 0.01

    def __post_init__(self) -> None:
        if self.impact not in ("plastic", "none"):
            raise ParameterError(f"PaperOptions.impact = {self.impact!r}; use 'plastic' or 'none'")
        if self.separation not in ("force", "position"):
            raise ParameterError(
                f"PaperOptions.separation = {self.separation!r}; use 'force' or 'position'"
            )
        if self.method not in ("DOP853", "LSODA", "RK45", "Radau", "BDF"):
            raise ParameterError(f"PaperOptions.method = {self.method!r} is not a solve_ivp method")


PAPER_PROTOCOL = PaperOptions(impact="none", separation="position")
"""The paper's own protocol for Model 1 (module docstring): no momentum jump at inception, contact
while the surfaces overlap; equal to ``PaperOptions()``. The default of :class:`PaperModel`,
:func:`simulate_paper` and :func:`simulate_paper_batch`, so ``rigtwin simulate``, ``sweep`` and
``calibrate`` run it with ``--model paper``."""


# ---------------------------------------------------------------------------- reference model


@dataclass(frozen=True, kw_only=True)
class _Plant:
    """Constants of eqs. 2–6 for one cycle."""

    Jr: float
    Je: float
    kr: float
    cir: float
    ke: float
    ce: float
    cie_plant: float
    cie_ff: float
    eps: float


def _plant(params: RigParams, friction_factor: float, eps: float) -> _Plant:
    return _Plant(
        Jr=params.Jr_kgm2,
        Je=params.Je_kgm2,
        kr=params.kr_nm_per_rad,
        cir=params.cir_nms_per_rad,
        ke=params.ke_nm_per_rad,
        ce=params.ce_nms_per_rad,
        cie_plant=params.cie_nms_per_rad * friction_factor,
        cie_ff=params.cie_ff_nms_per_rad,
        eps=eps,
    )


@dataclass(frozen=True, kw_only=True, eq=False)
class _Segment:
    t0: float
    t1: float
    contact: bool
    theta0: float
    plant: _Plant
    sol: Any


def _collision_torque(p: _Plant, c: float, y: FloatArray) -> float:
    """Eq. 4 on the contact surface shifted by ε: ``τc = −(c+cir)(θ̇r−θ̇e) − kr(θr−θe+ε)`` [N·m]."""
    return float(-(c + p.cir) * (y[1] - y[3]) - p.kr * (y[0] - y[2] + p.eps))


def simulate_paper(
    params: RigParams,
    profile: DampingProfile,
    *,
    duration_s: float,
    variation: StrikeVariation | None = None,
    sample_rate_hz: float = 1000.0,
    prescribed: PrescribedMotion | None = None,
    options: PaperOptions = PAPER_PROTOCOL,
) -> Signals:
    """Run Model 1 (eqs. 2–6) with ``solve_ivp`` and sample it uniformly at ``sample_rate_hz``.

    Starts with the robot at rest at 0 and the plate at ``θe*(0)``, ``θ̇e*(0)``. Each phase switch
    (contact inception, separation, re-arming) and each cycle boundary ends a solver segment, so
    the switches are located to the solver's tolerance. Returns
    :class:`rigtwin.twin.signals.Signals` (``force_n = −τc/r`` in contact, 0 in free motion;
    ``tau_r_nm`` = eq. 5). ``options`` default to the paper's protocol, :data:`PAPER_PROTOCOL`.
    """
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise ParameterError(f"duration_s = {duration_s!r} must be finite and > 0")
    if not sample_rate_hz > 0:
        raise ParameterError(f"sample_rate_hz = {sample_rate_hz!r} must be > 0")
    traj = params.trajectory
    w = 2.0 * math.pi * traj.frequency_hz
    n_cycles = traj.cycle(duration_s) + 1
    draws = (variation or StrikeVariation.none()).draw(n_cycles)
    r = params.pinion_radius_m
    impact, separation = options.impact, options.separation

    def env_ref(t: float) -> tuple[float, float]:
        return (
            traj.l0_rad + traj.amplitude_rad * math.sin(w * t),
            traj.amplitude_rad * w * math.cos(w * t),
        )

    def make_rhs(p: _Plant, contact: bool, theta0: float) -> Any:
        def rhs(t: float, y: FloatArray) -> list[float]:
            c = profile.damping(y[0], theta0)
            if prescribed is not None:
                th_e, w_e = prescribed.at(t)
                if contact:
                    tau_c = -(c + p.cir) * (y[1] - w_e) - p.kr * (y[0] - th_e + p.eps)
                    return [y[1], tau_c / p.Jr]
                return [y[1], (-p.kr * y[0] - (c + p.cir) * y[1]) / p.Jr]
            th_s, w_s = env_ref(t)
            tau_s = p.ke * th_s + (p.ce + p.cie_ff) * w_s
            env = -p.ke * y[2] - (p.ce + p.cie_plant) * y[3] + tau_s
            if contact:
                tau_c = -(c + p.cir) * (y[1] - y[3]) - p.kr * (y[0] - y[2] + p.eps)
                return [y[1], tau_c / p.Jr, y[3], (env - tau_c) / p.Je]
            return [y[1], (-p.kr * y[0] - (c + p.cir) * y[1]) / p.Jr, y[3], env / p.Je]

        return rhs

    def full_state(t: float, y: FloatArray) -> FloatArray:
        if prescribed is None:
            return np.asarray(y, dtype=float)
        th_e, w_e = prescribed.at(t)
        return np.array([y[0], y[1], th_e, w_e])

    if prescribed is None:
        th_e0, w_e0 = env_ref(0.0)
        y = np.array([0.0, 0.0, th_e0, w_e0])
    else:
        y = np.array([0.0, 0.0])
    t = 0.0
    contact, armed, theta0 = False, False, 0.0
    segments: list[_Segment] = []
    stalled = 0
    while t < duration_s - 1e-12:
        k = draws.index(traj.cycle(t))
        p = _plant(params, float(draws.friction_factor[k]), float(draws.contact_offset_rad[k]))
        if not contact and not armed and _gap(p, full_state(t, y)) < -_REARM_GAP_RAD:
            armed = True
        t_cycle_end = (traj.cycle(t) + 0.25) / traj.frequency_hz
        t_end = min(duration_s, max(t_cycle_end, t + 1e-9))

        def gap_event(tt: float, yy: FloatArray, p: _Plant = p) -> float:
            return _gap(p, full_state(tt, yy))

        def rearm_event(tt: float, yy: FloatArray, p: _Plant = p) -> float:
            return _gap(p, full_state(tt, yy)) + _REARM_GAP_RAD

        def force_event(tt: float, yy: FloatArray, p: _Plant = p, th0: float = theta0) -> float:
            x = full_state(tt, yy)
            return -_collision_torque(p, profile.damping(x[0], th0), x) / r

        event: Any
        if contact:
            event = force_event if separation == "force" else gap_event
            event.direction = -1.0
        elif armed:
            event = gap_event
            event.direction = 1.0
        else:
            event = rearm_event
            event.direction = -1.0
        event.terminal = True
        sol = solve_ivp(
            make_rhs(p, contact, theta0),
            (t, t_end),
            y,
            method=options.method,
            rtol=options.rtol,
            atol=options.atol,
            max_step=options.max_step_s,
            events=event,
            dense_output=True,
        )
        if not sol.success:  # pragma: no cover - tight tolerances on a smooth, non-stiff ODE
            raise IntegrationError(f"paper model: solve_ivp failed at t = {t:.6f} s: {sol.message}")
        t_new = float(sol.t[-1])
        y = np.asarray(sol.y[:, -1], dtype=float)
        segments.append(
            _Segment(t0=t, t1=t_new, contact=contact, theta0=theta0, plant=p, sol=sol.sol)
        )
        stalled = stalled + 1 if t_new - t < 1e-12 else 0
        if stalled > 20:
            raise IntegrationError(
                f"paper model: phase switches chatter at t = {t:.6f} s "
                f"(impact={impact!r}, separation={separation!r}); try other PaperOptions"
            )
        if sol.status == 1:  # a terminal event: switch the phase
            if contact:
                contact, armed = False, False
            elif armed:
                contact, armed = True, False
                theta0 = float(y[0])
                if impact == "plastic":
                    y = _plastic(p, full_state(t_new, y), prescribed is not None)[: len(y)]
            else:
                armed = True
        t = t_new

    return _sample(segments, profile, params, duration_s, sample_rate_hz, full_state, options)


def _gap(p: _Plant, x: FloatArray) -> float:
    """``δ/r = θr − θe + ε`` [rad]; contact while positive."""
    return float(x[0] - x[2] + p.eps)


def _plastic(p: _Plant, x: FloatArray, prescribed: bool) -> FloatArray:
    """Common velocity conserving ``Jr·θ̇r + Je·θ̇e`` (a prescribed plate keeps its velocity)."""
    v = x[3] if prescribed else (p.Jr * x[1] + p.Je * x[3]) / (p.Jr + p.Je)
    return np.array([x[0], v, x[2], v])


def _sample(
    segments: Sequence[_Segment],
    profile: DampingProfile,
    params: RigParams,
    duration_s: float,
    sample_rate_hz: float,
    full_state: Any,
    options: PaperOptions,
) -> Signals:
    n = math.floor(duration_s * sample_rate_hz + 1e-9) + 1
    t_s = np.arange(n) / sample_rate_hz
    cols = np.zeros((4, n))
    force = np.zeros(n)
    damping = np.zeros(n)
    r = params.pinion_radius_m
    starts = np.array([s.t0 for s in segments])
    # A sample on a switch belongs to the segment that starts there (post-impact state).
    owner = np.clip(np.searchsorted(starts, t_s, side="right") - 1, 0, len(segments) - 1)
    for j, seg in enumerate(segments):
        idx = np.flatnonzero(owner == j)
        if idx.size == 0:
            continue
        ys = np.atleast_2d(seg.sol(np.clip(t_s[idx], seg.t0, seg.t1)))
        xs = np.array([full_state(tt, ys[:, m]) for m, tt in enumerate(t_s[idx])]).T
        cols[:, idx] = xs
        c = profile.damping_array(xs[0], seg.theta0)
        damping[idx] = c
        if seg.contact:
            p = seg.plant
            tau_c = -(c + p.cir) * (xs[1] - xs[3]) - p.kr * (xs[0] - xs[2] + p.eps)
            force[idx] = -tau_c / r
    tau_r = (damping + params.cir_nms_per_rad) * cols[1] + params.kr_nm_per_rad * cols[0]
    contacts = []
    for seg in segments:
        if not (seg.contact and seg.t1 > seg.t0):
            continue
        peak, t_peak = _exact_peak_force(seg, profile, r, full_state)
        contacts.append((seg.t0, seg.t1, peak))
        k = math.floor(t_peak * sample_rate_hz + 0.5)  # the sample whose bin holds the peak
        if 0 <= k < n:
            force[k] = max(force[k], peak)
    return Signals(
        t_s=t_s,
        theta_r_rad=cols[0],
        omega_r_rad_s=cols[1],
        theta_e_rad=cols[2],
        omega_e_rad_s=cols[3],
        force_n=force,
        tau_r_nm=tau_r,
        damping_nms_per_rad=damping,
        info={
            "model": PaperModel.name,
            "integrator": f"solve_ivp {options.method}",
            "rtol": options.rtol,
            "atol": options.atol,
            "impact": options.impact,
            "separation": options.separation,
            "n_segments": len(segments),
            "contacts": contacts,
        },
    )


def _exact_peak_force(
    seg: _Segment, profile: DampingProfile, r: float, full_state: Any
) -> tuple[float, float]:
    """Max of ``F`` over one contact segment from the dense output (not the sampled grid) [N],
    and when it occurs [s]."""

    def force(tt: float) -> float:
        x = full_state(tt, seg.sol(tt))
        return -_collision_torque(seg.plant, profile.damping(x[0], seg.theta0), x) / r

    grid = np.linspace(seg.t0, seg.t1, max(64, int((seg.t1 - seg.t0) / 2e-5)))
    values = np.array([force(tt) for tt in grid])
    j = int(np.argmax(values))
    best, when = float(values[j]), float(grid[j])
    if 0 < j < len(grid) - 1:
        res = minimize_scalar(
            lambda tt: -force(tt),
            bounds=(grid[j - 1], grid[j + 1]),
            method="bounded",
            options={"xatol": 1e-10},
        )
        if -float(res.fun) > best:
            best, when = -float(res.fun), float(res.x)
    return best, when


@dataclass(frozen=True, kw_only=True)
class PaperModel:
    """Model 1 as a :class:`rigtwin.twin.signals.Simulator`; its runs carry
    ``source = "paper_model"``. ``options`` default to the paper's protocol,
    :data:`PAPER_PROTOCOL`."""

    name: str = field(default="paper_model", init=False)
    options: PaperOptions = PAPER_PROTOCOL

    def __call__(
        self,
        params: RigParams,
        profile: DampingProfile,
        *,
        duration_s: float,
        variation: StrikeVariation | None = None,
        sample_rate_hz: float = 1000.0,
        prescribed: PrescribedMotion | None = None,
    ) -> Signals:
        return simulate_paper(
            params,
            profile,
            duration_s=duration_s,
            variation=variation,
            sample_rate_hz=sample_rate_hz,
            prescribed=prescribed,
            options=self.options,
        )


# ---------------------------------------------------------------------------- batched model


@dataclass(frozen=True, kw_only=True, eq=False)
class PaperBatchResult:
    """Per-strike metrics of :func:`simulate_paper_batch`, arrays ``(n_trials, n_strikes)``.

    Definitions follow docs/metrics.md on the integrator's grid: onset = first step of the strike's
    cycle with ``F ≥ f_on_n``; ``peak_force_n`` = max ``F`` over the cycle; over the window
    ``[onset, onset + window_s)``: ``peak_displacement_rad`` = max ``|θr − θr(onset)|``,
    ``peak_velocity_rad_s`` = max ``|θ̇r|``, ``rms_power_w`` = ``sqrt(mean(P²))``, ``P = τr·θ̇r``
    (eq. 5). A strike without onset is NaN and ``complete`` False.
    """

    onset_s: FloatArray
    peak_force_n: FloatArray
    peak_displacement_rad: FloatArray
    peak_velocity_rad_s: FloatArray
    rms_power_w: FloatArray
    damping_at_peak_nms_per_rad: FloatArray
    complete: npt.NDArray[np.bool_]
    dt_s: float
    options: PaperOptions


_PARAM_FIELDS: tuple[tuple[str, Callable[[RigParams], float]], ...] = (
    ("Jr", lambda p: p.Jr_kgm2),
    ("Je", lambda p: p.Je_kgm2),
    ("kr", lambda p: p.kr_nm_per_rad),
    ("cir", lambda p: p.cir_nms_per_rad),
    ("cie", lambda p: p.cie_nms_per_rad),
    ("cie_ff", lambda p: p.cie_ff_nms_per_rad),
    ("ke", lambda p: p.ke_nm_per_rad),
    ("ce", lambda p: p.ce_nms_per_rad),
    ("r", lambda p: p.pinion_radius_m),
    ("l0", lambda p: p.trajectory.l0_rad),
    ("A", lambda p: p.trajectory.amplitude_rad),
    ("f", lambda p: p.trajectory.frequency_hz),
)


def _per_trial(values: Any, n: int, what: str) -> list[Any]:
    if isinstance(values, Sequence) and not isinstance(values, str):
        if len(values) != n:
            raise ParameterError(
                f"simulate_paper_batch: {what} has {len(values)} entries, need {n}"
            )
        return list(values)
    return [values] * n


def simulate_paper_batch(
    params: RigParams | Sequence[RigParams],
    profiles: Sequence[Hyperbolic | Constant],
    *,
    n_strikes: int,
    variations: StrikeVariation | Sequence[StrikeVariation | None] | None = None,
    dt_s: float = 1e-3,
    options: PaperOptions = PAPER_PROTOCOL,
    f_on_n: float = 1.0,
    window_s: float = 0.5,
) -> PaperBatchResult:
    """Model 1 over ``len(profiles)`` trials at once: fixed-step RK4, per-trial phase masks.

    Trial ``i`` runs ``profiles[i]`` with ``params[i]`` (or one ``params`` for all) and the
    per-cycle draws of ``variations[i]`` (or one variation for all, or ``None``), from the initial
    state of :func:`simulate_paper`, for ``n_strikes`` strikes (cycles 1 … ``n_strikes``). The state
    is a ``(4, n_trials)`` array; contact is a per-trial mask. A phase switch inside a step is
    located by linear interpolation of its switching function (the gap ``θr − θe + ε``, or ``F`` for
    ``separation="force"``); that trial's step is integrated up to the switch, the switch applied
    (impact map, θ0 latch) and the rest of the step integrated in the new phase, so the force jump
    at inception (``impact="none"``) is caught exactly. Smooth force maxima between steps are
    refined by a parabola through the last three samples. Metrics use the step grid as the uniform
    grid of docs/metrics.md, so ``dt_s = 1e-3`` matches a 1 kHz log. At the default ``dt_s`` the
    peak force agrees with :func:`simulate_paper`'s exact peaks to well within 0.5 %
    (``tests/twin/test_paper.py``), with either separation rule. ``options`` default to the
    paper's protocol, :data:`PAPER_PROTOCOL`, as :func:`simulate_paper`'s do; only ``impact`` and
    ``separation`` apply here (the rest are the reference solver's). Prescribed plate motion is not
    supported here.
    """
    n = len(profiles)
    if n == 0:
        raise ParameterError("simulate_paper_batch: no trials (profiles is empty)")
    if n_strikes < 1:
        raise ParameterError(f"simulate_paper_batch: n_strikes = {n_strikes} must be >= 1")
    if not (dt_s > 0 and math.isfinite(dt_s)):
        raise ParameterError(f"simulate_paper_batch: dt_s = {dt_s!r} must be finite and > 0")
    plist = _per_trial(params, n, "params")
    vlist = _per_trial(variations, n, "variations")
    k: _Consts = {
        key: np.array([get(p) for p in plist], dtype=np.float64) for key, get in _PARAM_FIELDS
    }
    hyper = np.array([isinstance(pr, Hyperbolic) for pr in profiles])
    k["cbase"] = np.array(
        [pr.c0_nms_per_rad if isinstance(pr, Hyperbolic) else pr.c_nms_per_rad for pr in profiles]
    )
    k["span"] = np.array(
        [
            pr.cmax_nms_per_rad - pr.c0_nms_per_rad if isinstance(pr, Hyperbolic) else 0.0
            for pr in profiles
        ]
    )
    k["eta"] = np.array([pr.eta if isinstance(pr, Hyperbolic) else 0.0 for pr in profiles])
    k["w"] = 2.0 * math.pi * k["f"]
    k["inv_Jr"] = 1.0 / k["Jr"]
    k["inv_Je"] = 1.0 / k["Je"]
    k["ce_ff"] = k["ce"] + k["cie_ff"]
    any_hyper = bool(hyper.any())
    n_cyc = n_strikes + 1
    ff = np.ones((n, n_cyc + 1))
    eps_all = np.zeros((n, n_cyc + 1))
    for i, var in enumerate(vlist):
        if var is not None and not var.is_none:
            d = var.draw(n_cyc)
            ff[i], eps_all[i] = d.friction_factor, d.contact_offset_rad

    duration = float(np.max((n_strikes - 1 + 0.75) / k["f"] + window_s + 0.02))
    n_steps = math.ceil(duration / dt_s)
    plastic = options.impact == "plastic"
    force_rule = options.separation == "force"
    rows = np.arange(n)
    h = dt_s

    y = np.zeros((4, n))
    y[2] = k["l0"]
    y[3] = k["A"] * k["w"]
    contact = np.zeros(n, dtype=bool)
    armed = np.zeros(n, dtype=bool)
    k["th0"] = np.zeros(n)

    shape = (n, n_strikes)
    out_onset = np.full(shape, np.nan)
    out_force = np.full(shape, np.nan)
    out_disp = np.full(shape, np.nan)
    out_vel = np.full(shape, np.nan)
    out_rms = np.full(shape, np.nan)
    out_count = np.zeros(shape)
    # accumulators of the current cycle (peak force, onset) and the open window (the rest)
    cur_cycle = np.zeros(n, dtype=int)
    cur_peak = np.full(n, -np.inf)
    cur_has_onset = np.zeros(n, dtype=bool)
    win_open = np.zeros(n, dtype=bool)
    win_end = np.zeros(n)
    win_strike = np.zeros(n, dtype=int)
    th_on = np.zeros(n)
    acc_p2 = np.zeros(n)
    acc_n = np.zeros(n)
    acc_d = np.zeros(n)
    acc_v = np.zeros(n)
    f_prev = np.zeros(n)
    f_prev2 = np.zeros(n)
    run = np.zeros(n, dtype=int)

    def flush_window(idx: npt.NDArray[np.intp]) -> None:
        s = win_strike[idx]
        out_disp[idx, s] = acc_d[idx]
        out_vel[idx, s] = acc_v[idx]
        out_rms[idx, s] = np.sqrt(acc_p2[idx] / np.maximum(acc_n[idx], 1.0))
        out_count[idx, s] = acc_n[idx]
        win_open[idx] = False

    def flush_cycle(idx: npt.NDArray[np.intp]) -> None:
        s = cur_cycle[idx] - 1
        ok = (s >= 0) & (s < n_strikes) & cur_has_onset[idx]
        out_force[idx[ok], s[ok]] = cur_peak[idx[ok]]
        cur_peak[idx] = -np.inf
        cur_has_onset[idx] = False

    def set_cycle_constants(cyc: npt.NDArray[np.intp]) -> None:
        k["cee"] = k["ce"] + k["cie"] * ff[rows, cyc]
        k["eps"] = eps_all[rows, cyc]

    set_cycle_constants(cur_cycle)
    ts_next = _tau_s(0.0, k)
    g_now = _switch_fn(y, contact, k, force_rule, any_hyper)
    for step in range(n_steps):
        t = step * h
        ts0 = ts_next
        tsh = _tau_s(t + 0.5 * h, k)
        ts_next = _tau_s(t + h, k)
        y1 = _rk4(y, h, contact, (ts0, tsh, ts_next), k, any_hyper)
        g1 = _switch_fn(y1, contact, k, force_rule, any_hyper)
        incept = ~contact & armed & (g_now < 0) & (g1 >= 0)
        sep = contact & (g_now > 0) & (g1 <= 0)
        switching = np.flatnonzero(incept | sep)
        f_jump = None
        if switching.size:
            sub = {key: v[switching] for key, v in k.items()}
            frac = np.clip(g_now[switching] / (g_now[switching] - g1[switching]), 0.0, 1.0)
            h_a = frac * h
            c_sub = contact[switching]
            t_a = t + h_a
            ym = _rk4(
                y[:, switching],
                h_a,
                c_sub,
                (ts0[switching], _tau_s(t + 0.5 * h_a, sub), _tau_s(t_a, sub)),
                sub,
                any_hyper,
            )
            was_inc = incept[switching]
            sub["th0"] = np.where(was_inc, ym[0], sub["th0"])
            if plastic:
                v = (sub["Jr"] * ym[1] + sub["Je"] * ym[3]) / (sub["Jr"] + sub["Je"])
                ym[1] = np.where(was_inc, v, ym[1])
                ym[3] = np.where(was_inc, v, ym[3])
            f_jump = (switching, np.where(was_inc, _force(ym, sub, any_hyper), -np.inf))
            h_b = h - h_a
            yb = _rk4(
                ym,
                h_b,
                ~c_sub,
                (_tau_s(t_a, sub), _tau_s(t_a + 0.5 * h_b, sub), ts_next[switching]),
                sub,
                any_hyper,
            )
            y1[:, switching] = yb
            contact[switching] = ~c_sub
            armed[switching] = False
            k["th0"][switching] = sub["th0"]
        y = y1
        t1 = t + h
        cyc1 = np.minimum(np.floor(t1 * k["f"] - 0.25).astype(int) + 1, n_cyc)
        changed = np.flatnonzero(cyc1 != cur_cycle)
        if changed.size:
            flush_cycle(changed)
            cur_cycle[changed] = cyc1[changed]
            set_cycle_constants(cur_cycle)
        g_now = _switch_fn(y, contact, k, force_rule, any_hyper)
        gap = g_now if not force_rule else y[0] - y[2] + k["eps"]
        armed |= ~contact & (gap < -_REARM_GAP_RAD)

        # metrics on the step grid (sample at t1)
        f_now = np.where(contact, _force(y, k, any_hyper), 0.0)
        np.maximum(cur_peak, f_now, out=cur_peak)
        if f_jump is not None:
            idx, fj = f_jump
            cur_peak[idx] = np.maximum(cur_peak[idx], fj)
            run[idx] = 0
        run = np.where(contact, run + 1, 0)
        vertex = (run >= 3) & (f_prev >= f_prev2) & (f_prev > f_now)
        if vertex.any():
            iv = np.flatnonzero(vertex)
            a, b, c = f_prev2[iv], f_prev[iv], f_now[iv]
            cur_peak[iv] = np.maximum(cur_peak[iv], b + (c - a) ** 2 / (8.0 * (2.0 * b - a - c)))
        f_prev2, f_prev = f_prev, f_now

        new_on = ~cur_has_onset & (f_now >= f_on_n) & (cur_cycle >= 1) & (cur_cycle <= n_strikes)
        if new_on.any():
            io = np.flatnonzero(new_on)
            still = io[win_open[io]]
            if still.size:
                flush_window(still)
            cur_has_onset[io] = True
            out_onset[io, cur_cycle[io] - 1] = t1
            win_open[io] = True
            win_end[io] = t1 + window_s
            win_strike[io] = cur_cycle[io] - 1
            th_on[io] = y[0, io]
            acc_p2[io] = acc_n[io] = acc_d[io] = acc_v[io] = 0.0
        closing = win_open & (t1 >= win_end - 1e-9)
        if closing.any():
            flush_window(np.flatnonzero(closing))
        if win_open.any():
            c_now = _damping(y[0], k, any_hyper)
            power = ((c_now + k["cir"]) * y[1] + k["kr"] * y[0]) * y[1]
            wo = win_open
            acc_p2 += np.where(wo, power * power, 0.0)
            acc_n += wo
            np.maximum(acc_d, np.where(wo, np.abs(y[0] - th_on), 0.0), out=acc_d)
            np.maximum(acc_v, np.where(wo, np.abs(y[1]), 0.0), out=acc_v)

    flush_cycle(rows)
    open_idx = np.flatnonzero(win_open)
    if open_idx.size:
        flush_window(open_idx)
    has = ~np.isnan(out_onset)
    c_peak = np.where(
        hyper[:, None],
        k["cbase"][:, None] + k["span"][:, None] * (1.0 - np.exp(-k["eta"][:, None] * out_disp)),
        k["cbase"][:, None],
    )
    complete = has & (out_count >= round(window_s / h) - 1)
    return PaperBatchResult(
        onset_s=out_onset,
        peak_force_n=np.where(has, out_force, np.nan),
        peak_displacement_rad=out_disp,
        peak_velocity_rad_s=out_vel,
        rms_power_w=out_rms,
        damping_at_peak_nms_per_rad=np.where(has, c_peak, np.nan),
        complete=complete,
        dt_s=dt_s,
        options=options,
    )


def _tau_s(t: float | FloatArray, k: _Consts) -> FloatArray:
    """Eq. 2, ``τs = ke·θe* + (ce + ĉie)·θ̇e*`` at ``t`` [N·m]."""
    wt = k["w"] * t
    return np.asarray(
        k["ke"] * (k["l0"] + k["A"] * np.sin(wt)) + k["ce_ff"] * (k["A"] * k["w"]) * np.cos(wt)
    )


def _damping(th_r: FloatArray, k: _Consts, any_hyper: bool) -> FloatArray:
    if not any_hyper:
        return k["cbase"]
    return np.asarray(k["cbase"] + k["span"] * (1.0 - np.exp(-k["eta"] * np.abs(th_r - k["th0"]))))


def _force(y: FloatArray, k: _Consts, any_hyper: bool) -> FloatArray:
    """``F = −τc/r`` (eq. 4, compressive positive) [N]."""
    cr = _damping(y[0], k, any_hyper) + k["cir"]
    return np.asarray((cr * (y[1] - y[3]) + k["kr"] * (y[0] - y[2] + k["eps"])) / k["r"])


def _switch_fn(
    y: FloatArray, contact: npt.NDArray[np.bool_], k: _Consts, force_rule: bool, any_hyper: bool
) -> FloatArray:
    """Free: the gap ``θr − θe + ε`` (contact as it rises through 0); contact: ``F`` or gap."""
    gap = y[0] - y[2] + k["eps"]
    if not force_rule:
        return np.asarray(gap)
    return np.where(contact, _force(y, k, any_hyper), gap)


def _deriv(
    y: FloatArray, contact: npt.NDArray[np.bool_], tau_s: FloatArray, k: _Consts, any_hyper: bool
) -> FloatArray:
    """Eqs. 3 (contact) and 6 (free) for every trial, ``(4, n)``."""
    th_r, w_r, th_e, w_e = y
    cr = _damping(th_r, k, any_hyper) + k["cir"]
    tau_c = -cr * (w_r - w_e) - k["kr"] * (th_r - th_e + k["eps"])
    tau_free = -k["kr"] * th_r - cr * w_r
    out = np.empty_like(y)
    out[0] = w_r
    out[1] = np.where(contact, tau_c, tau_free) * k["inv_Jr"]
    out[2] = w_e
    out[3] = (tau_s - k["ke"] * th_e - k["cee"] * w_e - np.where(contact, tau_c, 0.0)) * k["inv_Je"]
    return out


def _rk4(
    y: FloatArray,
    h: float | FloatArray,
    contact: npt.NDArray[np.bool_],
    tau_s: tuple[FloatArray, FloatArray, FloatArray],
    k: _Consts,
    any_hyper: bool,
) -> FloatArray:
    """One classical RK4 step of length ``h`` (scalar or per trial); ``tau_s`` at t, t+h/2, t+h."""
    half = 0.5 * np.asarray(h)
    k1 = _deriv(y, contact, tau_s[0], k, any_hyper)
    k2 = _deriv(y + half * k1, contact, tau_s[1], k, any_hyper)
    k3 = _deriv(y + half * k2, contact, tau_s[1], k, any_hyper)
    k4 = _deriv(y + np.asarray(h) * k3, contact, tau_s[2], k, any_hyper)
    return np.asarray(y + (np.asarray(h) / 6.0) * (k1 + 2.0 * (k2 + k3) + k4))
