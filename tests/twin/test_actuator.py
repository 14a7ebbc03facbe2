"""Gearhead friction and the EPOS loop (docs/actuator.md): hand-derived cases in both
realisations of Model 2, stick-slip without chatter or energy gain, default runs as before
(within the last bits of numpy's kernels). (The twin's agreement with the ODE with every term
on: tests/twin/test_pybullet_twin.py.)"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rigtwin.twin.actuator import ControllerLoop, FixedStepFriction, HeldCommand, MotorFriction
from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.params import ParameterError, RigParams, Trajectory
from rigtwin.twin.physical import PhysicalModel, simulate_physical
from rigtwin.twin.pybullet_twin import PyBulletTwin, simulate_twin
from rigtwin.twin.signals import PrescribedMotion, Signals
from rigtwin.twin.variation import StrikeVariation

FAR = Trajectory(l0_rad=20.0, amplitude_rad=0.0)  # no drive, the plate never touches
AT_REST_FAR = (20.0, 0.0)
SIMULATORS = [pytest.param(simulate_physical, id="ode"), pytest.param(simulate_twin, id="twin")]


# ---------------------------------------------------------------- off by default: bitwise


def test_terms_given_as_off_are_todays_parameters() -> None:
    explicit = RigParams.from_manifest({
        "robot_coulomb_nm": 0.0, "environment_coulomb_nm": 0, "controller_delay_periods": 0,
        "velocity_average_samples": 1})
    assert explicit == RigParams()
    assert explicit.to_manifest() == RigParams().to_manifest()
    assert explicit.as_flat_dict() == RigParams().as_flat_dict()


@pytest.mark.determinism
@pytest.mark.parametrize("sim", SIMULATORS)
def test_runs_with_terms_given_as_off_are_bitwise_todays(sim: PhysicalModel) -> None:
    prof = Hyperbolic(eta=1.0)
    var = StrikeVariation(contact_stiffness_rel_std=0.05, friction_rel_std=0.1,
                          contact_offset_std_rad=0.02, seed=3)
    off = RigParams(robot_coulomb_nm=0.0, environment_coulomb_nm=0.0, robot_stribeck_nm=None,
                    controller_period_s=None, controller_delay_periods=0,
                    velocity_average_samples=1, robot_torque_limit_nm=None)
    a = sim(RigParams(), prof, duration_s=1.2, variation=var)
    b = sim(off, prof, duration_s=1.2, variation=var)
    for name, column in a.columns().items():
        assert np.array_equal(getattr(b, name), column), name
    assert a.info == b.info


REFERENCE = Path(__file__).with_name("default_runs.json")
"""The seven signal columns of four default runs (every 20th sample), recorded from the code
before the actuator terms existed: ``python -m tests.twin.test_actuator`` rewrites it, on purpose
only. Its runs must be reproduced to :data:`RUN_TOLERANCE` of each signal's largest magnitude."""
RUN_TOLERANCE = 1e-9
"""PyBullet's stepping and the ODE's DOP853 are deterministic, but numpy's kernels (the damping
profile's transcendental functions, the ODE's norms) differ in the last bits between SIMD levels
and library builds; over 1.2 s of damped motion those bits grow to ~1e-13 of a signal's scale.
A change of the default model moves the signals by 1e-4 or more."""
STRIDE = 20


def default_runs() -> dict[str, Signals]:
    """Free runs of the twin and the ODE, and replays of the ODE's plate motion by both."""
    var = StrikeVariation(contact_stiffness_rel_std=0.05, friction_rel_std=0.1,
                          contact_offset_std_rad=0.02, seed=3)
    p = RigParams()
    runs = {"twin/free": simulate_twin(p, Hyperbolic(eta=1.0), duration_s=1.2, variation=var),
            "physical/free": simulate_physical(p, Hyperbolic(eta=1.0), duration_s=1.2,
                                               variation=var)}
    ode = runs["physical/free"]
    motion = PrescribedMotion(t_s=ode.t_s, theta_e_rad=ode.theta_e_rad,
                              omega_e_rad_s=ode.omega_e_rad_s)
    for name, sim in (("twin", simulate_twin), ("physical", simulate_physical)):
        runs[f"{name}/replay"] = sim(p, Constant(c_nms_per_rad=1.0), duration_s=1.2,
                                     prescribed=motion, initial=(0.01, -0.2, 4.0, 1.0))
    return runs


