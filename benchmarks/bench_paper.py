"""paper_model_batch_speedup: batched RK4 of Model 1 over many trials ÷ solve_ivp one at a time.

A trial is one condition (profile, η, strike variation seed) run for ``N_STRIKES`` strikes. The
baseline is :func:`rigtwin.twin.paper.simulate_paper` (solve_ivp DOP853, the module's tight default
tolerances, events at every phase switch), timed trial by trial in this same process; the value is
:func:`rigtwin.twin.paper.simulate_paper_batch` (fixed-step RK4 at its default step) over many
trials at once. Matched accuracy is checked, not assumed: the batch's per-strike peak force on the
baseline trials must agree with solve_ivp's exact (dense-output) peaks within 0.5 %; the worst error
is reported and a miss raises.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from rigtwin.twin.damping import Constant, Hyperbolic
from rigtwin.twin.paper import simulate_paper, simulate_paper_batch
from rigtwin.twin.params import RigParams
from rigtwin.twin.variation import StrikeVariation

N_STRIKES = 2
TOLERANCE = 5e-3


def _conditions(n: int) -> tuple[list[Hyperbolic | Constant], list[StrikeVariation]]:
    """``n`` trials cycling over the paper's conditions, each with its own variation seed."""
    cycle: list[Hyperbolic | Constant] = []
    for eta, cp, cm in ((0.5, 1.0, 0.6), (1.0, 1.6, 0.9), (1.5, 2.18, 1.19)):
        cycle += [Hyperbolic(eta=eta), Constant(c_nms_per_rad=cp), Constant(c_nms_per_rad=cm)]
    profiles = [cycle[i % len(cycle)] for i in range(n)]
    return profiles, [StrikeVariation(seed=i) for i in range(n)]


def _exact_peaks(info: dict[str, Any], params: RigParams) -> np.ndarray:
    peaks = np.full(N_STRIKES, -np.inf)
    for t0, _t1, peak in info["contacts"]:
        strike = params.trajectory.cycle(t0) - 1
        if 0 <= strike < N_STRIKES:
            peaks[strike] = max(peaks[strike], peak)
    return peaks


def batch_speedup(quick: bool) -> dict[str, Any]:
    params = RigParams()
    n_ref, n_batch = (3, 3000) if quick else (9, 12000)
    duration = params.trajectory.duration_for(N_STRIKES)
    profiles, variations = _conditions(n_batch)

    start = time.perf_counter()
    ref_peaks = []
    for i in range(n_ref):
        s = simulate_paper(params, profiles[i], duration_s=duration, variation=variations[i])
        ref_peaks.append(_exact_peaks(dict(s.info), params))
    ref_rate = n_ref / (time.perf_counter() - start)

    start = time.perf_counter()
    batch = simulate_paper_batch(params, profiles, n_strikes=N_STRIKES, variations=variations)
    batch_rate = n_batch / (time.perf_counter() - start)

    ref = np.array(ref_peaks)
    worst = float(np.max(np.abs(batch.peak_force_n[:n_ref] - ref) / ref))
    if not worst <= TOLERANCE:
        msg = f"batch peak force off solve_ivp by {100 * worst:.3f} % (> {100 * TOLERANCE} %)"
        raise AssertionError(msg)
    return {
        "value": round(batch_rate, 1),
        "unit": (
            f"trials/s batched ({n_batch} trials x {N_STRIKES} strikes, dt {batch.dt_s} s; "
            f"peak force max err {100 * worst:.4f} % vs solve_ivp)"
        ),
        "baseline": round(ref_rate, 3),
        "ratio": round(batch_rate / ref_rate, 1),
        "goal": ">= 100",
    }


BENCHMARKS = [("paper_model_batch_speedup", batch_speedup)]
