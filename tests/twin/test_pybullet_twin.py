"""The PyBullet twin against the Model 2 ODE (actuator terms off, and every one on), its
time-step convergence, replay, frames."""

from __future__ import annotations

from typing import Any

import numpy as np
import pybullet
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rigtwin.twin.pybullet_twin as pbt
from rigtwin.pipeline.analysis.metrics import collision_metrics
from rigtwin.pipeline.analysis.segment import split_collisions
from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.params import RigParams, Trajectory
from rigtwin.twin.physical import simulate_physical
from rigtwin.twin.pybullet_twin import DEFAULT_DT_S, PyBulletTwin, simulate_twin
from rigtwin.twin.signals import PrescribedMotion, Signals
from rigtwin.twin.variation import StrikeVariation
from tests.twin.actuator_terms import EVERY_TERM, LUGRE_TERMS, SMOOTH_TERMS

PARAMS = RigParams()
METRICS = ("peak_force_n", "peak_displacement_rad", "peak_velocity_rad_s", "rms_power_w")
TERMS = pytest.mark.parametrize("terms", [{}, EVERY_TERM], ids=["terms-off", "every-term"])


def collisions(s: Signals, profile: Hyperbolic | Constant) -> list[dict[str, float]]:
    """docs/metrics.md's per-collision metrics of the complete collisions in ``s``."""
    rows = []
    for col in split_collisions(s.t_s, s.force_n):
        if col.complete:
            rows.append(collision_metrics(
                s.t_s, s.theta_r_rad, s.omega_r_rad_s, s.force_n, col, profile=profile,
                kr_nm_per_rad=PARAMS.kr_nm_per_rad, cir_nms_per_rad=PARAMS.cir_nms_per_rad,
                dt_s=1e-3))
    return rows


@pytest.mark.parametrize(
    ("traj", "initial"),
    [
        (Trajectory(l0_rad=10.0), None),  # the plate never reaches the robot
        # robot released from 0.5 rad, the plate on its (far) trajectory
        (Trajectory(l0_rad=10.0), (0.5, 0.0, 10.0, Trajectory().omega(0.0))),
    ],
    ids=["plate-far", "robot-released"],
)
@TERMS
def test_free_motion_matches_the_ode(
    traj: Trajectory, initial: tuple[float, float, float, float] | None,
    terms: dict[str, float],
) -> None:
    params = RigParams(trajectory=traj, **terms)
    prof = Hyperbolic(eta=1.0)
    ode = simulate_physical(params, prof, duration_s=2.0, initial=initial)
    tw = simulate_twin(params, prof, duration_s=2.0, initial=initial)
    assert np.all(tw.force_n == 0.0)
    assert np.max(np.abs(tw.theta_r_rad - ode.theta_r_rad)) < 1e-3
    assert np.max(np.abs(tw.theta_e_rad - ode.theta_e_rad)) < 1e-3


@pytest.mark.parametrize(
    "profile",
    [Hyperbolic(eta=1.0), Hyperbolic(eta=0.0), Constant(c_nms_per_rad=2.18)],
    ids=["hyperbolic-1", "hyperbolic-0", "peak-constant"],
)
@TERMS
def test_collisions_match_the_ode(profile: Hyperbolic | Constant,
                                  terms: dict[str, float]) -> None:
    params = RigParams(**terms)
    var = StrikeVariation(seed=7)
    ode = simulate_physical(params, profile, duration_s=2.8, variation=var)
    tw = simulate_twin(params, profile, duration_s=2.8, variation=var)
    if terms:
        assert ode.info["stick_slip_switches"] > 0  # the friction did stick and slip
        assert tw.info["controller"] == ode.info["controller"]
    a, b = collisions(ode, profile), collisions(tw, profile)
    assert len(a) == len(b) == 2
    for row_ode, row_twin in zip(a, b, strict=True):
        for key in METRICS:
            assert row_twin[key] == pytest.approx(row_ode[key], rel=0.03), key