def _sampled(s: Signals) -> dict[str, list[float]]:
    return {name: [float(v) for v in getattr(s, name)[::STRIDE]] for name in SIGNAL_COLUMNS}


SIGNAL_COLUMNS = ("theta_r_rad", "omega_r_rad_s", "theta_e_rad", "omega_e_rad_s", "force_n",
                  "tau_r_nm", "damping_nms_per_rad")


@pytest.mark.determinism
def test_default_runs_reproduce_the_signals_from_before_the_terms() -> None:
    """With every actuator term at its default (off), the twin and the ODE run as they did
    before the terms existed: what this protects is the default model itself."""
    expected = json.loads(REFERENCE.read_text(encoding="utf-8"))
    runs = default_runs()
    # two values printed (as float.hex) by the code before the terms, on another machine
    assert float(runs["twin/free"].force_n.max()) == pytest.approx(
        float.fromhex("0x1.58fdce6f2fdf9p+4"), rel=RUN_TOLERANCE)
    assert float(runs["physical/free"].theta_r_rad[900]) == pytest.approx(
        float.fromhex("-0x1.4dcc1f62c6564p-6"), rel=RUN_TOLERANCE)
    for name, signals in runs.items():
        assert len(signals.t_s) == expected[name]["samples"], name
        for column, values in _sampled(signals).items():
            want = np.asarray(expected[name]["columns"][column])
            scale = float(np.abs(want).max())
            np.testing.assert_allclose(values, want, rtol=0, atol=RUN_TOLERANCE * scale,
                                       err_msg=f"{name}: {column}")


# ---------------------------------------------------------------- friction, hand-derived


def coulomb_rest(theta0: float, kr: float, fc: float) -> list[float]:
    """The turning points of ``J·θ̈ = −kr·θ − Fc·sgn(θ̇)`` released at rest from ``θ0`` (pure
    Coulomb, ``Fs = Fc``): each half swing ``θ → 2·Fc/kr·sgn(θ) − θ`` about the shifted
    equilibrium ``Fc/kr·sgn(θ)``, until ``kr·|θ| ≤ Fc`` holds it."""
    points = [theta0]
    while kr * abs(points[-1]) > fc:
        x = points[-1]
        points.append(2.0 * math.copysign(fc / kr, x) - x)
    return points


@pytest.mark.parametrize("sim", SIMULATORS)
def test_coulomb_step_of_torque_matches_the_closed_form(sim: PhysicalModel) -> None:
    """Released at rest from θ0 with ``kr·θ0 > Fc``: the spring's step of torque ``τ = −kr·θ0``
    starts the robot at ``θ̈ = −(τ·sgn − Fc)/J``; each half swing is ``θ(t) = θeq + (θs −
    θeq)·cos(ωn·t)`` (``θeq = Fc/kr·sgn(θs)``, ``ωn = √(kr/J)``), and the robot sticks for good
    where ``kr·|θ| ≤ Fc``."""
    kr, fc = 8.0, 0.5
    params = RigParams(trajectory=FAR, cir_nms_per_rad=0.0, robot_coulomb_nm=fc)
    out = sim(params, Constant(c_nms_per_rad=0.0), duration_s=1.5,
              initial=(0.3, 0.0, *AT_REST_FAR))
    J = params.Jr_kgm2
    wn = math.sqrt(kr / J)
    points = coulomb_rest(0.3, kr, fc)
    assert points[-1] == pytest.approx(0.05)
    tol = 1e-6 if sim is simulate_physical else 2e-4
    # the first half swing, sample by sample
    first = out.t_s < math.pi / wn
    eq = fc / kr
    exact = eq + (0.3 - eq) * np.cos(wn * out.t_s[first])
    assert np.max(np.abs(out.theta_r_rad[first] - exact)) < tol
    # the initial acceleration (τ − Fc)/J, from the first samples: θ ≈ θ0 + ½·a·t²
    a0 = -(kr * 0.3 - fc) / J
    assert 2.0 * (out.theta_r_rad[2] - 0.3) / out.t_s[2] ** 2 == pytest.approx(a0, rel=2e-3)
    # stuck for good at the last turning point: exactly still, no chatter
    settled = out.t_s > (len(points) - 1) * math.pi / wn + 0.01
    assert np.max(np.abs(out.theta_r_rad[settled] - points[-1])) < tol
    assert np.all(out.omega_r_rad_s[settled] == 0.0) if sim is simulate_physical else (
        np.max(np.abs(out.omega_r_rad_s[settled])) < 1e-12)
    assert np.ptp(out.theta_r_rad[settled]) < 1e-12


