"""The batched inner loop against PyBullet: same windows, same start states, same residuals."""

from __future__ import annotations

import numpy as np
import pytest

from rigtwin.pipeline.fit.batch import batch_outputs
from rigtwin.pipeline.fit.driver import replay_run
from rigtwin.pipeline.fit.evaluator import Evaluator
from rigtwin.pipeline.fit.problem import Problem, build_problem
from rigtwin.pipeline.fit.shards import shard_of
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.twin.pybullet_twin import PyBulletTwin
from tests.pipeline.emulated_logs import emulate_dataset


@pytest.fixture(scope="module")
def problem(tmp_path_factory: pytest.TempPathFactory) -> Problem:
    dataset = tmp_path_factory.mktemp("batch") / "dataset"
    emulate_dataset(dataset, model="physical", n_collisions=3, seed=11)
    return build_problem(read_logs(dataset), holdout=0.34)


def test_batch_matches_a_pybullet_replay_of_every_window(problem: Problem) -> None:
    outputs = batch_outputs([(shard_of(log), ()) for log in problem.logs])
    sim = PyBulletTwin(reuse=True)
    for log, out in zip(problem.logs, outputs, strict=True):
        for w, batch in zip(log.windows, out, strict=True):
            run, _ = replay_run(log.signals, [w], log.params, log.profile, delay_s=log.delay_s,
                                offset_n=log.force_offset_n, start=w.index,
                                stop=w.index + len(w.t_s), sample_rate_hz=log.sample_rate_hz,
                                simulator=sim)
            n = len(w.t_s)
            assert batch.shape == (3, n)
            twin = np.vstack([run.theta_r_rad[:n], run.omega_r_rad_s[:n], run.force_n[:n]])
            assert np.all(np.isfinite(batch))
            scale = np.max(np.abs(twin), axis=1, keepdims=True)
            assert np.max(np.abs(batch - twin) / scale) < 1e-6, (log.name, w.collision)


def test_batch_and_replay_evaluators_give_the_same_residuals(problem: Problem) -> None:
    """At nominal parameters the residual vectors agree to the round-off of Bullet's solver:
    both run every window from the recorded state at its first sample."""
    batch = Evaluator(problem=problem, executor=None, inner="batch")
    r_batch = batch.residuals(problem.initial)
    assert batch.batch_runs == len(problem.logs)
    assert batch.twin_runs == 0
    replay = Evaluator(problem=problem, executor=None, inner="replay")
    r_replay = replay.residuals(problem.initial)
    assert replay.twin_runs == len(problem.logs)
    assert r_batch.shape == r_replay.shape
    cost_b, cost_r = float(r_batch @ r_batch), float(r_replay @ r_replay)
    assert cost_b == pytest.approx(cost_r, rel=1e-6)
    assert np.corrcoef(r_batch, r_replay)[0, 1] > 0.999999


def test_batch_follows_the_parameters(problem: Problem) -> None:
    shard = shard_of(problem.logs[0])
    base, stiff = batch_outputs([(shard, ()), (shard, (("kr_nm_per_rad", 12.0),))])
    assert len(base) == len(stiff) == len(shard.windows)
    assert not np.allclose(base[0][0], stiff[0][0])
