"""Benchmarks of the PyBullet twin: step cost against raw ``stepSimulation``.

- ``twin_step_vs_raw``: the twin's wall time per simulated step (its whole step loop: one state
  read, the load-cell and controller models, one torque command, the step) ÷ the wall time of a
  bare ``stepSimulation`` on the same URDF, moving, in the same process. Goal ≤ 2.0.
- ``twin_realtime_factor``: simulated seconds per wall second at ``DEFAULT_DT_S`` (baseline: 1 s
  of simulated time per wall second, i.e. real time). Goal ≥ 20.
- ``model2_batch_speedup``: collision windows replayed per wall second by the batched robot side
  (``rigtwin.twin.model2_batch``, all windows in one call) ÷ the same by one PyBullet twin replay
  per window (``PyBulletTwin(reuse=True)``, as identification runs them), same windows, same
  parameters (each window its own ``kr``), the robot's actuator terms on (gearhead friction, the
  EPOS loop). Goal ≥ 20.

The machines are shared and noisy: the step ratio is the median of many back-to-back pairs, the
realtime factor the best of a few whole calls.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import replace
from typing import Any

import numpy as np
import pybullet

from rigtwin.pipeline.analysis.align import CollisionWindow, collision_windows
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.model2_batch import RobotWindow, simulate_robot_windows
from rigtwin.twin.params import RigParams
from rigtwin.twin.pybullet_twin import (
    DEFAULT_DT_S,
    PyBulletTwin,
    connect_rig,
    set_state,
    simulate_twin,
)
from rigtwin.twin.variation import StrikeVariation

_PARAMS = RigParams()
_PROFILE = Hyperbolic(c0_nms_per_rad=0.2, cmax_nms_per_rad=5.0, eta=1.0)


def _raw_step_s(n_steps: int) -> float:
    rig = connect_rig(_PARAMS, dt_s=DEFAULT_DT_S)
    try:
        traj = _PARAMS.trajectory
        set_state(rig, _PARAMS.pinion_radius_m, 0.0, 0.0, traj.theta(0.0), traj.omega(0.0))
        step, client = pybullet.stepSimulation, rig.client
        started = time.perf_counter()
        for _ in range(n_steps):
            step(physicsClientId=client)
        return (time.perf_counter() - started) / n_steps
    finally:
        rig.disconnect()


def _twin_run(duration_s: float) -> tuple[float, float]:
    """(wall time per step of the step loop, wall time of the whole call) [s]."""
    twin = PyBulletTwin(dt_s=DEFAULT_DT_S)
    started = time.perf_counter()
    signals = twin(_PARAMS, _PROFILE, duration_s=duration_s)
    whole = time.perf_counter() - started
    assert twin.last_loop_wall_s is not None
    return twin.last_loop_wall_s / int(signals.info["steps"]), whole


def _repeats(quick: bool) -> tuple[float, int]:
    return (1.0, 15) if quick else (5.0, 25)


def bench_step_vs_raw(quick: bool) -> dict[str, Any]:
    """Median over back-to-back (raw, twin) pairs of the per-pair ratio: a burst of load on the
    shared machine spoils one pair, not the verdict."""
    duration_s, repeats = _repeats(quick)
    raws, twins, ratios = [], [], []
    for _ in range(repeats):
        raw = _raw_step_s(round(duration_s / DEFAULT_DT_S))
        twin = _twin_run(duration_s)[0]
        raws.append(raw)
        twins.append(twin)
        ratios.append(twin / raw)
    return {"value": statistics.median(twins) * 1e6, "unit": "us/step",
            "baseline": statistics.median(raws) * 1e6, "ratio": statistics.median(ratios),
            "goal": "<= 2.0"}


def bench_realtime_factor(quick: bool) -> dict[str, Any]:
    """Best of five whole calls (client, URDF, loop, outputs) of a few simulated seconds."""
    duration_s = 2.0 if quick else 10.0
    wall = min(_twin_run(duration_s)[1] for _ in range(5))
    factor = duration_s / wall
    return {"value": factor, "unit": "sim s / wall s", "baseline": 1.0, "ratio": factor / 1.0,
            "goal": ">= 20"}


_ACTUATED = replace(_PARAMS, robot_coulomb_nm=0.3, robot_stribeck_nm=0.45,
                    robot_stribeck_velocity_rad_s=0.05, controller_period_s=1e-3,
                    controller_delay_periods=1, velocity_average_samples=3,
                    robot_torque_limit_nm=4.0)


def _windows(n: int) -> list[tuple[RigParams, CollisionWindow]]:
    """``n`` (parameters, window) pairs: the windows of a ten-strike twin run, repeated, each
    with its own ``kr`` (±10 %)."""
    run = simulate_twin(_ACTUATED, _PROFILE, duration_s=_ACTUATED.trajectory.duration_for(10),
                        variation=StrikeVariation(seed=1))
    windows = collision_windows("bench", run)
    rng = np.random.default_rng(0)
    return [(replace(_ACTUATED, kr_nm_per_rad=8.0 * (1.0 + 0.1 * float(rng.standard_normal()))),
             windows[k % len(windows)]) for k in range(n)]


def bench_batch_speedup(quick: bool) -> dict[str, Any]:
    """Best of three batched calls against the best of three rounds of one-at-a-time replays
    (of the first ``n_twin`` windows), back to back."""
    n_batch, n_twin = (100, 10) if quick else (400, 30)
    pairs = _windows(n_batch)
    batch = [RobotWindow(params=p, profile=_PROFILE, theta_e_rad=w.theta_e_rad,
                         omega_e_rad_s=w.omega_e_rad_s, theta_r0_rad=float(w.theta_r_rad[0]),
                         omega_r0_rad_s=float(w.omega_r_rad_s[0])) for p, w in pairs]
    twin = PyBulletTwin(reuse=True)
    batch_s, twin_s = [], []
    for _ in range(3):
        started = time.perf_counter()
        simulate_robot_windows(batch)
        batch_s.append((time.perf_counter() - started) / n_batch)
        started = time.perf_counter()
        for p, w in pairs[:n_twin]:
            twin(p, _PROFILE, duration_s=w.duration_s, prescribed=w.prescribed(),
                 initial=w.initial())
        twin_s.append((time.perf_counter() - started) / n_twin)
    batched, one_at_a_time = 1.0 / min(batch_s), 1.0 / min(twin_s)
    return {"value": batched, "unit": "windows/s", "baseline": one_at_a_time,
            "ratio": batched / one_at_a_time, "goal": ">= 20"}


BENCHMARKS = [
    ("twin_step_vs_raw", bench_step_vs_raw),
    ("twin_realtime_factor", bench_realtime_factor),
    ("model2_batch_speedup", bench_batch_speedup),
]
