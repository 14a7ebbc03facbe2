"""Model 2 as a scipy ODE: free motion, contact law, θ0 latch, per-cycle variation, replay."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.model2 import CycleSchedule, sample_times
from rigtwin.twin.params import RigParams, Trajectory
from rigtwin.twin.physical import PhysicalModel, simulate_physical
from rigtwin.twin.signals import PrescribedMotion
from rigtwin.twin.variation import StrikeVariation

PARAMS = RigParams()
FAR = Trajectory(l0_rad=20.0, amplitude_rad=0.0, frequency_hz=1.0)  # no drive, never touches


def robot_energy(params: RigParams, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """``½·Jr·θ̇r² + ½·kr·θr²`` [J] (the robot's joint spring and inertia)."""
    return 0.5 * params.Jr_kgm2 * omega**2 + 0.5 * params.kr_nm_per_rad * theta**2


def test_free_robot_matches_the_closed_form() -> None:
    """Constant damping, no contact: ``Jr·θ̈ + (c + cir)·θ̇ + kr·θ = 0`` from ``θ(0) = 0.4``."""
    params = RigParams(trajectory=FAR)
    c = 0.2
    out = simulate_physical(params, Constant(c_nms_per_rad=c), duration_s=2.0,
                            initial=(0.4, 0.0, 20.0, 0.0))
    a, b, k = params.Jr_kgm2, c + params.cir_nms_per_rad, params.kr_nm_per_rad
    s1, s2 = np.roots([a, b, k]).real  # overdamped: two real roots
    c2 = -0.4 * s1 / (s2 - s1)
    c1 = 0.4 - c2
    exact = c1 * np.exp(s1 * out.t_s) + c2 * np.exp(s2 * out.t_s)
    assert np.max(np.abs(out.theta_r_rad - exact)) < 1e-8
    assert np.all(out.force_n == 0.0)
    assert out.tau_r_nm == pytest.approx(-k * out.theta_r_rad - c * out.omega_r_rad_s)


def test_contact_law_and_latch() -> None:
    prof = Hyperbolic(eta=1.0)
    out = simulate_physical(PARAMS, prof, duration_s=1.8)
    delta = PARAMS.pinion_radius_m * (out.theta_r_rad - out.theta_e_rad)
    assert np.all(out.force_n >= 0.0)
    assert np.all(out.force_n[delta <= 0] == 0.0)
    onsets = np.flatnonzero((out.force_n[1:] > 0) & (out.force_n[:-1] == 0)) + 1
    assert len(onsets) == 2  # one strike per cycle (cycles start at 0.25 s, 1.25 s)
    # at inception θ0 = θr, so the hyperbolic damping restarts from c0
    for i in onsets:
        assert out.damping_nms_per_rad[i] == pytest.approx(0.2, abs=0.02)
    assert 15.0 < out.force_n.max() < 50.0  # inside the load cell's range (docs/rig.md defaults)
    assert out.info["phase_switches"] >= 4


def test_free_environment_follows_eq6() -> None:
    """With ĉie = cie the free environment obeys paper eq. 6 (docs/rig.md, Model 2)."""
    traj = Trajectory(l0_rad=10.0)
    params = RigParams(trajectory=traj)
    out = simulate_physical(params, Hyperbolic(eta=0.5), duration_s=2.0)
    t = out.t_s
    acc = np.gradient(out.omega_e_rad_s, t)
    lhs = params.Je_kgm2 * acc
    tau_s = (params.ke_nm_per_rad * np.array([traj.theta(x) for x in t])
             + (params.ce_nms_per_rad + params.cie_nms_per_rad)
             * np.array([traj.omega(x) for x in t]))
    rhs = (-params.ke_nm_per_rad * out.theta_e_rad
           - (params.ce_nms_per_rad + params.cie_nms_per_rad) * out.omega_e_rad_s + tau_s)
    assert np.max(np.abs(lhs - rhs)[2:-2]) < 1e-3 * np.max(np.abs(rhs))
    assert np.all(out.theta_r_rad == 0.0)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    theta=st.floats(-2.0, 2.0),
    omega=st.floats(-20.0, 20.0),
    eta=st.floats(0.0, 3.0),
    c0=st.floats(0.0, 1.0),
    extra=st.floats(0.0, 6.0),
)
def test_damping_never_adds_energy_in_the_ode(
    theta: float, omega: float, eta: float, c0: float, extra: float
) -> None:
    """No drive, no contact: ``dE/dt = −(c(θ) + cir)·θ̇² ≤ 0`` for every profile."""
    params = RigParams(trajectory=FAR, cir_nms_per_rad=0.0)  # the profile alone must dissipate
    prof = Hyperbolic(c0_nms_per_rad=c0, cmax_nms_per_rad=c0 + extra, eta=eta)
    out = PhysicalModel(rtol=1e-10, atol=1e-12)(
        params, prof, duration_s=0.5, initial=(theta, omega, 20.0, 0.0))
    energy = robot_energy(params, out.theta_r_rad, out.omega_r_rad_s)
    # non-increasing within the integration tolerance (zero damping conserves it exactly)
    assert np.all(np.diff(energy) <= 1e-7 * energy[0] + 1e-15)  # 1e-15 J: the atol floor


def test_variation_changes_each_cycle_reproducibly() -> None:
    var = StrikeVariation(contact_stiffness_rel_std=0.2, friction_rel_std=0.2,
                          contact_offset_std_rad=0.05, seed=3)
    prof = Constant(c_nms_per_rad=1.0)
    a = simulate_physical(PARAMS, prof, duration_s=3.8, variation=var)
    b = simulate_physical(PARAMS, prof, duration_s=3.8, variation=var)
    assert np.array_equal(a.force_n, b.force_n)
    peaks = [a.force_n[(a.t_s >= s) & (a.t_s < s + 1.0)].max() for s in (0.25, 1.25, 2.25)]
    assert len({round(p, 3) for p in peaks}) == 3
    schedule = CycleSchedule.build(PARAMS, var, 3.8)
    assert schedule.starts_s == (0.0, 0.25, 1.25, 2.25, 3.25)
    assert schedule.values[1].kc_n_per_m != PARAMS.contact_stiffness_n_per_m


def test_replay_of_its_own_plate_motion_reproduces_the_robot() -> None:
    prof = Hyperbolic(eta=1.0)
    full = simulate_physical(PARAMS, prof, duration_s=1.4, sample_rate_hz=2000.0)
    motion = PrescribedMotion(t_s=full.t_s, theta_e_rad=full.theta_e_rad,
                              omega_e_rad_s=full.omega_e_rad_s)
    replay = simulate_physical(PARAMS, prof, duration_s=1.4, sample_rate_hz=2000.0,
                               prescribed=motion)
    assert replay.info["replay"] is True
    assert np.max(np.abs(replay.theta_r_rad - full.theta_r_rad)) < 1e-4
    assert replay.force_n.max() == pytest.approx(full.force_n.max(), rel=0.01)


def test_bad_arguments_raise() -> None:
    with pytest.raises(ParameterError, match="duration_s"):
        simulate_physical(PARAMS, Constant(c_nms_per_rad=1.0), duration_s=0.0)
    with pytest.raises(ParameterError, match="sample_rate_hz"):
        sample_times(1.0, -5.0)
    assert len(sample_times(1.0, 1000.0)) == 1001
    assert math.isclose(sample_times(0.0105, 1000.0)[-1], 0.010)