@pytest.mark.parametrize("sim", SIMULATORS)
@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_below_breakaway_the_robot_stays_stuck(sim: PhysicalModel, side: float) -> None:
    """``kr·|θ0|`` just under the static friction ``Fs`` (above ``Fc``): not a step moves."""
    params = RigParams(trajectory=FAR, robot_coulomb_nm=0.3, robot_stribeck_nm=0.6,
                       robot_stribeck_velocity_rad_s=0.02)
    theta0 = side * 0.999 * 0.6 / 8.0
    out = sim(params, Hyperbolic(eta=1.0), duration_s=1.0, initial=(theta0, 0.0, *AT_REST_FAR))
    assert np.all(out.theta_r_rad == theta0)
    assert np.all(out.omega_r_rad_s == 0.0)


@pytest.mark.parametrize("sim", SIMULATORS)
def test_above_breakaway_the_robot_slips_with_stribeck_friction(sim: PhysicalModel) -> None:
    """Just above ``Fs``: the robot breaks away; once slipping fast (``|θ̇| ≫ vs``) the friction
    is ``Fc``, so ``J·θ̈ = −kr·θ − (c + cir)·θ̇ + Fc`` there (moving towards −θ)."""
    params = RigParams(trajectory=FAR, robot_coulomb_nm=0.3, robot_stribeck_nm=0.6,
                       robot_stribeck_velocity_rad_s=0.02)
    theta0 = 1.02 * 0.6 / 8.0
    prof = Constant(c_nms_per_rad=0.2)
    out = sim(params, prof, duration_s=0.4, initial=(theta0, 0.0, *AT_REST_FAR))
    assert out.theta_r_rad[-1] < theta0 - 0.01
    acc = np.gradient(out.omega_r_rad_s, out.t_s)
    fast = np.abs(out.omega_r_rad_s) > 10 * 0.02
    fast[:3] = fast[-3:] = False
    expected = (-8.0 * out.theta_r_rad - (0.2 + 0.8) * out.omega_r_rad_s + 0.3) / params.Jr_kgm2
    assert fast.sum() > 20
    assert np.max(np.abs(acc[fast] - expected[fast])) < 0.02 * np.max(np.abs(expected[fast]))


@pytest.mark.parametrize("sim", SIMULATORS)
def test_plate_held_by_static_friction_above_its_drive(sim: PhysicalModel) -> None:
    """The plate's friction (20 N·m) exceeds anything its PD can command for a 0.05 rad swing:
    it never moves from its start."""
    traj = Trajectory(l0_rad=10.0, amplitude_rad=0.05, frequency_hz=1.0)
    params = RigParams(trajectory=traj, environment_coulomb_nm=20.0)
    out = sim(params, Constant(c_nms_per_rad=1.0), duration_s=1.0,
              initial=(0.0, 0.0, 10.0, 0.0))
    assert np.all(out.theta_e_rad == 10.0)
    assert np.max(np.abs(out.omega_e_rad_s)) < 1e-15  # Bullet's solver leaves ~1e-19 rad/s


def test_friction_level_and_rest() -> None:
    f = MotorFriction(coulomb_nm=0.3, static_nm=0.5, stribeck_velocity_rad_s=0.1)
    assert f.level(0.0) == 0.5
    assert f.level(0.1) == pytest.approx(0.3 + 0.2 * math.exp(-1.0))
    assert f.level(-0.1) == f.level(0.1)
    assert f.level(10.0) == pytest.approx(0.3)
    assert np.allclose(f.level_array(np.array([0.0, 0.1, -3.0])),
                       [f.level(0.0), f.level(0.1), f.level(-3.0)])
    assert f.at_rest(0.2) == 0.2  # held: friction balances the torque
    assert f.at_rest(-0.9) == -0.5  # breaking away at Fs
    assert f.start(2.0, 0.0) == pytest.approx(f.level(2.0))
    assert f.start(-2.0, 0.0) == pytest.approx(-f.level(2.0))
    assert MotorFriction.of(RigParams(robot_coulomb_nm=0.4), "robot") == MotorFriction(
        coulomb_nm=0.4, static_nm=0.4, stribeck_velocity_rad_s=1.0)
    assert not MotorFriction.of(RigParams(), "environment").is_on


