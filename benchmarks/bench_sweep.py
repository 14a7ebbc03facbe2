"""Sweep throughput: batching over candidates, and scaling from one worker to two.

- ``sweep_strikes_per_second``: simulated strikes per second of ``run_sweep`` with the default
  model (the paper's Model 1, batched integrator) and its default chunking, in this process
  (one worker, so the number is the batching alone). Baseline, same run: the same model
  simulating *one strike at a time* (``simulate_paper_batch`` with one trial and one strike per
  call, from rest, as a loop over strikes would). Ratio = sweep ÷ baseline.
- ``sweep_scaling_2_workers``: strikes per second with a local pool of 2 workers ÷ with 1
  (in-process), the same chunks, the pool warmed up first (its start-up is paid once per
  sweep, not per chunk). Goal ≥ 1.8 on two otherwise idle cores; on a shared machine it says
  how much of two cores the sweep got, so the baseline also states what two processes of pure
  CPU work get over one on the same machine in the same run (the ceiling).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from rigtwin.pipeline.sweep.evaluate import SweepConfig
from rigtwin.pipeline.sweep.executors import InProcess, LocalPool
from rigtwin.pipeline.sweep.grid import parse_grid
from rigtwin.pipeline.sweep.runner import run_sweep
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.paper import simulate_paper_batch
from rigtwin.twin.params import RigParams
from rigtwin.twin.variation import StrikeVariation


def _rate(grid: str, config: SweepConfig, executor: Any, chunk: int | None, out: Path) -> float:
    outcome = run_sweep(parse_grid(grid), config, out, executor=executor, chunk_size=chunk,
                        progress=False, page=False)
    return outcome.strikes_computed / outcome.elapsed_s


def _one_strike_at_a_time(config: SweepConfig, n: int) -> float:
    started = time.perf_counter()
    for i in range(n):
        simulate_paper_batch(RigParams(), [Hyperbolic(eta=0.1 * i)], n_strikes=1,
                             variations=[StrikeVariation(seed=i)], dt_s=config.paper_dt_s)
    return n / (time.perf_counter() - started)


def sweep_strikes_per_second(quick: bool) -> dict[str, Any]:
    grid, strikes = ("eta=0:1.5:16", 4) if quick else ("eta=0:2:50", 10)
    config = SweepConfig(model="paper", strikes=strikes, seed=1)
    baseline = _one_strike_at_a_time(config, 2 if quick else 4)
    with tempfile.TemporaryDirectory() as tmp:
        value = _rate(grid, config, InProcess(), None, Path(tmp))
    return {
        "value": round(value, 2),
        "unit": "strikes/s (paper model, batched sweep, 1 worker)",
        "baseline": f"{baseline:.2f} strikes/s simulating one strike per call (same model, step)",
        "ratio": round(value / baseline, 2),
        "goal": ">= 10",
    }


def _spin(n: int) -> int:
    total = 0
    for i in range(n):
        total += i
    return total


def _cpu_ceiling(n: int) -> float:
    """What two processes of pure CPU work get over one, on this machine, now."""
    started = time.perf_counter()
    _spin(n)
    one = time.perf_counter() - started
    with ProcessPoolExecutor(2) as pool:
        list(pool.map(_spin, [1, 1]))  # start both
        started = time.perf_counter()
        list(pool.map(_spin, [n, n]))
        two = time.perf_counter() - started
    return 2 * one / two


def sweep_scaling_2_workers(quick: bool) -> dict[str, Any]:
    grid, strikes, dt, repeats = (("eta=0:1.5:4", 3, 1e-3, 2) if quick
                                  else ("eta=0:2:8", 3, 5e-4, 3))
    config = SweepConfig(model="paper", strikes=strikes, seed=2, paper_dt_s=dt)
    ones, twos, ratios, ceilings = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        pool = LocalPool(2)
        try:
            _rate("eta=0.1:0.2:2", config, pool, 1, Path(tmp) / "warm")  # start both workers
            for r in range(repeats):  # paired and interleaved: the machine's load drifts
                one = _rate(grid, config, InProcess(), 1, Path(tmp) / f"one{r}")
                two = _rate(grid, config, pool, 1, Path(tmp) / f"two{r}")
                ones.append(one)
                twos.append(two)
                ratios.append(two / one)
                ceilings.append(_cpu_ceiling(5_000_000 if quick else 10_000_000))
        finally:
            pool.close()
    return {
        "value": round(statistics.median(twos), 2),
        "unit": "strikes/s with 2 workers",
        "baseline": f"{statistics.median(ones):.2f} strikes/s with 1 worker (same chunks, "
                    f"interleaved, median of {repeats} paired ratios); this machine's own "
                    f"2-process CPU scaling, same run: {statistics.median(ceilings):.2f}",
        "ratio": round(statistics.median(ratios), 3),
        "goal": ">= 1.8",
    }


BENCHMARKS = [
    ("sweep_strikes_per_second", sweep_strikes_per_second),
    ("sweep_scaling_2_workers", sweep_scaling_2_workers),
]
