"""The identification's fast inner loop: every collision window's robot side in one numpy batch.

A PyBullet evaluation replays each collision window on its own
(:func:`rigtwin.pipeline.fit.driver.replay_window`). Here each window is one row of
:func:`rigtwin.twin.model2_batch.simulate_robot_windows`, the twin's step scheme written out in
numpy, and every window of a task — every shard (:mod:`rigtwin.pipeline.fit.shards`) of every log,
for every parameter vector an evaluation or a Jacobian asks for — is integrated at once:

- the plate follows the recorded θe, θ̇e of the window (gaps filled), moved by the strike's
  contact offset ``−ε`` (:func:`rigtwin.pipeline.analysis.align.contact_offset`, with the
  load-cell delay and the parameters of the evaluation), as the replay driver moves it;
- the robot starts from the recorded θr, θ̇r at the window's first sample, as a replay started
  there does (the hyperbolic profile's θ0 latched at the first step in contact).

Outputs are per window, as the replays': an array ``(3, n)`` of θr [rad], θ̇r [rad/s] and F [N]
on the window's samples. At nominal parameters the batch and a PyBullet replay of the same window
agree to the round-off of Bullet's solver (``tests/pipeline/fit/test_batch.py``). The rows of a
batch do not mix, so a window's numbers do not depend on what else its batch holds.
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from rigtwin.pipeline.analysis.align import CollisionWindow, contact_offset, fill_gaps
from rigtwin.pipeline.fit.driver import twin_step
from rigtwin.pipeline.fit.parameters import rig_overrides
from rigtwin.pipeline.fit.shards import EPS_SHIFT, Item, Shard
from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.errors import ParameterError
from rigtwin.twin.model2_batch import RobotWindow, simulate_robot_windows
from rigtwin.twin.params import RigParams

__all__ = ["BATCH_SHIFT_KEYS", "batch_outputs"]

FloatArray = npt.NDArray[np.float64]

BATCH_SHIFT_KEYS = ("load_cell_delay_s", EPS_SHIFT)
"""Robot-side values that are not rig parameters: the load-cell delay (it moves each strike's ε)
and the pseudo-parameter shifting every ε."""


_STATIC: weakref.WeakKeyDictionary[CollisionWindow, tuple[FloatArray, FloatArray]] = (
    weakref.WeakKeyDictionary())
_EPS: weakref.WeakKeyDictionary[CollisionWindow, dict[tuple[float, ...], float]] = (
    weakref.WeakKeyDictionary())
"""Per window, what does not depend on the evaluation (the plate's filled motion) and its contact
offsets ε by what they depend on (delay, force offset, r, kc, dc): the same windows are batched
for every parameter vector and every loop grid point."""


def _static(w: CollisionWindow) -> tuple[FloatArray, FloatArray]:
    got = _STATIC.get(w)
    if got is None:
        got = (fill_gaps(np.asarray(w.theta_e_rad, dtype=float)),
               fill_gaps(np.asarray(w.omega_e_rad_s, dtype=float)))
        _STATIC[w] = got
    return got


def _eps(shard: Shard, w: CollisionWindow, delay: float, params: RigParams) -> float:
    key = (delay, shard.offset_n, params.pinion_radius_m, params.contact_stiffness_n_per_m,
           params.contact_damping_ns_per_m)
    known = _EPS.setdefault(w, {})
    if key not in known:
        if len(known) > 64:
            known.clear()
        known[key] = contact_offset(w, delay, offset_n=shard.offset_n, params=params)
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


def _windows_of(shard: Shard, values: Mapping[str, float]) -> list[RobotWindow]:
    """The batch windows of one shard at the robot-side ``values``."""
    params = _params(shard.params, rig_overrides(values))
    delay = values.get("load_cell_delay_s", shard.delay_s)
    shift = values.get(EPS_SHIFT, 0.0)
    profile = shard.profile
    if not isinstance(profile, (Hyperbolic, Constant)):
        raise ParameterError(f"{shard.name}: the batched robot side takes a hyperbolic or constant "
                             f"damping profile, not {type(profile).__name__}")
    out = []
    for w, (theta_r0, omega_r0) in zip(shard.windows, shard.starts, strict=True):
        theta_e, omega_e = _static(w)
        out.append(RobotWindow(
            params=params, profile=profile,
            theta_e_rad=theta_e - (_eps(shard, w, delay, params) + shift),
            omega_e_rad_s=omega_e, theta_r0_rad=theta_r0, omega_r0_rad_s=omega_r0))
    return out


def batch_outputs(items: Sequence[Item]) -> list[list[FloatArray]]:
    """Per item ``(shard, robot values)``, each of its windows' ``(3, n)`` array (module
    docstring). Windows that share a sample rate run in one batch."""
    by_rate: dict[float, list[tuple[int, RobotWindow]]] = {}
    for j, (shard, values) in enumerate(items):
        for rw in _windows_of(shard, dict(values)):
            by_rate.setdefault(shard.sample_rate_hz, []).append((j, rw))
    results: list[list[FloatArray]] = [[] for _ in items]
    for fs, rows in by_rate.items():
        run = simulate_robot_windows([rw for _, rw in rows], sample_rate_hz=fs,
                                     dt_s=twin_step(fs))
        for row, (j, _rw) in enumerate(rows):
            results[j].append(np.vstack(run.window(row)))
    return results
