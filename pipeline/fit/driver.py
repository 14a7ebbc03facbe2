"""The replay driver: one twin run over a span of a hardware log, driven by its plate motion.

The twin's environment is *prescribed* (``rigtwin.twin.signals.PrescribedMotion``): the plate
follows the log's θe, θ̇e while the twin predicts the robot's θr, θ̇r and the contact force ``F``.
Each strike's unseen contact offset ε (``rigtwin.pipeline.analysis.align.contact_offset``) moves
the prescribed plate to ``θe − ε`` on that strike's cycle (the cycles meet half-way between onsets,
where the plate is farthest from the robot). :func:`replay_run` is the evaluation both
``rigtwin replay`` uses; :func:`replay_window` is one collision window's run from the recorded
state at its first sample, the unit ``rigtwin identify`` evaluates and shares among its workers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from rigtwin import twin
from rigtwin.pipeline.analysis.align import CollisionWindow, contact_offset, fill_gaps
from rigtwin.twin.damping import DampingProfile
from rigtwin.twin.params import RigParams
from rigtwin.twin.pybullet_twin import DEFAULT_DT_S
from rigtwin.twin.signals import PrescribedMotion, Signals

__all__ = ["prescribed_motion", "replay_run", "replay_window", "twin_step"]

FloatArray = npt.NDArray[np.float64]


def twin_step(sample_rate_hz: float) -> float:
    """The twin's time step for a log sampled at ``sample_rate_hz``: the largest step not above
    the twin's default that divides the sample period."""
    k = max(1, math.ceil(1.0 / (sample_rate_hz * DEFAULT_DT_S) - 1e-9))
    return 1.0 / (k * sample_rate_hz)


def _strike_index(t: FloatArray, windows: Sequence[CollisionWindow]) -> npt.NDArray[np.intp]:
    """For each time in ``t``, the position of the strike whose cycle it is in (cycles meet
    half-way between onsets)."""
    onsets = np.array([w.t_on_s for w in windows])
    middles = 0.5 * (onsets[1:] + onsets[:-1])
    return np.searchsorted(middles, t, side="right")


def prescribed_motion(
    signals: Signals, windows: Sequence[CollisionWindow], offsets: Sequence[float],
    *, start: int = 0, stop: int | None = None,
) -> PrescribedMotion:
    """The recorded plate motion over samples ``start:stop``, each strike's cycle moved by its
    ``−ε``; time from the span's start."""
    t = signals.t_s[start:stop]
    theta = np.asarray(signals.theta_e_rad[start:stop], dtype=float)
    omega = np.asarray(signals.omega_e_rad_s[start:stop], dtype=float)
    theta = fill_gaps(theta)
    omega = fill_gaps(omega)
    if windows:
        eps = np.asarray(offsets, dtype=float)[_strike_index(t, windows)]
        theta = theta - eps
    return PrescribedMotion(t_s=t - t[0], theta_e_rad=theta, omega_e_rad_s=omega)


def replay_run(
    signals: Signals,
    windows: Sequence[CollisionWindow],
    params: RigParams,
    profile: DampingProfile,
    *,
    delay_s: float,
    offset_n: float,
    shift_rad: float = 0.0,
    start: int = 0,
    stop: int | None = None,
    model: str = "twin",
    sample_rate_hz: float = 1000.0,
    simulator: Any = None,
    **frames: Any,
) -> tuple[Signals, list[float]]:
    """One twin run over the log's samples ``start:stop`` driven by the aligned plate motion.

    Returns the run (time from the span's start) and each window's ε (plus ``shift_rad``,
    used for the identification's sensitivity to ε). The robot starts from the log's state at
    ``start``. ``frames`` go to the twin (``on_frame``, ``frame_rate_hz``, ``frame_size``).
    ``simulator`` runs it instead of a new ``twin.get_simulator(model)`` (identification passes
    a ``PyBulletTwin(reuse=True)``).
    """
    offsets = [contact_offset(w, delay_s, offset_n=offset_n, params=params) + shift_rad
               for w in windows]
    motion = prescribed_motion(signals, windows, offsets, start=start, stop=stop)
    robot = (float(np.nan_to_num(signals.theta_r_rad[start])),
             float(np.nan_to_num(signals.omega_r_rad_s[start])))
    run = _run(params, profile, motion, robot, model=model, sample_rate_hz=sample_rate_hz,
               simulator=simulator, **frames)
    return run, offsets


def replay_window(
    window: CollisionWindow,
    robot_start: tuple[float, float],
    params: RigParams,
    profile: DampingProfile,
    *,
    delay_s: float,
    offset_n: float,
    shift_rad: float = 0.0,
    model: str = "twin",
    sample_rate_hz: float = 1000.0,
    simulator: Any = None,
) -> Signals:
    """One twin run over one collision window, from the recorded robot state ``robot_start``
    (θr [rad], θ̇r [rad/s] at the window's first sample), the plate driven by the window's own
    recording moved by its ``−ε`` (plus ``shift_rad``); the window's samples are all it reads.

    It is :func:`replay_run` of the log's samples of the window (``start = window.index``),
    which needs the whole log."""
    eps = contact_offset(window, delay_s, offset_n=offset_n, params=params) + shift_rad
    return _run(params, profile, window.prescribed(eps), robot_start, model=model,
                sample_rate_hz=sample_rate_hz, simulator=simulator)


def _run(params: RigParams, profile: DampingProfile, motion: PrescribedMotion,
         robot: tuple[float, float], *, model: str, sample_rate_hz: float, simulator: Any,
         **frames: Any) -> Signals:
    # the Simulator protocol has no ``initial``; the twin and the physical ODE both take it
    sim: Any = twin.get_simulator(model) if simulator is None else simulator
    kwargs: dict[str, Any] = dict(frames)
    if model == "twin":
        kwargs["dt_s"] = twin_step(sample_rate_hz)
    initial = (*robot, float(motion.theta_e_rad[0]), float(motion.omega_e_rad_s[0]))
    run: Signals = sim(params, profile, duration_s=float(motion.t_s[-1]) + 0.5 / sample_rate_hz,
                       sample_rate_hz=sample_rate_hz, prescribed=motion, initial=initial,
                       **kwargs)
    return run
