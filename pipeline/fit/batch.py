"""The identification's fast inner loop: every collision window's robot side in one numpy batch.

The PyBullet evaluation (:func:`rigtwin.pipeline.fit.evaluator._simulate_log`) replays each log
from its first window's start to its last one's end. Here each collision window is its own run
of :func:`rigtwin.twin.model2_batch.simulate_robot_windows`, the twin's step scheme written out
in numpy, and every window of every log — for every parameter vector an evaluation or a
Jacobian asks for — is integrated at once:

- the plate follows the recorded θe, θ̇e of the window (gaps filled), moved by the strike's
  contact offset ``−ε`` (:func:`rigtwin.pipeline.analysis.align.contact_offset`, with the
  load-cell delay and the parameters of the evaluation), as the replay driver moves it;
- the robot starts from the recorded θr, θ̇r at the window's first sample, as a replay started
  there does (the hyperbolic profile's θ0 latched at the first step in contact).

Outputs are laid out as the replay's: per log an array ``(3, stop)`` of θr [rad], θ̇r [rad/s]
and F [N] on the log's samples, NaN outside the collision windows (which are all the residuals
read). At nominal parameters the batch and a PyBullet replay of the same window agree to the
round-off of Bullet's solver (``tests/pipeline/fit/test_batch.py``).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.analysis.align import CollisionWindow, contact_offset, fill_gaps
from rigtwin.pipeline.fit.driver import twin_step
from rigtwin.pipeline.fit.parameters import rig_overrides
from rigtwin.pipeline.fit.problem import LogData
from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.model2_batch import RobotWindow, simulate_robot_windows
from rigtwin.twin.params import RigParams

__all__ = ["BATCH_SHIFT_KEYS", "batch_log_outputs"]

FloatArray = npt.NDArray[np.float64]

BATCH_SHIFT_KEYS = ("load_cell_delay_s", "contact_offset_shift_rad")
"""Robot-side values that are not rig parameters: the load-cell delay (it moves each strike's ε)
and the pseudo-parameter shifting every ε."""


_Static = tuple[FloatArray, FloatArray, float, float]
_STATIC: weakref.WeakKeyDictionary[CollisionWindow, _Static] = weakref.WeakKeyDictionary()
_EPS: weakref.WeakKeyDictionary[CollisionWindow, dict[tuple[float, ...], float]] = (
    weakref.WeakKeyDictionary())
"""Per window, what does not depend on the evaluation (the plate's filled motion, the start
state) and its contact offsets ε by what they depend on (delay, force offset, r, kc, dc): the
same windows are batched for every parameter vector and every loop grid point."""


def _finite(x: float) -> float:
    return x if math.isfinite(x) else 0.0


def _static(log: LogData, w: CollisionWindow) -> _Static:
    got = _STATIC.get(w)
    if got is None:
        sig = log.signals
        got = (fill_gaps(np.asarray(w.theta_e_rad, dtype=float)),
               fill_gaps(np.asarray(w.omega_e_rad_s, dtype=float)),
               _finite(float(sig.theta_r_rad[w.index])),
               _finite(float(sig.omega_r_rad_s[w.index])))
        _STATIC[w] = got
    return got


def _eps(log: LogData, w: CollisionWindow, delay: float, params: RigParams) -> float:
    key = (delay, log.force_offset_n, params.pinion_radius_m, params.contact_stiffness_n_per_m,
           params.contact_damping_ns_per_m)
    known = _EPS.setdefault(w, {})
    if key not in known:
        if len(known) > 64:
            known.clear()
        known[key] = contact_offset(w, delay, offset_n=log.force_offset_n, params=params)
    return known[key]


_PARAMS: dict[tuple[RigParams, tuple[tuple[str, float], ...]], RigParams] = {}


def _params(base: RigParams, overrides: Mapping[str, float]) -> RigParams:
    """``base`` with the fitted ``overrides`` (the same few vectors recur across a fit's
    evaluations and across the logs of one campaign)."""
    if not overrides:
        return base
    key = (base, tuple(sorted(overrides.items())))
    got = _PARAMS.get(key)
    if got is None:
        if len(_PARAMS) > 4096:
            _PARAMS.clear()
        got = _PARAMS[key] = base.with_overrides(**overrides)
    return got


def _windows_of(log: LogData, values: Mapping[str, float]) -> list[RobotWindow]:
    """The batch windows of one log at the robot-side ``values``."""
    params = _params(log.params, rig_overrides(values))
    delay = values.get("load_cell_delay_s", log.delay_s)
    shift = values.get("contact_offset_shift_rad", 0.0)
    profile = log.profile
    if not isinstance(profile, (Hyperbolic, Constant)):
        raise ParameterError(f"{log.name}: the batched robot side takes a hyperbolic or constant "
                             f"damping profile, not {type(profile).__name__}")
    out = []
    for w in log.windows:
        theta_e, omega_e, theta_r0, omega_r0 = _static(log, w)
        out.append(RobotWindow(
            params=params, profile=profile,
            theta_e_rad=theta_e - (_eps(log, w, delay, params) + shift),
            omega_e_rad_s=omega_e, theta_r0_rad=theta_r0, omega_r0_rad_s=omega_r0))
    return out


def batch_log_outputs(
    logs: Mapping[int, LogData],
    jobs: Sequence[tuple[int, tuple[tuple[str, float], ...]]],
) -> list[FloatArray]:
    """Each job's ``(3, stop)`` array (module docstring): job ``(log index, robot values)``.

    Windows of logs that share a sample rate run in one batch.
    """
    by_rate: dict[float, list[tuple[int, int, RobotWindow]]] = {}
    for j, (index, values) in enumerate(jobs):
        log = logs[index]
        for k, rw in enumerate(_windows_of(log, dict(values))):
            by_rate.setdefault(log.sample_rate_hz, []).append((j, k, rw))
    results: list[FloatArray] = []
    for index, _values in jobs:
        log = logs[index]
        last = log.windows[-1]
        results.append(np.full((3, last.index + len(last.t_s)), np.nan))
    for fs, items in by_rate.items():
        run = simulate_robot_windows([rw for _, _, rw in items], sample_rate_hz=fs,
                                     dt_s=twin_step(fs))
        for row, (j, k, _rw) in enumerate(items):
            w = logs[jobs[j][0]].windows[k]
            th, om, f = run.window(row)
            results[j][:, w.index:w.index + len(th)] = np.vstack([th, om, f])
    return results