finite = st.floats(-1e3, 1e3, allow_nan=False)


@given(v=finite, tau=finite, h_over_j=st.floats(1e-4, 1.0), level=st.floats(0.0, 10.0))
def test_implicit_friction_only_shrinks_the_step_velocity(
    v: float, tau: float, h_over_j: float, level: float
) -> None:
    """The time-stepped friction never adds energy: with it the step ends at ``|v⁺| ≤ |v*|``
    (``v*`` the frictionless step), never reversing ``v*``; its torque stays within ``±L``."""
    tf, stuck = MotorFriction.step(v, tau, h_over_j, level)
    v_star = v + h_over_j * tau
    v_plus = v + h_over_j * (tau - tf)
    assert abs(tf) <= level * (1 + 1e-12) + 1e-300
    assert abs(v_plus) <= abs(v_star) * (1 + 1e-12) + 1e-9
    assert v_plus * v_star >= -1e-9 * (abs(v_star) + 1.0)
    if stuck:
        assert abs(v_plus) <= 1e-9 * (abs(v) + abs(h_over_j * tau) + 1.0)


RELEASED_WITH_FRICTION = {
    "theta": st.floats(-1.0, 1.0), "omega": st.floats(-10.0, 10.0), "eta": st.floats(0.0, 3.0),
    "fc": st.floats(0.0, 1.0), "hump": st.floats(0.0, 1.0), "vs": st.floats(0.005, 1.0),
}
"""A robot released anywhere with any Coulomb–Stribeck friction and hyperbolic profile."""


def released(sim: PhysicalModel, theta: float, omega: float, eta: float, fc: float,
             hump: float, vs: float) -> tuple[Signals, np.ndarray]:
    """A free run (no drive, no contact, no viscous friction) and its robot energy
    ``½·Jr·θ̇r² + ½·kr·θr²`` [J]."""
    params = RigParams(trajectory=FAR, cir_nms_per_rad=0.0, robot_coulomb_nm=fc,
                       robot_stribeck_nm=fc + hump, robot_stribeck_velocity_rad_s=vs)
    out = sim(params, Hyperbolic(eta=eta), duration_s=0.5, initial=(theta, omega, *AT_REST_FAR))
    energy = 0.5 * params.Jr_kgm2 * out.omega_r_rad_s**2 + 0.5 * 8.0 * out.theta_r_rad**2
    return out, energy


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**RELEASED_WITH_FRICTION)
def test_friction_never_adds_energy_in_the_ode(**case: float) -> None:
    """``dE/dt = −c·θ̇² − |θ̇|·L(θ̇) ≤ 0``, stick-slip included (within the tolerance)."""
    _, energy = released(PhysicalModel(rtol=1e-10, atol=1e-12), **case)
    assert np.all(np.diff(energy) <= 1e-7 * energy[0] + 1e-15)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**RELEASED_WITH_FRICTION)
def test_friction_never_adds_energy_in_the_twin(**case: float) -> None:
    """As in the ODE, within the step's O((ω·dt)²) wobble of the discrete energy; once stuck the
    robot does not move at all."""
    out, energy = released(simulate_twin, **case)
    assert np.all(np.diff(energy) <= 2e-3 * max(energy[0], 1e-12))
    assert energy[-1] <= energy[0] * (1 + 1e-3) + 1e-15  # 1e-15 J: a stuck step's round-off
    if np.all(out.omega_r_rad_s[-50:] == 0.0):
        assert np.ptp(out.theta_r_rad[-50:]) == 0.0


# ---------------------------------------------------------------- the EPOS loop


