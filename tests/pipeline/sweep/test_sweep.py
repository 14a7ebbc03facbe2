"""rigtwin sweep: results, local pool = Dask cluster, resume, argmin/Pareto, page, CLI."""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rigtwin.pipeline.errors import ClusterError, PipelineError
from rigtwin.pipeline.sweep.analysis import argmin_cvr, pareto_front, pareto_mask
from rigtwin.pipeline.sweep.cli import configure, run
from rigtwin.pipeline.sweep.cluster import DaskCluster
from rigtwin.pipeline.sweep.evaluate import (
    SweepConfig,
    _hyperbolic,
    _run_series,
    _variation,
    evaluate_chunk,
)
from rigtwin.pipeline.sweep.executors import InProcess, LocalPool, make_executor
from rigtwin.pipeline.sweep.grid import parse_grid
from rigtwin.pipeline.sweep.runner import plan_chunks, run_sweep
from rigtwin.pipeline.sweep.store import chunk_path, done_keys
from rigtwin.twin import get_simulator

GRID = "eta=0:1.5:3,cmax=4:5:2"  # 6 candidates
CONFIG = SweepConfig(model="paper", strikes=3, seed=11, paper_dt_s=2e-3)
CHUNK = 3


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, pd.DataFrame]:
    """The small sweep, evaluated in this process: its folder and its rows."""
    out = tmp_path_factory.mktemp("sweep") / "ref"
    outcome = run_sweep(parse_grid(GRID), CONFIG, out, executor=InProcess(), chunk_size=CHUNK,
                        progress=False)
    assert len(outcome.chunks) == 2
    assert len(outcome.computed) == 2
    return out, outcome.results


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True),
                                  check_exact=True)


def test_rows_statistics_and_derived_constants(reference: tuple[Path, pd.DataFrame]) -> None:
    out, rows = reference
    assert len(rows) == 6 * 3
    assert set(rows["profile"]) == {"hyperbolic", "medium_constant", "peak_constant"}
    assert (rows["n"] == 3).all()
    assert (rows["strikes"] == 3).all()
    assert (rows["source"] == "paper_model").all()
    assert np.isfinite(rows["cvr"]).all()
    # Cvr = CvF + Cvv + Cvd (eq. 8), cv = std / mean
    cvr = rows["peak_force_cv"] + rows["peak_velocity_cv"] + rows["peak_displacement_cv"]
    np.testing.assert_allclose(rows["cvr"], cvr)
    np.testing.assert_allclose(rows["peak_force_cv"],
                               rows["peak_force_std"] / rows["peak_force_mean"])
    # Table I: cm = (cp + c0)/2; at η = 0 all three profiles are c0 and identical
    for _, one in rows.groupby("candidate"):
        by = one.set_index("profile")
        cp, cm = by.loc["peak_constant", "damping_nms_per_rad"], by.loc[
            "medium_constant", "damping_nms_per_rad"]
        assert cm == pytest.approx((cp + by.loc["hyperbolic", "c0_nms_per_rad"]) / 2)
        if by.loc["hyperbolic", "eta"] == 0:
            assert cp == pytest.approx(0.2)
            assert by["cvr"].nunique() == 1
    assert (out / "index.html").is_file()
    assert (out / "figures" / "pareto.png").is_file()
    assert (out / "figures" / "heatmap_eta_cmax.png").is_file()
    text = (out / "index.html").read_text()
    # Model 1's forces (hundreds of N) are far above docs/rig.md's 50 N load cell
    assert "No recommendation" in text
    assert "0 of 6 designs are feasible" in text
    assert "Pareto front" in text
    on_disk = pd.read_parquet(out / "results")  # a plain Parquet dataset
    assert len(on_disk) == len(rows)


def test_rows_carry_the_strikes_behind_their_statistics(
    reference: tuple[Path, pd.DataFrame]
) -> None:
    _, rows = reference
    for _, row in rows.iterrows():
        force = np.asarray(row["strike_peak_force_n"], dtype=float)
        assert len(force) == row["strikes"] == 3
        assert force.max() == row["peak_force_max"]
        for q in ("peak_force", "peak_velocity", "peak_displacement", "rms_power"):
            values = np.asarray(row[f"strike_{q}_{_UNIT[q]}"], dtype=float)
            assert values.mean() == pytest.approx(row[f"{q}_mean"], rel=1e-12)
            assert values.std(ddof=1) == pytest.approx(row[f"{q}_std"], rel=1e-12)
    # the hyperbolic profile and its constants saw the same strikes, in the same order
    assert (rows.groupby("candidate")["seed"].nunique() == 1).all()