@pytest.mark.parametrize("terms", [SMOOTH_TERMS, LUGRE_TERMS], ids=["smooth", "lugre"])
def test_smooth_and_dynamic_friction_on_both_joints_match_the_ode(
        terms: dict[str, float]) -> None:
    """The smooth (tanh) and the dynamic (LuGre, Dahl) laws on the robot and the plate: the
    twin's per-collision metrics within 0.5 % of the ODE's, the plate's motion within 1e-3 rad."""
    params = RigParams(**terms)
    profile = Hyperbolic(eta=1.0)
    var = StrikeVariation(contact_stiffness_rel_std=0.05, friction_rel_std=0.1,
                          contact_offset_std_rad=0.02, seed=7)
    ode = simulate_physical(params, profile, duration_s=2.8, variation=var)
    tw = simulate_twin(params, profile, duration_s=2.8, variation=var)
    assert tw.info["robot_friction"] == ode.info["robot_friction"]
    assert tw.info["environment_friction"]["law"] == ode.info["environment_friction"]["law"]
    assert np.max(np.abs(tw.theta_e_rad - ode.theta_e_rad)) < 1e-3
    a, b = collisions(ode, profile), collisions(tw, profile)
    assert len(a) == len(b) == 2
    for row_ode, row_twin in zip(a, b, strict=True):
        for key in METRICS:
            assert row_twin[key] == pytest.approx(row_ode[key], rel=0.005), key


def test_halving_the_default_step_moves_peak_force_below_one_percent() -> None:
    prof = Hyperbolic(eta=1.0)
    coarse = PyBulletTwin(dt_s=DEFAULT_DT_S)(PARAMS, prof, duration_s=1.8)
    fine = PyBulletTwin(dt_s=DEFAULT_DT_S / 2)(PARAMS, prof, duration_s=1.8)
    for x, y in zip(collisions(coarse, prof), collisions(fine, prof), strict=True):
        assert abs(x["peak_force_n"] / y["peak_force_n"] - 1.0) < 0.01


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    theta=st.floats(-2.0, 2.0),
    omega=st.floats(-20.0, 20.0),
    eta=st.floats(0.0, 3.0),
    c0=st.floats(0.0, 1.0),
    extra=st.floats(0.0, 6.0),
)
def test_damping_never_adds_energy_in_the_twin(
    theta: float, omega: float, eta: float, c0: float, extra: float
) -> None:
    """No drive, no contact: the twin's robot energy never rises beyond the step's error."""
    params = RigParams(trajectory=Trajectory(l0_rad=20.0, amplitude_rad=0.0),
                       cir_nms_per_rad=0.0)
    prof = Hyperbolic(c0_nms_per_rad=c0, cmax_nms_per_rad=c0 + extra, eta=eta)
    out = simulate_twin(params, prof, duration_s=0.5, initial=(theta, omega, 20.0, 0.0))
    energy = 0.5 * params.Jr_kgm2 * out.omega_r_rad_s**2 + 0.5 * 8.0 * out.theta_r_rad**2
    # the discrete energy of a second-order step wobbles by O((ω·dt)²) about the true decay
    assert np.all(np.diff(energy) <= 2e-3 * max(energy[0], 1e-12))
    assert energy[-1] <= energy[0] * (1 + 1e-3)


def test_replay_follows_the_recorded_plate() -> None:
    prof = Hyperbolic(eta=1.0)
    ode = simulate_physical(PARAMS, prof, duration_s=1.5)
    motion = PrescribedMotion(t_s=ode.t_s, theta_e_rad=ode.theta_e_rad,
                              omega_e_rad_s=ode.omega_e_rad_s)
    tw = simulate_twin(PARAMS, prof, duration_s=1.5, prescribed=motion)
    assert tw.info["replay"] is True
    assert np.max(np.abs(tw.theta_e_rad - ode.theta_e_rad)) < 1e-9
    assert tw.force_n.max() == pytest.approx(ode.force_n.max(), rel=0.03)
    assert np.max(np.abs(tw.theta_r_rad - ode.theta_r_rad)) < 1e-3


