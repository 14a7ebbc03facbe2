"""Identification against a known plant: recovery, intervals, flags, non-convergence, outputs."""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rigtwin import twin
from rigtwin.pipeline.cli import main
from rigtwin.pipeline.errors import IdentifyError
from rigtwin.pipeline.fit.evaluator import Evaluator, start_pool
from rigtwin.pipeline.fit.identify import _confirm, _StartReplays, fit, identify
from rigtwin.pipeline.fit.parameters import parse_params
from rigtwin.pipeline.fit.problem import build_problem
from rigtwin.pipeline.storage.dataset import read_logs, write_log
from rigtwin.pipeline.storage.schema import LogMeta, content_key, table_from_signals
from rigtwin.twin.damping import make_profile
from rigtwin.twin.params import RigParams, Trajectory
from rigtwin.twin.signals import Signals
from tests.pipeline.emulated_logs import NOMINAL, PLANT, emulate_dataset, noisy


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two logs (η = 0 and 1), three strikes each, from the Model 2 ODE with the test plant
    (kr +15 %, cir +15 %, cie +25 % against the nominal values the fit starts from)."""
    dataset = tmp_path_factory.mktemp("campaign") / "dataset"
    emulate_dataset(dataset, model="physical", n_collisions=3, seed=4)
    return dataset


CONTACT_PLANT = replace(PLANT, contact_stiffness_n_per_m=2600.0, contact_damping_ns_per_m=7.0)
"""The test plant with a contact 30 % stiffer and 30 % less damped than nominal (2000, 10)."""


@pytest.fixture(scope="module")
def contact_campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """As ``campaign``, from :data:`CONTACT_PLANT`: a contact law the fit does not start from."""
    dataset = tmp_path_factory.mktemp("contact") / "dataset"
    emulate_dataset(dataset, model="physical", n_collisions=3, seed=6, plant=CONTACT_PLANT)
    return dataset


@pytest.fixture(scope="module")
def identified(campaign: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("identify")
    identify(campaign, out, holdout=0.34, workers=1)
    return {"out": out, "doc": json.loads((out / "identification.json").read_text())}


def test_recovers_the_plant_within_tolerance_and_intervals_cover_it(identified: dict) -> None:
    doc = identified["doc"]
    assert doc["converged"] is True
    assert doc["n_collisions"] == 4
    assert doc["n_holdout"] == 2
    p = doc["parameters"]
    for key, tol in (("kr_nm_per_rad", 0.03), ("cir_nms_per_rad", 0.10),
                     ("cie_nms_per_rad", 0.10)):
        truth = getattr(PLANT, key)
        entry = p[key]
        assert entry["initial"] == getattr(NOMINAL, key)
        assert entry["identifiable"] is True
        assert entry["value"] == pytest.approx(truth, rel=tol), key
        lo, hi = entry["ci95"]
        assert lo <= truth <= hi, (key, lo, hi)
    v = doc["validation"]
    assert v["n_collisions"] == 2
    assert v["nrmse"]["theta_r"]["after"]["mean"] < v["nrmse"]["theta_r"]["before"]["mean"]
    assert abs(v["peak_force_error_pct"]["after"]["mean"]) < 2.0


def test_outputs_toml_is_a_manifest_override_and_page_exists(identified: dict) -> None:
    out = identified["out"]
    rig = tomllib.loads((out / "identified.toml").read_text())["rig"]
    # [rig.variation] is the strikes' spread, read beside the rig by the manifest reader
    assert set(rig.pop("variation")) == {"contact_stiffness_rel_std", "friction_rel_std",
                                         "contact_offset_std_rad"}
    params = RigParams.from_manifest(rig)  # strict: only docs/logs.md keys
    assert params.kr_nm_per_rad == pytest.approx(identified["doc"]["parameters"]
                                                 ["kr_nm_per_rad"]["value"])
    page = (out / "index.html").read_text()
    assert "kr_nm_per_rad" in page
    assert "data:image/png;base64" in page
    for name in ("fit_trace.png", "fit_residuals.png", "fit_signals_1.png"):
        assert (out / "figures" / name).stat().st_size > 1000
    assert identified["doc"]["alignment"]
    assert len(identified["doc"]["trace"]) >= 2


def test_non_convergence_is_a_result(campaign: Path, tmp_path: Path) -> None:
    result = identify(campaign, tmp_path, holdout=0.0, workers=1, max_nfev=1, page=False)
    doc = json.loads((tmp_path / "identification.json").read_text())
    assert result.converged is False
    assert doc["converged"] is False
    assert math.isfinite(doc["cost"])
    assert doc["nfev"] == 1
    assert "iterations" in doc
    assert doc["status"] == 0


def test_parallel_workers_give_the_same_answer(campaign: Path) -> None:
    problem = build_problem(read_logs(campaign), holdout=0.0)
    one = fit(problem, workers=1, max_nfev=2)
    two = fit(problem, workers=2, max_nfev=2)
    for key in one.values:
        assert two.values[key] == pytest.approx(one.values[key], rel=1e-12)


def test_replays_started_when_the_solver_stops_confirm_what_replays_after_it_do(
        campaign: Path, tmp_path: Path) -> None:
    """With a pool, one candidate's PyBullet replays go to the workers as soon as its solver
    stops, beside the intervals and the page; the confirmation is the one made after them."""
    options = {"params": "kr,cir", "nuisance": "none", "structure": "viscous", "max_nfev": 3,
               "holdout": 0.34, "page": False}
    after = identify(campaign, tmp_path / "one", workers=1, **options)
    beside = identify(campaign, tmp_path / "two", workers=2, **options)
    assert beside.values == after.values
    assert beside.confirmation == after.confirmation
    assert beside.twin_runs == after.twin_runs


def test_a_refit_drops_the_replays_started_for_the_first_solve(campaign: Path) -> None:
    problem = build_problem(read_logs(campaign), holdout=0.34)
    pool = start_pool(2)
    try:
        ev = Evaluator(problem=problem, executor=pool, workers=2)
        seen: list[dict[str, float]] = []
        hook = _StartReplays(lambda _ev, vals: seen.append(vals))
        hook(ev, dict(problem.initial))
        first = hook.twin
        assert first is not None
        assert len(first.pending) == len(problem.logs)
        refit = {**problem.initial, "kr_nm_per_rad": 9.0}
        hook(ev, refit)
        assert not first.pending
        assert hook.twin is not first
        assert hook.twin is not None
        assert len(hook.twin.pending) == len(problem.logs)
        assert seen == [dict(problem.initial), refit]
        confirmed = _confirm(ev, refit, None, hook.twin)
        assert confirmed == _confirm(ev, refit, None)
        assert not hook.twin.pending
    finally:
        pool.shutdown(cancel_futures=True)


@pytest.mark.slow
def test_a_dask_cluster_gives_the_local_pools_result(campaign: Path, tmp_path: Path) -> None:
    """``rigtwin identify --cluster``: the shards on a real local Dask cluster (two worker
    processes) give exactly what the local pool of two gives."""
    distributed = pytest.importorskip("distributed")
    options = {"params": "kr,cir", "nuisance": "none", "structure": "viscous", "max_nfev": 3}
    local = identify(campaign, tmp_path / "local", workers=2, **options)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = identify(campaign, tmp_path / "dask", cluster=cluster.scheduler_address,
                          **options)
    assert remote.workers == local.workers == 2
    assert remote.values == local.values
    assert remote.confirmation == local.confirmation
    assert remote.confirmation["twin_runs"] == len(remote.problem.logs)
    doc = json.loads((tmp_path / "dask" / "identification.json").read_text())
    assert doc["parameters"] == json.loads(
        (tmp_path / "local" / "identification.json").read_text())["parameters"]


def test_an_unreachable_cluster_is_refused_by_name(campaign: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["identify", str(campaign), "--out", str(tmp_path / "o"), "--cluster",
                 "tcp://127.0.0.1:9", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "rigtwin: error: --cluster 'tcp://127.0.0.1:9': cannot reach a Dask scheduler" in err
    assert not (tmp_path / "o").exists()


def test_unobservable_cie_is_flagged_when_the_plate_never_moves(tmp_path: Path) -> None:
    """The plate held still, pressed into the robot (trajectory amplitude 0): the robot's
    response to the preload determines kr and cir, nothing determines cie. (θe as a bag
    records it, a float with 0.1 mrad noise: the plate's 1.3 mrad give under the preload is
    below one count of the 500-count encoder of a CSV log, where a constant reading would
    look like an infinitely damped plate.)"""
    held = Trajectory(l0_rad=-0.05, amplitude_rad=0.0, frequency_hz=1.0)
    plant, nominal = replace(PLANT, trajectory=held), replace(NOMINAL, trajectory=held)
    rng = np.random.default_rng(5)
    for eta in (0.0, 1.0):
        prof = make_profile("hyperbolic", eta=eta, params=plant)
        clean = twin.get_simulator("twin")(plant, prof, duration_s=0.8)
        sig = noisy(clean, rng)
        sig = Signals(**{**sig.columns(), "theta_e_rad": clean.theta_e_rad
                         + rng.normal(0.0, 1e-4, len(clean.t_s))})
        meta = LogMeta(source="hardware", campaign="held", log=f"held_{eta:g}",
                       profile="hyperbolic", eta=eta, damping_nms_per_rad=None,
                       params=nominal.as_flat_dict(), key=content_key("held", eta))
        write_log(tmp_path / "ds", meta, table_from_signals(sig, meta))
    result = fit(build_problem(read_logs(tmp_path / "ds"), holdout=0.0), workers=1)
    cie = result.parameters["cie_nms_per_rad"]
    assert cie["identifiable"] is False
    assert cie["ci95"] is None
    assert cie["value"] == NOMINAL.cie_nms_per_rad
    assert "wider than" in cie["reason"] or "do not depend" in cie["reason"]
    kr = result.parameters["kr_nm_per_rad"]
    assert kr["identifiable"] is True
    assert kr["value"] == pytest.approx(PLANT.kr_nm_per_rad, rel=0.03)


def test_bad_input_is_refused_by_name(campaign: Path, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(IdentifyError, match=r"unknown parameter 'kp'; known: cie"):
        parse_params("kr,kp")
    assert [s.short for s in parse_params("kr,contact_stiffness_n_per_m,kr")] == ["kr", "kc"]
    with pytest.raises(IdentifyError, match=r"--holdout 1.5: must be in \[0, 1\)"):
        build_problem(read_logs(campaign), holdout=1.5)
    with pytest.raises(IdentifyError, match=r"--logs: no hardware log nope"):
        build_problem(read_logs(campaign), logs=["nope"])
    twin_only = [r for r in read_logs(campaign) if r.meta.source == "twin"]
    with pytest.raises(IdentifyError, match=r"no hardware log"):
        build_problem(twin_only)
    assert main(["identify", str(campaign), "--out", str(tmp_path), "--params", "kq"]) == 2
    assert "rigtwin: error: --params: unknown parameter 'kq'" in capsys.readouterr().err


def test_default_fits_the_contact_as_nuisance_and_recovers_the_plant(
        contact_campaign: Path, tmp_path: Path) -> None:
    """The plant's contact is not the nominal one: the default command (``--params kr,cir,cie``,
    ``--nuisance kc,dc``) still recovers kr, cir, cie, with intervals covering the truth; the
    contact's kc, dc are reported under "nuisance", not "parameters"."""
    assert main(["identify", str(contact_campaign), "--out", str(tmp_path), "--holdout", "0",
                 "--workers", "1", "--quiet"]) == 0
    doc = json.loads((tmp_path / "identification.json").read_text())
    assert doc["converged"] is True
    assert set(doc["parameters"]) == {"kr_nm_per_rad", "cir_nms_per_rad", "cie_nms_per_rad"}
    assert set(doc["nuisance"]) == {"contact_stiffness_n_per_m", "contact_damping_ns_per_m"}
    for key, tol in (("kr_nm_per_rad", 0.03), ("cir_nms_per_rad", 0.10),
                     ("cie_nms_per_rad", 0.10)):
        truth = getattr(CONTACT_PLANT, key)
        entry = doc["parameters"][key]
        assert entry["identifiable"] is True
        assert entry["value"] == pytest.approx(truth, rel=tol), key
        lo, hi = entry["ci95"]
        assert lo <= truth <= hi, (key, lo, hi)
    kc = doc["nuisance"]["contact_stiffness_n_per_m"]
    assert kc["initial"] == NOMINAL.contact_stiffness_n_per_m
    assert set(kc) >= {"value", "ci95", "initial", "identifiable"}
    assert kc["value"] == pytest.approx(CONTACT_PLANT.contact_stiffness_n_per_m, rel=0.10)
    rig = tomllib.loads((tmp_path / "identified.toml").read_text())["rig"]
    assert rig["contact_stiffness_n_per_m"] == pytest.approx(kc["value"])
    page = (tmp_path / "index.html").read_text()
    assert "Nuisance parameters" in page
    assert "contact_damping_ns_per_m" in page