def test_held_command_averages_the_last_samples_and_delays_whole_periods() -> None:
    loop = ControllerLoop(period_s=1e-3, delay_periods=2, average_samples=3)
    held = HeldCommand(loop, 8.0, Constant(c_nms_per_rad=0.5))
    omegas = [1.0, 2.0, 4.0, 8.0, 16.0]
    thetas = [0.1, 0.2, 0.3, 0.4, 0.5]
    got = [held.tick(th, om, 0.0) for th, om in zip(thetas, omegas, strict=True)]
    history = [omegas[0]] * 2 + omegas  # before the run: at rest in the start state

    def command(k: int) -> float:
        k = max(k, 0)
        mean = sum(history[k:k + 3]) / 3.0
        return -8.0 * thetas[k] - 0.5 * mean

    assert [u for u, _ in got] == pytest.approx([command(k - 2) for k in range(5)])
    assert all(c == 0.5 for _, c in got)
    clipped = HeldCommand(ControllerLoop(period_s=1e-3, torque_limit_nm=1.0), 8.0,
                          Constant(c_nms_per_rad=0.0))
    assert clipped.tick(1.0, 0.0, 0.0) == (-1.0, 0.0)
    assert clipped.tick(-0.05, 0.0, 0.0) == (pytest.approx(0.4), 0.0)


def fundamental(x: np.ndarray, t: np.ndarray, w: float) -> complex:
    """``Σ x·e^(−jωt)`` over samples spanning whole periods (mean removed)."""
    return complex(np.sum((x - x.mean()) * np.exp(-1j * w * t)))


def staircase_fundamental(u: np.ndarray, t_ticks: np.ndarray, period: float, w: float) -> complex:
    """The exact ``∫ u(t)·e^(−jωt) dt`` of a zero-order-held command ``u`` (value ``u[k]`` on
    ``[t_k, t_k + T)``)."""
    u = u - u.mean()
    return complex(np.sum(u * (np.exp(-1j * w * (t_ticks + period)) - np.exp(-1j * w * t_ticks))
                          / (-1j * w)))


@pytest.mark.parametrize("sim", SIMULATORS)
@pytest.mark.parametrize(("period", "delay"), [(0.01, 2), (0.005, 0)])
def test_delayed_pd_lags_by_the_delay_plus_half_a_period(
    sim: PhysicalModel, period: float, delay: int
) -> None:
    """The plate, stiffly in contact, drives the robot at a known frequency ``f``; the command the
    sampled, delayed, held P controller applies lags the continuous law ``−kr·θr`` by
    ``ω·(d·T + T/2)`` (the hold's fundamental is delayed by half a period). (No D term: the
    staircase's ripple, fed back through θ̇r, would alias onto ``f`` when sampled.)"""
    f = 2.0
    w = 2.0 * math.pi * f
    params = RigParams(contact_stiffness_n_per_m=2.0e5, contact_damping_ns_per_m=2000.0,
                       controller_period_s=period, controller_delay_periods=delay)
    t = np.arange(0, 2501) * 1e-3
    motion = PrescribedMotion(t_s=t, theta_e_rad=-0.3 + 0.1 * np.sin(w * t),
                              omega_e_rad_s=0.1 * w * np.cos(w * t))
    out = sim(params, Constant(c_nms_per_rad=0.0), duration_s=2.5, prescribed=motion,
              initial=(-0.2925, 0.1 * w, 0, 0))
    assert np.all(out.force_n > 0)  # in contact throughout
    window = (out.t_s >= 0.5) & (out.t_s < 2.5)  # four whole periods, the start's ringing gone
    continuous = -8.0 * out.theta_r_rad
    step = round(period / 1e-3)
    ticks = np.flatnonzero(window)[::step]
    a = fundamental(continuous[window], out.t_s[window], w)
    b = staircase_fundamental(out.tau_r_nm[ticks], out.t_s[ticks], period, w)
    lag = math.remainder(np.angle(a) - np.angle(b), 2 * math.pi)
    assert lag == pytest.approx(w * (delay + 0.5) * period, rel=2e-3)


