"""rigtwin calibrate end to end: known-truth recovery, identifiability, resume, page, CLI."""

from __future__ import annotations

import json
import math
import re
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest

from rigtwin.pipeline.calibrate.objective import Evaluator, Settings, target_statistics
from rigtwin.pipeline.calibrate.runner import run_calibration
from rigtwin.pipeline.calibrate.space import parse_params
from rigtwin.pipeline.calibrate.targets import TargetSet, parse_targets
from rigtwin.pipeline.cli import main
from rigtwin.pipeline.sweep.cluster import DaskCluster
from rigtwin.pipeline.sweep.executors import InProcess
from rigtwin.twin.params import RigParams

# one worker holds the module's fixtures (the truth targets, the recovered calibration), once
pytestmark = pytest.mark.xdist_group("calibrate")

# Model 1 through its batched integrator at a coarse step: an evaluation (2 η × 3 profiles ×
# 3 strikes) takes a fraction of a second, so a whole calibration runs in seconds.
SETTINGS = Settings(model="paper", strikes=3, seed=5, paper_dt_s=2e-3)
TRUTH = {"gain_scale": 0.6, "l0": 4.45}
# kc is free too, but Model 1 has no contact spring: no target can see it. The RMS power
# (eq. 5's τr carries the gains) pins gain_scale, which the other targets leave loose at 2 %.
SPEC = "gain_scale=0.2:0.9:2,l0=4.2:4.6:4.8,kc=500:2000:8000"

STATISTICS = """
[[target]]
group = "Table I"
statistic = "cp"
eta = {eta}
value = 0
tolerance = 1
source = "truth"

[[target]]
group = "forces"
statistic = "mean"
quantity = "peak_force"
profile = "hyperbolic"
eta = {eta}
value = 0
tolerance = 1
source = "truth"

[[target]]
group = "travel"
statistic = "mean"
quantity = "peak_displacement"
profile = "peak_constant"
eta = {eta}
value = 0
tolerance = 1
source = "truth"

[[target]]
group = "power"
statistic = "mean"
quantity = "rms_power"
profile = "hyperbolic"
eta = {eta}
value = 0
tolerance = 1
source = "truth"
"""


def _template() -> TargetSet:
    text = "\n".join(STATISTICS.format(eta=eta) for eta in (0.5, 1.5))
    return parse_targets(text, Path("truth.toml"))