def test_holding_the_contact_at_nominal_biases_the_fit(contact_campaign: Path) -> None:
    """``--nuisance none`` on the same campaign: kr is bent to make up for the contact, and its
    interval does not cover the truth (what the default's nuisance fitting prevents)."""
    problem = build_problem(read_logs(contact_campaign), holdout=0.0, nuisance=())
    assert problem.nuisance == ()
    result = fit(problem, workers=1)
    assert result.nuisance == {}
    for key in ("kr_nm_per_rad", "cir_nms_per_rad"):  # here ≈ −24 % and −31 %
        entry, truth = result.parameters[key], getattr(CONTACT_PLANT, key)
        assert entry["value"] < 0.9 * truth, key
        assert not entry["ci95"][0] <= truth <= entry["ci95"][1], key
    assert any("peak forces" in w and "--nuisance kc,dc" in w for w in result.warnings)


def test_auto_compares_every_structure_and_keeps_viscous_on_a_viscous_plant(
        identified: dict) -> None:
    """The test plant has no gearhead friction and a continuous controller: ``auto`` fits every
    candidate, and the simplest, ``viscous``, is selected (no overfitting)."""
    doc = identified["doc"]
    assert doc["selected"] == "viscous"
    assert list(doc["structures"]) == ["viscous", "coulomb", "stribeck", "loop", "full"]
    for name, entry in doc["structures"].items():
        for e in entry["parameters"].values():
            assert {"value", "ci95", "identifiable"} <= set(e), name
        assert math.isfinite(entry["cost"])
        assert set(entry["held_out"]) >= {"nrmse_theta_r", "nrmse_force", "peak_force_error_pct"}
        assert set(entry["criterion"]) >= {"aic", "bic"}
    assert "robot_coulomb_nm" in doc["structures"]["coulomb"]["parameters"]
    loop = doc["structures"]["loop"]["loop"]
    assert loop["controller_delay_periods"] in range(4)
    assert loop["velocity_average_samples"] in range(1, 9)
    assert "bootstrap" in doc["selection"]["rule"]
    assert "within noise" in doc["selection"]["interval_rule"]
    for key, e in doc["parameters"].items():  # intervals across the structures within noise
        own = doc["structures"]["viscous"]["parameters"][key]["ci95"]
        assert e["ci95_within_structure"] == (pytest.approx(own) if own else None), key
        if e["identifiable"]:
            assert e["ci95"][0] <= own[0] <= own[1] <= e["ci95"][1], key
            assert e["ci95_structures"][0] == "viscous"
            assert set(e["ci95_structures"]) <= set(doc["selection"]["candidates"])
    assert doc["confirmed_by"] == "pybullet"
    twin_scores = doc["confirmation"]["held_out"]
    assert twin_scores["force"]["mean"] == pytest.approx(
        doc["validation"]["nrmse"]["force"]["after"]["mean"], rel=0.2)
    page = (identified["out"] / "index.html").read_text()
    assert "Model structure" in page
    assert "95 % CI (across structures)" in page
    assert "Confirmed by the PyBullet twin" in page
    assert (identified["out"] / "figures" / "fit_structures.png").stat().st_size > 1000


