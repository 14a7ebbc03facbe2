"""Work split by collision windows: balanced shards, and sharded runs equal to unsharded ones."""

from __future__ import annotations

import pickle
from collections.abc import Iterator
from concurrent.futures import Executor

import numpy as np
import pytest

from rigtwin.pipeline.fit.evaluator import REPLAY_TASKS_PER_WORKER, Evaluator, start_pool
from rigtwin.pipeline.fit.problem import Problem, WindowDelays, build_problem
from rigtwin.pipeline.fit.shards import shard_of, split
from rigtwin.pipeline.storage.dataset import read_logs
from tests.pipeline.emulated_logs import emulate_dataset


@pytest.fixture(scope="module")
def problem(tmp_path_factory: pytest.TempPathFactory) -> Problem:
    """One log of seven collisions: a single log whose windows must go to both workers."""
    dataset = tmp_path_factory.mktemp("shards") / "dataset"
    emulate_dataset(dataset, conditions=(("hyperbolic", 1.0, None),), n_collisions=7, seed=5)
    return build_problem(read_logs(dataset), holdout=0.3)


@pytest.fixture(scope="module")
def pool() -> Iterator[Executor]:
    executor = start_pool(2)
    assert executor is not None
    yield executor
    executor.shutdown()


def test_split_covers_every_window_once_in_balanced_tasks(problem: Problem) -> None:
    log = problem.logs[0]
    values = [(), (("kr_nm_per_rad", 9.0),), (("kr_nm_per_rad", 10.0),)]
    jobs = [(log, v) for v in values]
    for parts in (1, 2, 3, 5, 50):
        tasks = split(jobs, parts)
        assert len(tasks) == min(parts, 3 * len(log.windows))
        seen = [(v, shard.first + k) for task in tasks for shard, v in task
                for k in range(len(shard.windows))]
        assert seen == [(v, k) for v in values for k in range(len(log.windows))]
        for task in tasks:
            for shard, _ in task:
                assert shard.windows == log.windows[shard.first:shard.first + len(shard.windows)]
        costs = [sum(shard.samples for shard, _ in task) for task in tasks]
        longest = max(len(w.t_s) for w in log.windows)
        assert max(costs) - min(costs) <= longest, (parts, costs)


def test_one_log_goes_to_every_worker_carrying_only_its_windows(problem: Problem) -> None:
    log = problem.logs[0]
    tasks = split([(log, ())], 2)
    assert len(tasks) == 2
    (first, _), = tasks[0]
    (second, _), = tasks[1]
    assert first.log == second.log == log.index
    assert len(first.windows) + len(second.windows) == len(log.windows)
    assert first.windows
    assert second.windows
    # a shard holds its windows' samples, not the log's
    assert first.samples + second.samples < len(log.signals.t_s)
    assert not hasattr(first, "signals")


def _outputs(ev: Evaluator, values: list[dict[str, float]]) -> list[list[np.ndarray]]:
    ev.prefetch(values)
    return [ev.cache[(log.index, ev._robot_values(v))] for v in values for log in ev.problem.logs]


@pytest.mark.parametrize(("model", "inner"), [("twin", "batch"), ("twin", "replay"),
                                              ("physical", "replay")])
def test_sharded_runs_equal_the_unsharded_ones_bit_for_bit(
        problem: Problem, pool: Executor, model: str, inner: str) -> None:
    """The windows of one log in two workers' shards give exactly the numbers of one run of
    them all in this process: every window starts from its own recorded state, and a window's
    run does not depend on what else its shard holds (nor, for PyBullet, on the reused rig's
    history)."""
    prob = Problem(logs=problem.logs, specs=problem.specs, initial=problem.initial,
                   nuisance=problem.nuisance, model=model, holdout=problem.holdout)
    values = [dict(prob.initial), {**prob.initial, "kr_nm_per_rad": 9.5}]
    here = Evaluator(problem=prob, executor=None, inner=inner)
    sharded = Evaluator(problem=prob, executor=pool, workers=2, shard_min_runs=0, inner=inner)
    expected = _outputs(here, values)
    got = _outputs(sharded, values)
    assert here.tasks == 0
    assert sharded.tasks == 2 * (1 if inner == "batch" else REPLAY_TASKS_PER_WORKER)
    assert len(got) == len(expected)
    for a, b in zip(got, expected, strict=True):
        assert len(a) == len(b) == len(prob.logs[0].windows)
        for x, y in zip(a, b, strict=True):
            assert x.shape == y.shape
            assert np.array_equal(x, y, equal_nan=True)
    np.testing.assert_array_equal(sharded.residuals(values[1]), here.residuals(values[1]))


def test_a_small_batch_stays_in_this_process(problem: Problem, pool: Executor) -> None:
    ev = Evaluator(problem=problem, executor=pool, workers=2)
    ev.prefetch([problem.initial])
    assert ev.tasks == 0
    assert ev.batch_runs == 1