_UNIT = {"peak_force": "n", "peak_velocity": "rad_s", "peak_displacement": "rad",
         "rms_power": "w"}


def test_chunk_rows_do_not_depend_on_the_chunk(reference: tuple[Path, pd.DataFrame]) -> None:
    _, rows = reference
    cands = parse_grid(GRID).candidates()
    alone = evaluate_chunk(CONFIG, cands[4:5]).to_pandas()
    _same(alone, rows[rows["candidate"] == 4])


@pytest.mark.slow
def test_local_pool_gives_identical_results(
    reference: tuple[Path, pd.DataFrame], tmp_path: Path
) -> None:
    pool = LocalPool(2)
    try:
        outcome = run_sweep(parse_grid(GRID), CONFIG, tmp_path, executor=pool, chunk_size=CHUNK,
                            progress=False, page=False)
    finally:
        pool.close()
    _same(outcome.results, reference[1])
    assert done_keys(tmp_path) == done_keys(reference[0])


@pytest.mark.slow
def test_dask_local_cluster_gives_identical_results(
    reference: tuple[Path, pd.DataFrame], tmp_path: Path
) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        executor = DaskCluster(cluster.scheduler_address)
        try:
            assert isinstance(executor, DaskCluster)
            assert executor.workers == 2
            outcome = run_sweep(parse_grid(GRID), CONFIG, tmp_path, executor=executor,
                                chunk_size=CHUNK, progress=False, page=False)
        finally:
            executor.close()
    _same(outcome.results, reference[1])
    assert done_keys(tmp_path) == done_keys(reference[0])


def test_unreachable_cluster_is_a_pipeline_error() -> None:
    with pytest.raises(ClusterError, match="cannot reach a Dask scheduler"):
        DaskCluster("tcp://127.0.0.1:9", timeout_s=0.5)


def test_resume_computes_only_the_missing_chunk(
    reference: tuple[Path, pd.DataFrame], tmp_path: Path
) -> None:
    out = tmp_path / "resume"
    shutil.copytree(reference[0], out)
    keys = sorted(done_keys(out))
    chunk_path(out, keys[0]).unlink()
    killed = subprocess.Popen(["true"])
    killed.wait()  # a writer's pid that is gone
    leftover = out / "results" / f".chunk-{keys[0]}.parquet.rigtwin-{killed.pid}-deadbeef.partial"
    leftover.write_bytes(b"half a file")  # what a killed writer leaves
    outcome = run_sweep(parse_grid(GRID), CONFIG, out, executor=InProcess(), chunk_size=CHUNK,
                        progress=False, page=False)
    assert outcome.computed == (keys[0],)
    assert not leftover.exists()
    _same(outcome.results, reference[1])
    again = run_sweep(parse_grid(GRID), CONFIG, out, executor=InProcess(), chunk_size=CHUNK,
                      progress=False, page=False)
    assert again.computed == ()


def test_a_changed_setting_makes_new_chunks(
    reference: tuple[Path, pd.DataFrame], monkeypatch: pytest.MonkeyPatch
) -> None:
    cands = parse_grid(GRID).candidates()
    old = {k for k, _ in plan_chunks(CONFIG, cands, CHUNK)}
    assert old == done_keys(reference[0])
    for changed in (replace(CONFIG, seed=12), replace(CONFIG, strikes=4),
                    replace(CONFIG, model="physical")):
        assert not old & {k for k, _ in plan_chunks(changed, cands, CHUNK)}
    # a changed simulator or metric (its source) invalidates the chunks too
    monkeypatch.setattr("rigtwin.pipeline.sweep.evaluate.code_hash", lambda model: "edited")
    assert not old & {k for k, _ in plan_chunks(CONFIG, cands, CHUNK)}