def truth_targets(tmp: Path) -> Path:
    """A targets file whose values are the simulator's own at TRUTH (2 % tolerances)."""
    template = _template()
    space = parse_params(SPEC)
    evaluator = Evaluator(template.targets, space, SETTINGS, tmp / "truth", InProcess())
    at_truth = evaluator.evaluate([{**TRUTH, "kc": 2000.0}], phase="truth")[0]
    assert np.isfinite(at_truth.statistics).all()
    lines = []
    for t, v in zip(template.targets, at_truth.statistics, strict=True):
        lines.append(textwrap.dedent(f"""
            [[target]]
            group = "{t.group}"
            statistic = "{t.statistic}"
            {f'quantity = "{t.quantity}"' if t.quantity else ""}
            {f'profile = "{t.profile}"' if t.profile else ""}
            eta = {t.etas[0]}
            value = {float(v)!r}
            tolerance = {0.02 * abs(float(v))!r}
            source = "the paper model at gain_scale = 0.6, l0 = 4.45"
            """))
    path = tmp / "truth.toml"
    path.write_text("".join(lines), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def truth_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return truth_targets(tmp_path_factory.mktemp("truth"))


@pytest.fixture(scope="module")
def recovered(truth_file: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("recovered") / "C"
    targets = parse_targets(truth_file.read_text(encoding="utf-8"), truth_file)
    outcome = run_calibration(targets, parse_params(SPEC), SETTINGS, out, executor=InProcess(),
                              budget=28, restarts=1, polish=2, bootstrap_replicates=3,
                              progress=False)
    return out, outcome


def test_known_truth_is_recovered_from_a_perturbed_start(recovered) -> None:
    out, outcome = recovered
    start = outcome.start.values
    assert abs(start["gain_scale"] / TRUTH["gain_scale"] - 1) > 0.4  # really perturbed
    ident = dict(zip(outcome.space.names, outcome.identifiability.identifiable, strict=True))
    assert ident == {"gain_scale": True, "l0": True, "kc": False}
    kc = outcome.space.names.index("kc")
    assert math.isinf(outcome.identifiability.se[kc])  # no target sees Model 1's kc at all
    for name, truth in TRUTH.items():
        assert outcome.best.values[name] == pytest.approx(truth, rel=0.10), name
    assert outcome.best.objective < 0.05 * outcome.start.objective
    doc = json.loads((out / "calibration.json").read_text(encoding="utf-8"))
    by_name = {p["name"]: p for p in doc["parameters"]}
    assert by_name["kc"]["identifiable"] is False
    assert by_name["kc"]["se"] is None
    assert by_name["gain_scale"]["identifiable"] is True
    assert sum(t["met"] for t in doc["targets"]) >= 5


def test_the_page_the_json_and_the_calibrated_rig(recovered) -> None:
    out, outcome = recovered
    page = (out / "index.html").read_text(encoding="utf-8")
    for heading in ("Targets", "Table I as travel", "Parameters", "Which groups pull against "
                    "each other", "Refit without each group", "Figures"):
        assert heading in page
    assert page.count("data:image/png;base64,") == 4
    for name in ("targets", "parameters", "convergence", "refits"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 1000
    doc = json.loads((out / "calibration.json").read_text(encoding="utf-8"))
    assert [g["name"] for g in doc["groups"]] == ["Table I", "forces", "travel", "power"]
    assert all(len(t["interval"]) == 2 for t in doc["targets"])
    # start, CMA-ES, polish (J + 2 trials per iteration), J, 2 refits per group, bootstrap
    most = 1 + 28 + 2 * (3 + 2) + 3 + 2 * 4 + 3
    assert doc["evaluations"]["total"] == len(outcome.history) <= most
    rig_table = tomllib.loads((out / "calibrated.toml").read_text(encoding="utf-8"))["rig"]
    rig = RigParams.from_manifest(rig_table)  # a valid [rig] table for a manifest
    s = outcome.best.values["gain_scale"]
    assert rig.kr_nm_per_rad == pytest.approx(8.0 * s)
    assert rig.cmax_nms_per_rad == pytest.approx(5.0 * s)
    assert rig.trajectory.l0_rad == pytest.approx(outcome.best.values["l0"])
    rows = (out / "evaluations.csv").read_text(encoding="utf-8").splitlines()
    assert len(rows) == 1 + doc["evaluations"]["total"]


def test_cp_targets_compare_the_derived_constant_in_the_controllers_units(recovered) -> None:
    _, outcome = recovered
    rows = outcome.best.rows
    targets = [t for t in outcome.targets.targets if t.statistic == "cp"]
    s = outcome.best.gain_scale
    got = target_statistics(rows, targets, gain_scale=s)
    derived = rows[rows["profile"] == "peak_constant"]["damping_nms_per_rad"].to_numpy()
    np.testing.assert_allclose(got, derived / s)


class InterruptAfter(InProcess):
    """Runs chunks in this process, then fails the way Ctrl-C does after ``n`` of them."""

    def __init__(self, n: int) -> None:
        self.left = n

    def run(self, tasks):
        for item in super().run(tasks):
            if self.left == 0:
                raise KeyboardInterrupt
            self.left -= 1
            yield item


SMALL = {"budget": 14, "restarts": 1, "polish": 1, "bootstrap_replicates": 2, "progress": False}
"""A short calibration, for the tests that compare two runs of it."""


@pytest.fixture(scope="module")
def small_run(truth_file: Path, tmp_path_factory: pytest.TempPathFactory):
    """The short calibration run once in this process: the reference the resumed run and the
    Dask cluster's run are held to."""
    targets = parse_targets(truth_file.read_text(encoding="utf-8"), truth_file)
    out = tmp_path_factory.mktemp("small") / "here"
    return out, run_calibration(targets, parse_params(SPEC), SETTINGS, out,
                                executor=InProcess(), page=False, **SMALL)


@pytest.mark.slow
def test_an_interrupted_calibration_resumes_where_it_stopped(truth_file: Path, small_run,
                                                             tmp_path: Path) -> None:
    targets = parse_targets(truth_file.read_text(encoding="utf-8"), truth_file)
    kwargs = SMALL
    _, reference = small_run
    out = tmp_path / "C"
    with pytest.raises(KeyboardInterrupt):
        run_calibration(targets, parse_params(SPEC), SETTINGS, out, executor=InterruptAfter(9),
                        page=False, **kwargs)
    # the interrupted run's chunks wait in the hidden work folder; nothing is published yet
    assert len(list((out / ".rigtwin-work" / "results").glob("chunk-*.parquet"))) == 9
    assert not (out / "results").exists()
    resumed = run_calibration(targets, parse_params(SPEC), SETTINGS, out, executor=InProcess(),
                              **kwargs)
    assert resumed.cached == 9
    assert resumed.computed == reference.computed - 9
    assert resumed.best.values == reference.best.values
    np.testing.assert_array_equal(resumed.best.statistics, reference.best.statistics)
    again = run_calibration(targets, parse_params(SPEC), SETTINGS, out, executor=InProcess(),
                            **kwargs)
    assert again.computed == 0
    assert again.cached == len(again.history)


def test_the_command_line(truth_file: Path, tmp_path: Path,
                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    status = main(["calibrate", "--targets", str(truth_file), "--model", "paper",
                   "--paper-dt", "2e-3", "--collisions", "3", "--seed", "5", "--params",
                   "gain_scale=0.2:0.9:2", "--budget", "8", "--restarts", "1", "--bootstrap",
                   "2", "--workers", "1", "--quiet", "--out", str(out)])
    assert status == 0
    printed = capsys.readouterr().out
    assert "Table I: " in printed
    assert re.search(r"^Table I: \d+ of \d+ met \(bands ±", printed, re.M), printed
    assert (out / "index.html").is_file()
    bad = tmp_path / "bad.toml"
    bad.write_text('[[target]]\nstatistic = "median"\neta = 1\nvalue = 1\ntolerance = 1\n'
                   'source = "s"\n', encoding="utf-8")
    status = main(["calibrate", "--targets", str(bad), "--out", str(tmp_path / "no")])
    assert status == 2
    err = capsys.readouterr().err
    assert err.startswith("rigtwin: error: 1 problem(s) in the targets file")
    assert "unknown statistic 'median'" in err
    assert not (tmp_path / "no").exists()
    status = main(["calibrate", "--targets", str(truth_file), "--params", "l0=5:6",
                   "--out", str(tmp_path / "no")])
    assert status == 2
    assert "start (the base value 4.7) lies outside the bounds [5, 6]" in capsys.readouterr().err


@pytest.mark.slow
def test_the_twin_on_the_local_pool(tmp_path: Path) -> None:
    """The default model through the default 2-worker pool, on a small problem."""
    text = """
    [[target]]
    group = "Table I"
    statistic = "cp"
    eta = 1.0
    value = 1.6
    tolerance = 0.24
    source = "Table I"

    [[target]]
    group = "forces"
    statistic = "mean"
    quantity = "peak_force"
    profile = "peak_constant"
    eta = 1.0
    value = 16
    tolerance = 1.5
    source = "§VII-B"
    """
    path = tmp_path / "t.toml"
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    out = tmp_path / "C"
    status = main(["calibrate", "--targets", str(path), "--params", "kc=2e2:2e3:2e5",
                   "--collisions", "2", "--budget", "10", "--restarts", "2", "--bootstrap", "2",
                   "--quiet", "--out", str(out)])
    assert status == 0
    doc = json.loads((out / "calibration.json").read_text(encoding="utf-8"))
    assert doc["model"] == "twin"
    assert doc["settings"]["backend"] == "local pool (2 worker(s))"
    assert doc["objective"]["calibrated"] <= doc["objective"]["start"]
    assert len(doc["restarts"]) == 2


@pytest.mark.slow
def test_a_dask_cluster_gives_the_same_calibration(truth_file: Path, small_run,
                                                   tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    targets = parse_targets(truth_file.read_text(encoding="utf-8"), truth_file)
    kwargs = {**SMALL, "page": False}
    folder, here = small_run
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        executor = DaskCluster(cluster.scheduler_address)
        try:
            there = run_calibration(targets, parse_params(SPEC), SETTINGS, tmp_path / "there",
                                    executor=executor, **kwargs)
        finally:
            executor.close()
    assert there.best.values == here.best.values
    np.testing.assert_array_equal(there.bootstrap.statistics, here.bootstrap.statistics)
    assert sorted(p.name for p in (tmp_path / "there" / "results").iterdir()) == sorted(
        p.name for p in (folder / "results").iterdir())