def test_bad_structure_is_refused_by_name(campaign: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["identify", str(campaign), "--out", str(tmp_path / "o"),
                 "--structure", "viscous,karnopp"]) == 2
    err = capsys.readouterr().err
    assert "rigtwin: error: --structure: unknown structure 'karnopp'" in err
    assert "use auto, all or a comma-separated list of viscous, coulomb, smooth, dahl, " in err
    assert "stribeck, loop, smooth_loop, full" in err
    assert not (tmp_path / "o").exists()


def test_one_named_structure_is_fitted_alone(campaign: Path, tmp_path: Path) -> None:
    result = identify(campaign, tmp_path, structure="coulomb", holdout=0.34, workers=1,
                      page=False)
    assert result.selected == "coulomb"
    assert list(result.structures) == ["coulomb"]
    rig = tomllib.loads((tmp_path / "identified.toml").read_text())["rig"]
    fc = result.parameters.get("robot_coulomb_nm") or result.structures["coulomb"][
        "parameters"]["robot_coulomb_nm"]
    if fc["identifiable"]:
        assert rig["robot_coulomb_nm"] == pytest.approx(fc["value"])
    else:  # a plant without Coulomb friction: reported, not a crash; nominal (off) kept
        assert "robot_coulomb_nm" not in rig
