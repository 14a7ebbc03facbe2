"""The batched robot side of Model 2 against the PyBullet twin's and the ODE's window replays."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rigtwin.pipeline.analysis.align import CollisionWindow, collision_windows
from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.model2_batch import RobotWindow, simulate_robot_windows
from rigtwin.twin.params import ParameterError, RigParams
from rigtwin.twin.physical import simulate_physical
from rigtwin.twin.pybullet_twin import PyBulletTwin, simulate_twin
from rigtwin.twin.variation import StrikeVariation
from tests.twin.actuator_terms import LUGRE_TERMS, ROBOT_TERMS, SMOOTH_TERMS


def recorded_windows(params: RigParams, profile: Hyperbolic | Constant,
                     seed: int = 5) -> list[CollisionWindow]:
    """Collision windows of a twin run (the "recording"), strike variation on."""
    run = simulate_twin(params, profile, duration_s=3.8, variation=StrikeVariation(seed=seed))
    return collision_windows("emulated", run)


def batch_window(w: CollisionWindow, params: RigParams, profile: Hyperbolic | Constant,
                 offset: float = 0.0) -> RobotWindow:
    return RobotWindow(params=params, profile=profile,
                       theta_e_rad=w.theta_e_rad - offset, omega_e_rad_s=w.omega_e_rad_s,
                       theta_r0_rad=float(w.theta_r_rad[0]),
                       omega_r0_rad_s=float(w.omega_r_rad_s[0]))


def peak(x: np.ndarray) -> float:
    return float(np.max(np.abs(x)))


LAWS = [pytest.param(SMOOTH_TERMS, id="smooth"), pytest.param(LUGRE_TERMS, id="lugre"),
        pytest.param({**SMOOTH_TERMS, **{k: v for k, v in ROBOT_TERMS.items()
                                          if k.startswith(("controller", "velocity"))}},
                     id="smooth-and-loop")]


@pytest.mark.parametrize("terms", [{}, ROBOT_TERMS, *LAWS],
                         ids=["viscous", "every-robot-term", "smooth", "lugre", "smooth-and-loop"])
def test_batch_is_the_twins_replay_of_each_window(terms: dict[str, float]) -> None:
    """Windows with different parameters, profiles and lengths, at once: each equals the twin's
    replay of that window (``prescribed=``, ``initial=``) to Bullet's round-off."""
    base = RigParams(**terms)
    cases = [
        (base, Hyperbolic(eta=1.0)),
        (replace(base, kr_nm_per_rad=9.5, cir_nms_per_rad=0.6), Constant(c_nms_per_rad=2.18)),
        (replace(base, contact_stiffness_n_per_m=2600.0, contact_damping_ns_per_m=14.0),
         Hyperbolic(eta=0.5)),
    ]
    items: list[tuple[RigParams, Hyperbolic | Constant, CollisionWindow]] = []
    for p, prof in cases:
        for w in recorded_windows(base, prof):
            items.append((p, prof, w))
    items[-1] = (items[-1][0], items[-1][1], CollisionWindow(
        **{**vars(items[-1][2]), **{k: getattr(items[-1][2], k)[:300] for k in (
            "t_s", "theta_r_rad", "omega_r_rad_s", "theta_e_rad", "omega_e_rad_s",
            "force_n")}}))  # a shorter window
    batch = simulate_robot_windows([batch_window(w, p, prof) for p, prof, w in items])
    assert batch.lengths[-1] == 300
    assert np.all(np.isnan(batch.theta_r_rad[-1, 300:]))
    twin = PyBulletTwin(reuse=True)
    for i, (p, prof, w) in enumerate(items):
        run = twin(p, prof, duration_s=w.duration_s, prescribed=w.prescribed(),
                   initial=w.initial())
        theta, omega, force = batch.window(i)
        assert len(theta) == len(run.t_s)
        assert peak(theta - run.theta_r_rad) < 1e-12
        assert peak(omega - run.omega_r_rad_s) < 1e-9
        assert peak(force - run.force_n) < 1e-9 * peak(run.force_n)
        assert np.allclose(batch.tau_r_nm[i, :len(theta)], run.tau_r_nm, atol=1e-12)


@pytest.mark.parametrize("terms", [{}, ROBOT_TERMS, *LAWS[:2]],
                         ids=["viscous", "every-robot-term", "smooth", "lugre"])
def test_batch_matches_the_ode_replay_of_each_window(terms: dict[str, float]) -> None:
    """Against the ODE (the exact model): peak force, displacement and velocity within 3 %,
    θr within 1e-3 rad."""
    params = RigParams(**terms)
    prof = Hyperbolic(eta=1.0)
    windows = recorded_windows(params, prof, seed=11)
    batch = simulate_robot_windows([batch_window(w, params, prof) for w in windows])
    for i, w in enumerate(windows):
        ode = simulate_physical(params, prof, duration_s=w.duration_s, prescribed=w.prescribed(),
                                initial=w.initial())
        theta, omega, force = batch.window(i)
        assert peak(theta - ode.theta_r_rad) < 1e-3
        assert force.max() == pytest.approx(ode.force_n.max(), rel=0.03)
        on = int(np.argmax(ode.force_n > 1.0))
        assert peak(theta[on:] - theta[on]) == pytest.approx(
            peak(ode.theta_r_rad[on:] - ode.theta_r_rad[on]), rel=0.03)
        assert peak(omega[on:]) == pytest.approx(peak(ode.omega_r_rad_s[on:]), rel=0.03)