@pytest.mark.parametrize("sim", SIMULATORS)
def test_loop_commands_are_the_averaged_delayed_samples(sim: PhysicalModel) -> None:
    """In a collision, every loop instant's command is ``−kr·θr − c·mean(last N θ̇r)`` of the
    samples ``d`` instants earlier, held until the next instant, clipped to the limit."""
    period, delay, n_avg, limit = 2e-3, 1, 4, 0.3
    params = RigParams(controller_period_s=period, controller_delay_periods=delay,
                       velocity_average_samples=n_avg, robot_torque_limit_nm=limit)
    prof = Hyperbolic(eta=1.0)
    out = sim(params, prof, duration_s=1.0)
    step = 2
    th, om, tau = out.theta_r_rad[::step], out.omega_r_rad_s[::step], out.tau_r_nm[::step]
    c = out.damping_nms_per_rad[::step]
    k = np.arange(delay + n_avg, len(th))
    src = k - delay
    mean = np.mean([om[src - j] for j in range(n_avg)], axis=0)
    expected = np.clip(-8.0 * th[src] - c[k] * mean, -limit, limit)
    assert np.max(np.abs(tau[k] - expected)) < 1e-9
    assert np.any(np.abs(tau) == limit)  # the strike drives the command into its limit
    # held between instants
    assert np.all(out.tau_r_nm[1::step][: len(tau) - 1] == tau[: len(tau) - 1])


@pytest.mark.parametrize("sim", SIMULATORS)
def test_torque_limit_clips_the_continuous_controller(sim: PhysicalModel) -> None:
    """From θ0 = 1 rad the PD asks −8 N·m; limited to 2 N·m (no viscous friction) the robot
    starts at θ̈ = −2/Jr."""
    params = RigParams(trajectory=FAR, robot_torque_limit_nm=2.0, cir_nms_per_rad=0.0)
    out = sim(params, Constant(c_nms_per_rad=0.2), duration_s=0.3,
              initial=(1.0, 0.0, *AT_REST_FAR))
    assert np.all(np.abs(out.tau_r_nm) <= 2.0)
    assert out.tau_r_nm[0] == -2.0
    assert 2.0 * (out.theta_r_rad[2] - 1.0) / out.t_s[2] ** 2 == pytest.approx(
        -2.0 / params.Jr_kgm2, rel=2e-3)
    unclipped = -8.0 * out.theta_r_rad - 0.2 * out.omega_r_rad_s
    inside = np.abs(unclipped) < 2.0
    assert inside.any()
    assert np.allclose(out.tau_r_nm[inside], unclipped[inside])


def test_loop_period_must_be_whole_twin_steps() -> None:
    params = RigParams(controller_period_s=1.5e-3)
    with pytest.raises(ParameterError, match=r"controller_period_s = 0\.0015 is not a whole "
                                             r"number of twin steps"):
        PyBulletTwin()(params, Constant(c_nms_per_rad=1.0), duration_s=0.1)
    out = PyBulletTwin(dt_s=5e-4)(params, Constant(c_nms_per_rad=1.0), duration_s=0.1)
    assert out.info["controller"]["period_s"] == 1.5e-3


# ---------------------------------------------------------------- the smooth and dynamic laws


def test_smooth_law_by_hand() -> None:
    """``tanh(ω/w)·Fc``: ``tanh(1)·Fc`` at ``ω = w``, slope ``Fc/w`` at rest, odd, ``Fc`` fast."""
    f = MotorFriction(coulomb_nm=0.3, static_nm=0.3, width_rad_s=0.02)
    assert f.law == "smooth"
    assert f.smooth(0.02)[0] == pytest.approx(math.tanh(1.0) * 0.3, rel=1e-12)
    assert f.smooth(0.0) == (0.0, pytest.approx(0.3 / 0.02, rel=1e-12))
    assert f.smooth(-0.02)[0] == -f.smooth(0.02)[0]
    assert f.smooth(5.0)[0] == pytest.approx(0.3, rel=1e-12)
    # with a hump: tanh(ω/w)·L(ω), and the slope is the derivative of that product
    g = MotorFriction(coulomb_nm=0.3, static_nm=0.5, stribeck_velocity_rad_s=0.1, width_rad_s=0.02)
    for w in (-0.3, -0.05, 0.01, 0.08, 0.4):
        assert g.smooth(w)[0] == pytest.approx(math.tanh(w / 0.02) * g.level(w), rel=1e-12)
        num = (g.smooth(w + 1e-7)[0] - g.smooth(w - 1e-7)[0]) / 2e-7
        assert g.smooth(w)[1] == pytest.approx(num, rel=1e-5, abs=1e-6 * 0.5 / 0.02)