@pytest.fixture
def connects(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """Every rig :func:`rigtwin.twin.pybullet_twin.connect_rig` connects during the test."""
    handles: list[Any] = []
    real = pbt.connect_rig

    def spy(*args: Any, **kwargs: Any) -> Any:
        handles.append(real(*args, **kwargs))
        return handles[-1]

    monkeypatch.setattr(pbt, "connect_rig", spy)
    return handles


def test_frames_and_disconnect(connects: list[Any]) -> None:
    handles = connects
    frames: list[tuple[float, np.ndarray]] = []
    simulate_twin(PARAMS, Constant(c_nms_per_rad=1.0), duration_s=0.2,
                  on_frame=lambda t, rgb: frames.append((t, rgb)), frame_rate_hz=10.0,
                  frame_size=(64, 36))
    assert [round(t, 3) for t, _ in frames] == [0.0, 0.1, 0.2]
    assert frames[0][1].shape == (36, 64, 3)

    def boom(t: float, rgb: np.ndarray) -> None:
        raise RuntimeError("callback failed")

    with pytest.raises(RuntimeError, match="callback failed"):
        simulate_twin(PARAMS, Constant(c_nms_per_rad=1.0), duration_s=0.1, on_frame=boom)
    for handle in handles:  # each run disconnected its own client, even on error
        assert pybullet.getConnectionInfo(physicsClientId=handle.client)["isConnected"] == 0


def test_step_must_divide_the_sample_period() -> None:
    with pytest.raises(ParameterError, match="whole number of twin steps"):
        PyBulletTwin(dt_s=3e-4)(PARAMS, Constant(c_nms_per_rad=1.0), duration_s=0.1)
    with pytest.raises(ParameterError, match="dt_s"):
        PyBulletTwin(dt_s=-1.0)(PARAMS, Constant(c_nms_per_rad=1.0), duration_s=0.1)


def test_reused_rig_runs_are_bitwise_identical_to_new_clients(connects: list[Any]) -> None:
    """Runs on a reused rig (``reuse=True``), one after another with different gains, profiles,
    strike variation and a replay, give exactly the signals of runs on new clients."""
    stiff = RigParams(kr_nm_per_rad=9.5, cir_nms_per_rad=0.6, contact_stiffness_n_per_m=2600.0)
    free = simulate_physical(PARAMS, Constant(c_nms_per_rad=1.0), duration_s=0.6)
    motion = PrescribedMotion(t_s=free.t_s, theta_e_rad=free.theta_e_rad,
                              omega_e_rad_s=free.omega_e_rad_s)
    runs: list[tuple[RigParams, Hyperbolic | Constant, dict[str, Any]]] = [
        (PARAMS, Hyperbolic(eta=1.0), {"duration_s": 1.2, "variation": StrikeVariation(
            contact_stiffness_rel_std=0.05, friction_rel_std=0.1, contact_offset_std_rad=0.02,
            seed=3)}),
        (stiff, Constant(c_nms_per_rad=1.0), {"duration_s": 0.6, "prescribed": motion,
                                               "initial": (0.01, -0.2, 4.0, 1.0)}),
        (stiff, Hyperbolic(eta=1.5), {"duration_s": 1.2}),
    ]
    fresh = [PyBulletTwin()(p, prof, **kw) for p, prof, kw in runs]
    assert len(connects) == len(runs)
    pbt.release_rigs()
    reused_twin = PyBulletTwin(reuse=True)
    try:
        for _ in range(2):  # the second round starts each run from a used rig
            for (p, prof, kw), want in zip(runs, fresh, strict=True):
                got = reused_twin(p, prof, **kw)
                for name, column in want.columns().items():
                    assert np.array_equal(getattr(got, name), column), name
                assert got.info == want.info
        assert len(connects) == len(runs) + 1  # one URDF, one step: one client, six runs
        shared = connects[-1].client
        assert pybullet.getConnectionInfo(physicsClientId=shared)["isConnected"]
    finally:
        pbt.release_rigs()
    assert pybullet.getConnectionInfo(physicsClientId=shared)["isConnected"] == 0