def test_windows_with_different_loops_and_friction_in_one_batch() -> None:
    """The loops' rings advance per window: a continuous controller, loops of 1 and 2 ms with
    their own delays and averages, friction on some windows only."""
    prof = Hyperbolic(eta=1.0)
    windows = recorded_windows(RigParams(), prof, seed=2)
    variants = [
        RigParams(),
        RigParams(controller_period_s=1e-3, robot_coulomb_nm=0.2),
        RigParams(controller_period_s=2e-3, controller_delay_periods=2,
                  velocity_average_samples=2, robot_torque_limit_nm=0.3),
        RigParams(**ROBOT_TERMS),
    ]
    items = [(p, w) for p in variants for w in windows[:2]]
    batch = simulate_robot_windows([batch_window(w, p, prof) for p, w in items])
    twin = PyBulletTwin(reuse=True)
    for i, (p, w) in enumerate(items):
        run = twin(p, prof, duration_s=w.duration_s, prescribed=w.prescribed(),
                   initial=w.initial())
        theta, _, force = batch.window(i)
        assert peak(theta - run.theta_r_rad) < 1e-12
        assert peak(force - run.force_n) < 1e-9 * peak(run.force_n)
        assert np.allclose(batch.tau_r_nm[i, :len(theta)], run.tau_r_nm, atol=1e-12)


def test_a_grid_of_delays_and_averages_on_one_period_is_each_loop_alone() -> None:
    """Every window on the same 1 ms loop but with its own delay and averaging (a loop grid in
    one batch, shared rings as wide as the largest): each window equals its loop batched
    alone (to the round-off of summing the average in another order), and the twin's replay."""
    prof = Hyperbolic(eta=1.0)
    (w, *_) = recorded_windows(RigParams(), prof, seed=3)
    variants = [RigParams(controller_period_s=1e-3, controller_delay_periods=d,
                          velocity_average_samples=n, robot_coulomb_nm=0.05)
                for d, n in ((0, 1), (2, 4), (3, 1), (1, 8), (3, 7))]
    batch = simulate_robot_windows([batch_window(w, p, prof) for p in variants])
    twin = PyBulletTwin(reuse=True)
    for i, p in enumerate(variants):
        alone = simulate_robot_windows([batch_window(w, p, prof)])
        assert peak(batch.theta_r_rad[i] - alone.theta_r_rad[0]) < 1e-13
        assert peak(batch.force_n[i] - alone.force_n[0]) < 1e-10
        run = twin(p, prof, duration_s=w.duration_s, prescribed=w.prescribed(),
                   initial=w.initial())
        assert peak(batch.window(i)[0] - run.theta_r_rad) < 1e-11
    assert peak(batch.theta_r_rad[1] - batch.theta_r_rad[0]) > 1e-5  # the loops differ


def test_substeps_interpolate_the_plate_like_the_twin() -> None:
    """A 500 Hz recording: two 1 ms steps per sample, the plate linear between samples."""
    params = RigParams(**ROBOT_TERMS)
    prof = Hyperbolic(eta=1.0)
    run = simulate_physical(params, prof, duration_s=1.3, sample_rate_hz=500.0)
    w = collision_windows("emulated", run)[0]
    batch = simulate_robot_windows([batch_window(w, params, prof)], sample_rate_hz=500.0)
    assert batch.dt_s == pytest.approx(1e-3)
    tw = simulate_twin(params, prof, duration_s=w.duration_s, sample_rate_hz=500.0,
                       prescribed=w.prescribed(), initial=w.initial(), dt_s=1e-3)
    theta, _, force = batch.window(0)
    assert peak(theta - tw.theta_r_rad) < 1e-12
    assert peak(force - tw.force_n) < 1e-9 * peak(tw.force_n)


def test_a_latch_given_for_a_window_that_starts_in_contact_is_kept() -> None:
    """A window cut inside a collision: with the collision's θ0 the damping continues from it;
    without, θ0 is latched at the window's first step, as a twin run started there does."""
    params = RigParams()
    prof = Hyperbolic(eta=1.5)
    run = simulate_physical(params, prof, duration_s=1.3)
    on = int(np.argmax(run.force_n > 0))
    mid = on + 20
    plate = {"theta_e_rad": run.theta_e_rad[mid:mid + 200],
             "omega_e_rad_s": run.omega_e_rad_s[mid:mid + 200]}
    start = {"theta_r0_rad": float(run.theta_r_rad[mid]),
             "omega_r0_rad_s": float(run.omega_r_rad_s[mid])}
    theta0 = float(run.theta_r_rad[on - 1])
    kept, fresh = simulate_robot_windows([
        RobotWindow(params=params, profile=prof, theta0_rad=theta0, **plate, **start),
        RobotWindow(params=params, profile=prof, **plate, **start)]).theta_r_rad
    assert peak(kept[:150] - run.theta_r_rad[mid:mid + 150]) < 1e-3
    assert peak(fresh - kept) > 10 * peak(kept[:150] - run.theta_r_rad[mid:mid + 150])


def test_bad_batches_raise() -> None:
    good = RobotWindow(params=RigParams(), profile=Constant(c_nms_per_rad=1.0),
                       theta_e_rad=np.ones(5), omega_e_rad_s=np.zeros(5), theta_r0_rad=0.0,
                       omega_r0_rad_s=0.0)
    with pytest.raises(ParameterError, match="no windows"):
        simulate_robot_windows([])
    with pytest.raises(ParameterError, match="same number"):
        replace(good, omega_e_rad_s=np.zeros(4))
    with pytest.raises(ParameterError, match="finite"):
        replace(good, theta_e_rad=np.array([1.0, np.nan, 1.0, 1.0, 1.0]))
    with pytest.raises(ParameterError, match="whole number of steps"):
        simulate_robot_windows([good], dt_s=3e-4)
    with pytest.raises(ParameterError, match=r"controller_period_s = 0\.0015 is not a whole number "
                                             r"of batch steps"):
        simulate_robot_windows([replace(good, params=RigParams(controller_period_s=1.5e-3))])