def test_the_twins_per_run_friction_steps_each_law_as_its_own_step() -> None:
    """The twin's friction with its law chosen once per run steps each law exactly as the law's
    own step does (one process, the same inputs: bit for bit); its first step starts from the
    continuous model's friction, and it keeps LuGre's bristle state from one step to the next."""
    h_j, dt, kick = 0.5, 1e-3, 0.25
    cases = [(0.3, -1.0, 0.31), (-0.01, 0.05, 0.0), (2.0, 0.4, 1.9), (0.0, 0.2, 0.0)]
    stick = MotorFriction(coulomb_nm=0.3, static_nm=0.45, stribeck_velocity_rad_s=0.05)
    run = FixedStepFriction(stick, h_over_j=h_j, dt_s=dt, omega0_rad_s=0.0)
    tf, stuck, v_half = run.first(0.0, 0.2, kick)  # at rest under |τa| < Fs: held
    assert (tf, stuck, v_half) == (pytest.approx(0.2), True, 0.0)
    for v, tau, w in cases:
        assert run.step(v, tau, w) == MotorFriction.step(v, tau, h_j, stick.level(w))

    smooth = MotorFriction(coulomb_nm=0.3, static_nm=0.5, stribeck_velocity_rad_s=0.1,
                           width_rad_s=0.02)
    run = FixedStepFriction(smooth, h_over_j=h_j, dt_s=dt, omega0_rad_s=0.1)
    tf, stuck, v_half = run.first(0.1, 0.7, kick)
    assert (tf, stuck) == (smooth.smooth(0.1)[0], False)
    assert v_half == 0.1 - kick * (0.7 - tf)
    for v, tau, w in cases:
        assert run.step(v, tau, w) == (smooth.smooth_step(v, tau, h_j, w), False)

    lugre = MotorFriction(coulomb_nm=0.3, static_nm=0.45, stribeck_velocity_rad_s=0.05,
                          bristle_stiffness_nm_per_rad=60.0, bristle_damping_nms_per_rad=0.3)
    run = FixedStepFriction(lugre, h_over_j=h_j, dt_s=dt, omega0_rad_s=0.2)
    z = lugre.bristle_start(0.2)
    assert run.z_rad == z
    assert run.first(0.2, 0.1, kick)[:2] == (lugre.steady(0.2), False)
    z = lugre.bristle_step(z, 0.2, dt)[1]
    for v, tau, w in cases:
        tf, z = lugre.bristle_step(z, w, dt)
        assert run.step(v, tau, w) == (tf, False)
    assert run.z_rad == z


def test_lugre_steady_state_is_coulomb_stribeck() -> None:
    """At constant ``ω`` the bristle state settles where ``σ0·z = sgn(ω)·L(ω)``, ``ż = 0``: the
    steady LuGre friction is the stick-slip law's Coulomb–Stribeck value, at any speed."""
    f = MotorFriction(coulomb_nm=0.3, static_nm=0.45, stribeck_velocity_rad_s=0.05,
                      bristle_stiffness_nm_per_rad=60.0, bristle_damping_nms_per_rad=0.3)
    for w in (-2.0, -0.05, 0.01, 0.04, 0.2, 3.0):
        z = 0.0
        for _ in range(20000):
            tf, z = f.bristle_step(z, w, 1e-3)
        assert tf == pytest.approx(math.copysign(f.level(w), w), rel=1e-9)
        assert f.bristle_rate(w, z) == pytest.approx(0.0, abs=1e-9 * abs(w))
        assert f.bristle_start(w) == pytest.approx(z, rel=1e-9)