@pytest.mark.slow
def test_resume_after_killing_the_process(tmp_path: Path) -> None:
    out = tmp_path / "killed"
    script = (
        "from rigtwin.pipeline.sweep.evaluate import SweepConfig\n"
        "from rigtwin.pipeline.sweep.executors import InProcess\n"
        "from rigtwin.pipeline.sweep.grid import parse_grid\n"
        "from rigtwin.pipeline.sweep.runner import run_sweep\n"
        f"cfg = SweepConfig(model='paper', strikes=3, seed=11, paper_dt_s=2e-3)\n"
        f"run_sweep(parse_grid({GRID!r}), cfg, {str(out)!r}, executor=InProcess(),"
        " chunk_size=1, progress=False)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=Path(__file__).parents[2])
    try:
        deadline = time.monotonic() + 120
        while len(done_keys(out)) < 2 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    before = done_keys(out)
    assert 2 <= len(before) < 6, "the process should have been killed mid-sweep"
    outcome = run_sweep(parse_grid(GRID), CONFIG, out, executor=InProcess(), chunk_size=1,
                        progress=False, page=False)
    assert set(outcome.computed) == set(outcome.chunks) - before
    assert len(outcome.results) == 18


def test_argmin_and_pareto_on_a_constructed_table() -> None:
    rows = pd.DataFrame({
        "candidate": [0, 1, 2, 3, 4, 5, 5],
        "profile": ["hyperbolic"] * 6 + ["peak_constant"],
        "peak_force_mean": [10.0, 12.0, 9.0, 10.0, 12.0, 9.0, 1.0],
        "cvr": [0.30, 0.10, 0.40, 0.30, 0.10, math.nan, 0.01],
        "rms_power_mean": [5.0, 5.0, 6.0, 4.0, 6.0, 1.0, 1.0],
    })
    best = argmin_cvr(rows)
    assert best["candidate"] == 1  # tie with 4 goes to the lower index
    assert argmin_cvr(rows, profile=None)["profile"] == "peak_constant"
    front = pareto_front(rows)
    # 0 is dominated by 3 (same force and Cvr, less power); 4 by 1; 5 has no Cvr
    assert list(front["candidate"]) == [2, 3, 1]
    with pytest.raises(PipelineError, match="no candidate has a finite Cvr"):
        argmin_cvr(rows[rows["candidate"] == 5])


def test_pareto_mask_keeps_duplicates_and_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    values = rng.integers(0, 4, size=(60, 3)).astype(float)
    mask = pareto_mask(values)
    for i, v in enumerate(values):
        dominated = np.any(np.all(values <= v, axis=1) & np.any(values < v, axis=1))
        assert mask[i] == (not dominated)


def test_physical_model_chunk() -> None:
    cfg = SweepConfig(model="physical", strikes=2, seed=1)
    rows = evaluate_chunk(cfg, parse_grid("eta=1").candidates()).to_pandas()
    assert list(rows["profile"]) == ["hyperbolic", "medium_constant", "peak_constant"]
    assert (rows["source"] == "physical").all()
    assert (rows["n"] == 2).all()
    assert (rows["peak_force_mean"] > 1.0).all()


def test_paper_sweep_runs_the_model_simulate_runs() -> None:
    """``sweep --model paper`` (batched RK4) measures the strikes of ``simulate --model paper``'s
    Model 1 (the reference integrator, measured by docs/metrics.md): the paper's protocol."""
    cfg = SweepConfig(model="paper", strikes=2, seed=3)
    [candidate] = parse_grid("eta=1,cmax=4").candidates()
    rows = evaluate_chunk(cfg, [candidate]).to_pandas().set_index("profile")
    meta = json.loads(evaluate_chunk(cfg, [candidate]).schema.metadata[b"rigtwin.sweep"])
    assert meta["paper_options"] == {"impact": "none", "separation": "position"}
    rig = candidate.rig(cfg.rig)
    reference = _run_series(cfg, get_simulator("paper"), candidate, rig, _variation(cfg, candidate),
                            "hyperbolic", _hyperbolic(candidate))
    assert len(reference) == 2
    hyper = rows.loc["hyperbolic"]
    for column, quantity in (("peak_force_n", "peak_force"), ("rms_power_w", "rms_power"),
                             ("peak_displacement_rad", "peak_displacement"),
                             ("peak_velocity_rad_s", "peak_velocity")):
        batched = np.asarray(hyper[f"strike_{quantity}_{_UNIT[quantity]}"], dtype=float)
        np.testing.assert_allclose(batched, reference[column], rtol=2e-2, err_msg=column)


def test_bad_config_is_a_pipeline_error() -> None:
    with pytest.raises(PipelineError, match="--model 'pybullet' is unknown"):
        SweepConfig(model="pybullet", strikes=3)
    with pytest.raises(PipelineError, match="--strikes 1: need a whole number >= 2"):
        SweepConfig(model="paper", strikes=1)
    with pytest.raises(PipelineError, match="--workers 0: need at least 1"):
        make_executor(workers=0)


def _big_cell_campaign(folder: Path, load_cell_range_n: float = 1000.0) -> Path:
    """A campaign whose load cell reads Model 1's forces (hundreds of N)."""
    manifest = folder / "campaign.toml"
    manifest.write_text(
        f'[campaign]\nname = "big-cell"\n\n[rig]\nload_cell_range_n = {load_cell_range_n}\n\n'
        '[[log]]\npath = "logs/none"\nprofile = "hyperbolic"\neta = 0.5\n'
    )
    return manifest


def _cli(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    configure(parser)
    return run(parser.parse_args([*argv, "--workers", "1", "--model", "paper", "--quiet"]))


def test_cli_runs_and_reports_the_optimum(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert _cli("--grid", "eta=0.5:1:2", "--collisions", "4", "--out", str(out), "--paper-dt",
                "1e-3", "--seed", "3", "--campaign", str(_big_cell_campaign(tmp_path))) == 0
    text = capsys.readouterr().out
    assert "2 of 1 chunks" not in text
    assert "1 of 1 chunks computed" in text
    assert "feasible: 2 of 2 designs, 0 infeasible (peak force of any strike and profile " \
           "above 1000 N, the load cell's range (load_cell_range_n))" in text
    best = json.loads((out / "optimum.json").read_text())["argmin_cvr"]
    low, high = best["cvr_ci95"]
    assert f"argmin Cvr: eta={best['eta']:.4g}, " in text
    assert f"Cvr = {best['cvr']:.4g} (95 % CI {low:.4g} to {high:.4g})" in text
    assert "indistinguishable from it: " in text
    assert "on the grid's edge (eta = " in text  # two η values: the optimum is at one end
    assert (out / "index.html").is_file()
    assert (out / "sweep.json").is_file()
    assert (out / "designs.csv").is_file()


def test_cli_max_force_below_every_design_gives_no_optimum(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert _cli("--grid", "eta=0.5:1:2", "--collisions", "3", "--out", str(out), "--paper-dt",
                "2e-3", "--campaign", str(_big_cell_campaign(tmp_path)),
                "--max-force-n", "100") == 0
    text = capsys.readouterr().out
    assert "feasible: 0 of 2 designs, 2 infeasible (peak force of any strike and profile " \
           "above 100 N, --max-force-n (the load cell's range is 1000 N))" in text
    assert "argmin Cvr: none: no design is feasible" in text
    assert "Pareto front: none (no feasible design)" in text
    document = json.loads((out / "optimum.json").read_text())
    assert document["argmin_cvr"] is None
    assert document["force_limit"]["source"] == "--max-force-n"
    assert "100 N" in document["note"]
    with pytest.raises(PipelineError, match=r"--max-force-n -5\.0: the force limit must be a "
                                            r"number > 0 \[N\]"):
        _cli("--grid", "eta=1", "--collisions", "2", "--out", str(out), "--max-force-n", "-5")


def test_old_flag_spellings_still_parse(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    configure(parser)
    args = parser.parse_args(["--grid", "eta=1", "--out", "x", "--strikes", "5",
                              "--independent-strikes", "--max-force-n", "40"])
    assert (args.collisions, args.independent, args.max_force_n) == (5, True, 40.0)
    err = capsys.readouterr().err
    assert "--strikes is deprecated; use --collisions" in err
    assert "--independent-strikes is deprecated; use --independent" in err


def test_campaign_manifest_sets_the_defaults(tmp_path: Path) -> None:
    manifest = tmp_path / "campaign.toml"
    manifest.write_text(
        '[campaign]\nname = "bench-7"\n\n[rig]\nc0_nms_per_rad = 0.3\ncmax_nms_per_rad = 4.0\n\n'
        '[segmentation]\nwindow_s = 0.4\n\n'
        '[[log]]\npath = "logs/none"\nprofile = "hyperbolic"\neta = 0.5\n'
    )
    parser = argparse.ArgumentParser()
    configure(parser)
    out = tmp_path / "out"
    args = parser.parse_args(["--campaign", str(manifest), "--grid", "eta=1", "--collisions", "2",
                              "--out", str(out), "--workers", "1", "--model", "paper",
                              "--paper-dt", "2e-3",
                              "--quiet"])
    assert run(args) == 0
    rows = pd.read_parquet(out / "results")
    assert (rows["c0_nms_per_rad"] == 0.3).all()
    assert (rows["cmax_nms_per_rad"] == 4.0).all()
    settings = (out / "sweep.json").read_text()
    assert '"window_s": 0.4' in settings
    assert str(manifest) in settings


def test_common_strikes_give_equal_designs_equal_results() -> None:
    # at η = 0 the profile is c0 whatever cmax is: with common strikes the rows must coincide
    cands = parse_grid("eta=0,cmax=3:5:2").candidates()
    common = evaluate_chunk(replace(CONFIG, strikes=2, common_strikes=True), cands).to_pandas()
    a, b = (common[common["candidate"] == i].reset_index(drop=True) for i in (0, 1))
    pd.testing.assert_series_equal(a["cvr"], b["cvr"])
    assert a["seed"].iloc[0] == b["seed"].iloc[0]
    independent = evaluate_chunk(replace(CONFIG, strikes=2), cands).to_pandas()
    assert independent["seed"].nunique() == 2