def test_cycle_masks_and_shard_starts_are_the_per_window_definitions(problem: Problem) -> None:
    """The searched cycle masks and the vectorised start states equal their definitions: a
    comparison over the log per held-out collision, and each window's first recorded sample."""
    log = problem.logs[0]
    assert not all(log.train), "the fixture holds collisions out"
    t = log.signals.t_s
    half = 0.5 / log.params.trajectory.frequency_hz
    held = np.zeros(len(t), dtype=bool)
    for w, tr in zip(log.windows, log.train, strict=True):
        if not tr:
            held |= (t >= w.t_on_s - half) & (t < w.t_on_s + half)
    assert np.array_equal(log.cycle_mask(held_out=True), held)
    assert np.array_equal(log.cycle_mask(held_out=False), ~held)
    shard = shard_of(log, 1, 4)
    assert shard.starts == tuple(
        (float(np.nan_to_num(log.signals.theta_r_rad[w.index])),
         float(np.nan_to_num(log.signals.omega_r_rad_s[w.index]))) for w in log.windows[1:4])


def _residuals_window_by_window(ev: Evaluator, vals: dict[str, float], held_out: bool,
                                groups: list[np.ndarray]) -> np.ndarray:
    """The residuals' definition, one window at a time (the evaluator computes them over every
    window of a log at once)."""
    parts: list[np.ndarray] = []
    gid = 0
    for log in ev.problem.logs:
        nz = log.noise
        outs = iter(ev.robot_outputs(log, vals, held_out=held_out))
        for w, tr in zip(log.windows, log.train, strict=True):
            gid += 1
            if tr == held_out:
                continue
            out = next(outs)
            r_th = (out[0] - w.theta_r_rad) / nz.theta_r_rad
            r_f = np.nan_to_num((ev.predicted_force(w, out[2], log, vals) - w.force_n)
                                / nz.force_n)
            parts += [r_th, r_f]
            groups.append(np.full(len(r_th) + len(r_f), gid, dtype=float))
        mask = log.cycle_mask(held_out=held_out)
        r_e = np.nan_to_num((ev.environment(log, vals) - log.signals.theta_e_rad)
                            / nz.theta_e_rad)[mask]
        parts.append(r_e)
        groups.append(ev._env_groups(log, mask, gid - len(log.windows)))
    return np.concatenate(parts)


@pytest.mark.parametrize("delay_s", [0.0, 0.0023, -0.0017])
@pytest.mark.parametrize("held_out", [False, True])
def test_residuals_over_all_windows_at_once_are_the_window_by_window_ones(
        problem: Problem, delay_s: float, held_out: bool) -> None:
    """Bit for bit, groups included, with the load cell's delay reaching past the windows' ends
    either way."""
    ev = Evaluator(problem=problem, executor=None)
    vals = {**problem.initial, "kr_nm_per_rad": 8.3, "load_cell_delay_s": delay_s}
    mine: list[np.ndarray] = []
    reference: list[np.ndarray] = []
    assert np.array_equal(ev.residuals(vals, held_out=held_out, groups=mine),
                          _residuals_window_by_window(ev, vals, held_out, reference))
    assert np.array_equal(np.concatenate(mine), np.concatenate(reference))


def test_runs_started_early_are_collected_once_and_equal_runs_made_on_demand(
        problem: Problem, pool: Executor) -> None:
    """``start`` sends a replay evaluation to the workers without waiting; the prefetch that
    needs it collects those tasks rather than sending them again, and gets exactly the numbers
    of an evaluation made on demand."""
    values = [{**problem.initial, "kr_nm_per_rad": 9.0}]
    on_demand = Evaluator(problem=problem, executor=pool, workers=2, inner="replay")
    expected = _outputs(on_demand, values)
    early = Evaluator(problem=problem, executor=pool, workers=2, inner="replay")
    sent = on_demand.tasks
    assert sent > 1
    early.start(values)
    assert early.tasks == sent
    assert len(early.pending) == len(problem.logs)
    assert not early.cache
    early.start(values)  # already on its way: nothing sent twice
    assert early.tasks == sent
    got = _outputs(early, values)
    assert early.tasks == sent
    assert not early.pending
    assert early.twin_runs == on_demand.twin_runs == len(problem.logs)
    for a, b in zip(got, expected, strict=True):
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y, equal_nan=True)


def test_cancelled_early_runs_are_made_again_when_needed(problem: Problem, pool: Executor
                                                        ) -> None:
    values = [{**problem.initial, "cir_nms_per_rad": 0.7}]
    ev = Evaluator(problem=problem, executor=pool, workers=2, inner="replay")
    ev.start(values)
    sent = ev.tasks
    ev.cancel_started()
    assert not ev.pending
    _outputs(ev, values)
    assert ev.tasks == 2 * sent
    assert ev.twin_runs == len(problem.logs)


def test_work_that_stays_in_this_process_is_not_started_early(problem: Problem, pool: Executor
                                                             ) -> None:
    batch = Evaluator(problem=problem, executor=pool, workers=2)  # a small numpy batch
    alone = Evaluator(problem=problem, executor=None, inner="replay")
    for ev in (batch, alone):
        ev.start([problem.initial])
        assert not ev.pending
        assert ev.tasks == 0


def test_window_delays_found_by_a_worker_are_the_ones_found_here(
        problem: Problem, pool: Executor) -> None:
    log = problem.logs[0]
    here = WindowDelays(log.windows, log.params, log.profile)
    there = WindowDelays(log.windows, log.params, log.profile)
    there.start(pool)
    assert there.values == here.values
    assert len(here.values) == len(log.windows)
    assert all(abs(d) < 0.006 for d in here.values)
    # a copy elsewhere carries the values, not this process's pending task
    again = WindowDelays(log.windows, log.params, log.profile)
    again.start(pool)
    copy = pickle.loads(pickle.dumps(again))
    assert copy.values == here.values