def test_dahl_pre_sliding_stiffness_is_sigma0() -> None:
    """Dahl (LuGre without hump or bristle damping) from relaxed bristles: the friction grows
    with the displacement at the rate ``σ0`` (its pre-sliding stiffness) and saturates at
    ``Fc``, ``τ(x) = Fc·(1 − exp(−σ0·x/Fc))`` for a monotone displacement ``x``."""
    f = MotorFriction(coulomb_nm=0.3, static_nm=0.3, bristle_stiffness_nm_per_rad=60.0)
    z, x, h, w = 0.0, 0.0, 1e-4, 0.01
    for _ in range(200):
        _, z = f.bristle_step(z, w, h)
        x += w * h
        assert f.bristle_torque(w, z) == pytest.approx(0.3 * -math.expm1(-60.0 * x / 0.3),
                                                       rel=1e-9)
    assert f.bristle_torque(w, 0.0) == 0.0
    assert (f.bristle_torque(w, 1e-8) - f.bristle_torque(w, 0.0)) / 1e-8 == pytest.approx(60.0)


SOFT = pytest.mark.parametrize("law", [
    pytest.param({"robot_friction_width_rad_s": 0.02}, id="smooth"),
    pytest.param({"robot_stribeck_nm": 0.2, "robot_stribeck_velocity_rad_s": 0.05,
                  "robot_bristle_stiffness_nm_per_rad": 50.0,
                  "robot_bristle_damping_nms_per_rad": 0.2}, id="lugre"),
])


@pytest.mark.parametrize("sim", SIMULATORS)
@SOFT
def test_steady_sliding_at_constant_torque(sim: PhysicalModel, law: dict[str, float]) -> None:
    """The torque limit makes the controller's command a constant ``−τmax`` (``kr·θ ≫ τmax``);
    the robot then slides at the speed where ``τmax = cir·|ω| + τf(ω)``: ``(τmax − Fc)/cir``
    for the smooth and the LuGre law alike (``|ω| ≫ w, vs``)."""
    fc, limit, cir = 0.1, 0.5, 0.8
    params = RigParams(trajectory=FAR, cir_nms_per_rad=cir, robot_coulomb_nm=fc,
                       robot_torque_limit_nm=limit, **law)
    out = sim(params, Constant(c_nms_per_rad=0.0), duration_s=0.4,
              initial=(1.0, 0.0, *AT_REST_FAR))
    steady = out.t_s > 0.25  # some 15 time constants J/cir
    assert np.all(out.tau_r_nm[steady] == -limit)
    speed = -(limit - fc) / cir
    assert np.max(np.abs(out.omega_r_rad_s[steady] - speed)) < 1e-6


@pytest.mark.parametrize("sim", SIMULATORS)
def test_dahl_pre_sliding_oscillation(sim: PhysicalModel) -> None:
    """Released far below breakaway (``kr·|θ0| ≪ Fc``) with relaxed bristles, the robot does not
    slide: it oscillates on the bristles, a spring ``σ0`` beside the controller's ``kr``, at
    ``√((kr + σ0)/J)`` about ``θeq = σ0·θ0/(kr + σ0)`` (where ``kr·θ + σ0·(θ − θ0) = 0``)."""
    kr, s0, theta0 = 8.0, 40.0, 1e-4
    params = RigParams(trajectory=FAR, cir_nms_per_rad=0.0, robot_coulomb_nm=0.5,
                       robot_bristle_stiffness_nm_per_rad=s0)
    out = sim(params, Constant(c_nms_per_rad=0.0), duration_s=1.0,
              initial=(theta0, 0.0, *AT_REST_FAR))
    eq = s0 * theta0 / (kr + s0)
    x = out.theta_r_rad - eq
    crossings = out.t_s[1:][np.diff(np.sign(x)) != 0]
    period = 2.0 * float(np.mean(np.diff(crossings)))
    assert period == pytest.approx(2.0 * math.pi / math.sqrt((kr + s0) / params.Jr_kgm2),
                                   rel=0.01)
    assert 0.5 * (out.theta_r_rad.max() + out.theta_r_rad.min()) == pytest.approx(eq, rel=0.01)
    # it never slides: the bristles stay far from their saturation Fc/σ0
    assert np.max(np.abs(out.theta_r_rad - theta0)) < 0.01 * 0.5 / s0


if __name__ == "__main__":  # rewrites default_runs.json from the code as it is (on purpose only)
    document = {name: {"samples": len(s.t_s), "stride": STRIDE, "columns": _sampled(s)}
                for name, s in default_runs().items()}
    REFERENCE.write_text(json.dumps(document, indent=0) + "\n", encoding="utf-8")
