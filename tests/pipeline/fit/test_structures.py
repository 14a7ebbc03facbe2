"""Structure selection against a known plant with gearhead friction and the EPOS loop, the truth
hidden from the fit (the logs carry the nominal, friction-free parameters)."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from dataclasses import replace
from pathlib import Path

import pytest

from rigtwin.pipeline.cli import main
from rigtwin.pipeline.fit.identify import identify
from rigtwin.pipeline.fit.parameters import PARAMETERS
from rigtwin.pipeline.fit.structures import STRUCTURES, across_structures, parse_structures
from rigtwin.pipeline.storage.dataset import read_logs, write_log
from rigtwin.pipeline.storage.schema import content_key, table_from_signals
from tests.pipeline.emulated_logs import PLANT, emulate_dataset

FRICTION_PLANT = replace(PLANT, robot_coulomb_nm=0.05, controller_period_s=1e-3,
                         controller_delay_periods=2, velocity_average_samples=4)
"""The test plant with Coulomb friction in the robot's gearhead (0.05 N·m at the pinion) and the
sampled EPOS loop (1 kHz, two periods' delay, velocity averaged over four samples)."""


@pytest.fixture(scope="module")
def friction_fit(tmp_path_factory: pytest.TempPathFactory) -> dict:
    root = tmp_path_factory.mktemp("friction")
    emulate_dataset(root / "dataset", model="physical", n_collisions=4, seed=5,
                    plant=FRICTION_PLANT)
    identify(root / "dataset", root / "out", holdout=0.25, workers=1, page=False)
    return json.loads((root / "out" / "identification.json").read_text())


def test_auto_selects_friction_and_recovers_the_plant(friction_fit: dict) -> None:
    doc = friction_fit
    assert doc["selected"] != "viscous"
    assert doc["structures"][doc["selected"]]["parameters"]["robot_coulomb_nm"]["identifiable"]
    p = doc["parameters"]
    for key, tol in (("kr_nm_per_rad", 0.05), ("cir_nms_per_rad", 0.10),
                     ("cie_nms_per_rad", 0.10), ("robot_coulomb_nm", 0.20)):
        truth = getattr(FRICTION_PLANT, key)
        assert p[key]["value"] == pytest.approx(truth, rel=tol), key
        lo, hi = p[key]["ci95"]
        assert lo <= truth <= hi, (key, lo, hi, truth)


def _entry(value: float, half: float | None) -> dict:
    return {"value": value, "ci95": None if half is None else [value - half, value + half],
            "identifiable": half is not None}


def test_intervals_across_structures_span_every_candidate_within_noise() -> None:
    """Hand-made candidates: ``coulomb`` selected; ``full`` (the best) and ``loop`` within noise,
    ``viscous`` not. kr's interval is the hull of coulomb's, loop's and full's; viscous's far
    kr does not widen it; fc is widened by full only (loop has none, stribeck is not within
    noise); a parameter full cannot identify is not widened by it, one coulomb cannot identify
    stays without an interval."""
    parameters = {
        "viscous": {"kr": _entry(9.5, 0.01)},
        "coulomb": {"kr": _entry(8.8, 0.1), "fc": _entry(0.043, 0.001),
                    "cir": _entry(0.02, 0.001), "kc": _entry(1.0e5, None)},
        "stribeck": {"kr": _entry(8.7, 0.1), "fc": _entry(0.030, 0.001)},
        "loop": {"kr": _entry(8.5, 0.05), "cir": _entry(0.03, None)},
        "full": {"kr": _entry(8.6, 0.2), "fc": _entry(0.040, 0.002),
                 "cir": _entry(0.025, None), "kc": _entry(2.0e5, 1.0e4)},
    }
    out = across_structures("coulomb", parameters, ["coulomb", "loop", "full"])
    assert out["kr"]["ci95"] == pytest.approx([8.4, 8.9])
    assert out["kr"]["ci95_within_structure"] == pytest.approx([8.7, 8.9])
    assert out["kr"]["ci95_structures"] == ["coulomb", "loop", "full"]
    assert out["kr"]["value"] == 8.8
    assert out["fc"]["ci95"] == pytest.approx([0.038, 0.044])
    assert out["fc"]["ci95_structures"] == ["coulomb", "full"]
    assert out["cir"]["ci95"] == pytest.approx([0.019, 0.021])
    assert out["kc"]["ci95"] is None
    assert out["kc"]["ci95_within_structure"] is None
    assert out["kc"]["identifiable"] is False
    assert parameters["coulomb"]["kr"]["ci95"] == pytest.approx([8.7, 8.9])  # not modified


def test_a_parameter_the_structures_disagree_on_beyond_the_rule_is_not_identifiable() -> None:
    """The ±50 % rule applies to the widened interval: coulomb's fc (0.04 ± 0.001) within
    noise of stribeck's 0.001 is not identified, and says which structures disagree; kr, on
    which they agree to 2 %, keeps its widened interval."""
    specs = {s.key: s for s in (PARAMETERS["kr"], PARAMETERS["fc"])}
    parameters = {
        "coulomb": {"kr_nm_per_rad": _entry(8.8, 0.1),
                    "robot_coulomb_nm": _entry(0.04, 0.001)},
        "stribeck": {"kr_nm_per_rad": _entry(8.7, 0.1),
                     "robot_coulomb_nm": _entry(0.001, 0.0002)},
    }
    out = across_structures("coulomb", parameters, ["coulomb", "stribeck"], specs)
    assert out["kr_nm_per_rad"]["ci95"] == pytest.approx([8.6, 8.9])
    assert out["kr_nm_per_rad"]["identifiable"] is True
    fc = out["robot_coulomb_nm"]
    assert fc["ci95"] is None
    assert fc["identifiable"] is False
    assert fc["ci95_within_structure"] == pytest.approx([0.039, 0.041])
    assert "coulomb, stribeck" in fc["reason"]
    assert "wider than ±50% of its value" in fc["reason"]
    # without the specs (the rule's inputs) nothing is flagged: the old behaviour
    assert across_structures("coulomb", parameters, ["coulomb", "stribeck"])[
        "robot_coulomb_nm"]["identifiable"] is True


def test_a_candidate_within_noise_too_vague_on_a_parameter_leaves_it_not_identifiable() -> None:
    """``coulomb`` identifies the Coulomb level; ``full``, within noise of it, fits the level
    too but measured an interval wider than the rule allows (its loop trades off against it):
    the level is not identifiable across the structures, and the reason names ``full``. A
    candidate whose column is negligible (no standard error) says nothing of the sort; ``kr``,
    which both identify, keeps its hull."""
    specs = {s.key: s for s in (PARAMETERS["kr"], PARAMETERS["fc"])}
    vague = {"value": 0.054, "ci95": None, "identifiable": False, "std_error": 0.022,
             "reason": "95 % interval ±0.0433 N·m is wider than ±50% of its value"}
    parameters = {
        "coulomb": {"kr_nm_per_rad": _entry(7.72, 0.15),
                    "robot_coulomb_nm": _entry(0.054, 0.003)},
        "full": {"kr_nm_per_rad": _entry(7.69, 0.39), "robot_coulomb_nm": vague},
    }
    out = across_structures("coulomb", parameters, ["coulomb", "full"], specs)
    assert out["kr_nm_per_rad"]["ci95"] == pytest.approx([7.30, 8.08])
    fc = out["robot_coulomb_nm"]
    assert fc["identifiable"] is False
    assert fc["ci95"] is None
    assert fc["ci95_within_structure"] == pytest.approx([0.051, 0.057])
    assert "full cannot identify it" in fc["reason"]
    assert "±0.0433 N·m" in fc["reason"]
    unseen = {**vague, "std_error": None,
              "reason": "the residuals do not depend on it (zero Jacobian column)"}
    parameters["full"]["robot_coulomb_nm"] = unseen
    out = across_structures("coulomb", parameters, ["coulomb", "full"], specs)
    assert out["robot_coulomb_nm"]["identifiable"] is True
    assert out["robot_coulomb_nm"]["ci95"] == pytest.approx([0.051, 0.057])


def test_the_selected_structure_beats_the_nominal_model_on_held_out_collisions(
        friction_fit: dict) -> None:
    v = friction_fit["validation"]
    for name in ("theta_r", "force"):
        assert v["nrmse"][name]["after"]["mean"] < v["nrmse"][name]["before"]["mean"], name
    pk = v["peak_force_error_pct"]
    assert pk["after"]["mean_abs"] < pk["before"]["mean_abs"]
    viscous = friction_fit["structures"]["viscous"]["held_out"]
    selected = friction_fit["structures"][friction_fit["selected"]]["held_out"]
    assert selected["score"] < viscous["score"]


def test_loop_structures_fit_the_load_cell_delay_the_alignment_gave_to_the_loop(
        friction_fit: dict) -> None:
    """The plant's load cell has no delay; the alignment's estimate (Model 2's continuous
    controller) takes up the EPOS loop's lag instead. A loop structure fits one delay for every
    log; with the plant's friction too (``full``) it finds the load cell's own: none."""
    assert "load_cell_delay_s" in friction_fit["structures"]["loop"]["parameters"]
    delay = friction_fit["structures"]["full"]["parameters"]["load_cell_delay_s"]
    assert abs(delay["value"]) < 5e-4, delay
    assert "load_cell_delay_s" not in friction_fit["structures"]["coulomb"]["parameters"]


@pytest.mark.parametrize(("key", "value", "message"), [
    ("robot_coulomb_nm", -0.1, "robot_coulomb_nm = -0.1 must be a finite friction torque >= 0"),
    ("controller_delay_periods", 1.5, "controller_delay_periods"),
])
def test_bad_actuator_keys_in_a_log_are_refused_by_name(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], key: str, value: float,
        message: str) -> None:
    """A log whose recorded ``[rig]`` has negative friction or a fractional loop delay: a clear
    ``rigtwin: error:`` naming the log and the key, exit 2, nothing written."""
    emulate_dataset(tmp_path / "good", model="physical", n_collisions=2, seed=3,
                    conditions=(("hyperbolic", 0.0, None),))
    (record,) = read_logs(tmp_path / "good")
    params = {**record.meta.params, key: value, "controller_period_s": 1e-3}
    meta = replace(record.meta, params=params, key=content_key("bad", key))
    write_log(tmp_path / "bad", meta, table_from_signals(record.signals(), meta))
    out = tmp_path / "out"
    assert main(["identify", str(tmp_path / "bad"), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rigtwin: error:")
    assert message in err
    assert not out.exists()


def test_residuals_are_split_by_phase_and_the_missing_friction_is_named(
        friction_fit: dict) -> None:
    viscous = friction_fit["structures"]["viscous"]["diagnostics"]
    assert set(viscous["phases"]) == {"approach", "contact", "rebound", "rest"}
    assert viscous["phases"]["contact"]["n_samples"] > 0
    assert viscous["phases"]["contact"]["force"]["rms"] > 0
    selected = friction_fit["structures"][friction_fit["selected"]]["diagnostics"]
    assert not any("static friction" in n for n in selected["notes"])


UNSEEN_PLANT = ("kr_nm_per_rad=0.94", "cir_nms_per_rad=1.12", "cie_nms_per_rad=0.88",
                "contact_stiffness_n_per_m=1.15", "contact_damping_ns_per_m=0.9",
                "robot_coulomb_nm=0.05", "environment_coulomb_nm=0",
                "controller_delay_periods=2")
"""A plant unlike the shipped campaign's (data/campaign/TRUTH.toml): other factors against the
nominal parameters, other gearhead friction, two periods' loop delay. The plate drive has no
Coulomb friction: no candidate structure fits one, and ``cie`` takes it up (with 0.15 N·m, 0.367
[0.356, 0.378] against a true 0.352 on this campaign)."""


def _campaign_identified(root: Path, seed: int, plant: tuple[str, ...]) -> tuple[dict, dict]:
    """``data/make_campaign.py`` (one η, three logs: CSV with its DAQ clock offset, rosbag2,
    ROS 1; ten strikes each, strike-to-strike variation on), then ``rigtwin ingest`` and
    ``rigtwin identify`` with their defaults. Returns the truth and identification.json."""
    script = Path(__file__).resolve().parents[3] / "data" / "make_campaign.py"
    subprocess.run([sys.executable, str(script), "--out", str(root / "campaign"),
                    "--collisions", "10", "--seed", str(seed), "--etas", "0.5",
                    *(a for p in plant for a in ("--plant", p))],
                   check=True, capture_output=True)
    assert main(["ingest", str(root / "campaign" / "campaign.toml"), "--dataset",
                 str(root / "dataset"), "--quiet"]) == 0
    assert main(["identify", str(root / "dataset"), "--out", str(root / "out"),
                 "--quiet"]) == 0
    truth = tomllib.loads((root / "campaign" / "TRUTH.toml").read_text())
    return truth, json.loads((root / "out" / "identification.json").read_text())


@pytest.mark.slow
def test_identify_recovers_an_unseen_campaign_with_friction_and_the_loop(
        tmp_path: Path) -> None:
    """Recovered within tolerance with intervals that cover the truth, or said to be beyond
    the twin (``adequacy``) with intervals that still cover it. The gearhead's Coulomb level is
    either identified (within 20 %, covered) or flagged not identifiable with the reason: which
    of the two depends on whether ``coulomb`` is within noise of the best, a verdict that this
    small campaign leaves close (on one machine within, on another just outside)."""
    truth, doc = _campaign_identified(tmp_path, 31, UNSEEN_PLANT)
    assert truth["log"][0]["daq_clock_offset_s"] != 0
    plant, p = truth["plant"], doc["parameters"]
    assert doc["selected"] != "viscous"
    adequate = doc["adequacy"]["adequate"]
    for key, tol in (("kr_nm_per_rad", 0.05), ("cir_nms_per_rad", 0.10),
                     ("cie_nms_per_rad", 0.10), ("robot_coulomb_nm", 0.20)):
        if key == "robot_coulomb_nm" and not p[key]["identifiable"]:
            assert p[key]["reason"], p[key]
            continue
        if adequate:
            assert p[key]["value"] == pytest.approx(plant[key], rel=tol), key
        lo, hi = p[key]["ci95"]
        assert lo <= plant[key] <= hi, (key, lo, hi, plant[key])
    v = doc["validation"]
    for name in ("theta_r", "force"):
        assert v["nrmse"][name]["after"]["mean"] < v["nrmse"][name]["before"]["mean"], name
    pk = v["peak_force_error_pct"]
    assert pk["after"]["mean_abs"] < pk["before"]["mean_abs"]


@pytest.mark.slow
def test_identify_selects_viscous_on_an_unseen_campaign_without_friction_or_the_loop(
        tmp_path: Path) -> None:
    """The same campaign's plant without gearhead or plate friction and with a continuous
    controller (Model 2 as the paper has it): ``auto`` keeps the paper's structure."""
    off = ("robot_coulomb_nm=0", "environment_coulomb_nm=0", "controller_period_s=none",
           "controller_delay_periods=0", "velocity_average_samples=1",
           "robot_torque_limit_nm=none")
    plant = tuple(p for p in UNSEEN_PLANT if p.split("=")[0] not in {
        o.split("=")[0] for o in off}) + off
    truth, doc = _campaign_identified(tmp_path, 47, plant)
    assert "controller_period_s" not in truth["plant"]
    assert truth["plant"]["robot_coulomb_nm"] == 0
    assert doc["selected"] == "viscous"


SMOOTH_PLANT = replace(PLANT, robot_coulomb_nm=0.05, robot_friction_width_rad_s=0.02,
                       environment_coulomb_nm=0.3, environment_friction_width_rad_s=0.05)
"""The test plant with smooth friction on both joints: the gearhead's Coulomb level reached
through ``tanh(ω/0.02 rad/s)``, the plate drive's 0.3 N·m through ``tanh(ω/0.05 rad/s)``."""


@pytest.fixture(scope="module")
def smooth_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("smooth")
    emulate_dataset(root / "dataset", n_collisions=5, seed=9, plant=SMOOTH_PLANT,
                    conditions=(("hyperbolic", 0.0, None), ("hyperbolic", 1.0, None),
                                ("peak_constant", 0.0, 0.3)))
    return root / "dataset"


@pytest.mark.slow
def test_the_smooth_structure_recovers_smooth_friction_on_both_joints(
        smooth_dataset: Path, tmp_path: Path) -> None:
    """``--structure smooth`` fits the gearhead's level and width and the plate drive's level
    beside ``cie`` (the logs carry the nominal, friction-free parameters), and the PyBullet
    twin confirms it."""
    identify(smooth_dataset, tmp_path / "out", holdout=0.25, workers=1, page=False,
             structure="smooth")
    doc = json.loads((tmp_path / "out" / "identification.json").read_text())
    assert doc["selected"] == "smooth"
    p = doc["parameters"]
    for key, tol in (("kr_nm_per_rad", 0.05), ("cir_nms_per_rad", 0.10),
                     ("cie_nms_per_rad", 0.10), ("robot_coulomb_nm", 0.20),
                     ("environment_coulomb_nm", 0.30), ("robot_friction_width_rad_s", 0.5)):
        truth = getattr(SMOOTH_PLANT, key)
        assert p[key]["identifiable"], key
        assert p[key]["value"] == pytest.approx(truth, rel=tol), key
    assert doc["confirmed_by"] == "pybullet"
    fit_peak = doc["validation"]["peak_force_error_pct"]["after"]["mean_abs"]
    twin_peak = doc["confirmation"]["held_out"]["peak_force_error_pct"]["mean_abs"]
    assert twin_peak == pytest.approx(fit_peak, abs=0.5)  # percentage points
    identified = tomllib.loads((tmp_path / "out" / "identified.toml").read_text())["rig"]
    assert identified["robot_friction_width_rad_s"] == pytest.approx(
        p["robot_friction_width_rad_s"]["value"])
    assert identified["environment_coulomb_nm"] == pytest.approx(
        p["environment_coulomb_nm"]["value"])


@pytest.mark.slow
def test_the_dahl_structure_is_fitted_and_confirmed(smooth_dataset: Path,
                                                    tmp_path: Path) -> None:
    """``--structure dahl``: the pre-sliding law's fit runs on the batch, is replayed by the
    PyBullet twin, and its bristle stiffness is reported (identifiable or held, with a
    reason)."""
    identify(smooth_dataset, tmp_path / "out", holdout=0.25, workers=1, page=False,
             structure="dahl")
    doc = json.loads((tmp_path / "out" / "identification.json").read_text())
    assert doc["selected"] == "dahl"
    s0 = doc["structures"]["dahl"]["parameters"]["robot_bristle_stiffness_nm_per_rad"]
    assert s0["identifiable"] or "reason" in s0
    assert 1.0 <= s0["value"] <= 1e4
    assert doc["parameters"]["kr_nm_per_rad"]["value"] == pytest.approx(
        SMOOTH_PLANT.kr_nm_per_rad, rel=0.10)
    assert doc["confirmed_by"] == "pybullet"
    assert doc["confirmation"]["twin_runs"] > 0


def test_auto_all_and_names_choose_from_the_registry() -> None:
    """``auto`` is the candidates marked for it, ``all`` every one, in the registry's order;
    every friction parameter a candidate names is a fitted parameter with a key."""
    assert [s.name for s in parse_structures("auto")] == [
        "viscous", "coulomb", "stribeck", "loop", "full"]
    assert [s.name for s in parse_structures("all")] == list(STRUCTURES)
    assert [s.name for s in parse_structures("smooth_loop,dahl")] == ["dahl", "smooth_loop"]
    for st in STRUCTURES.values():
        assert all(spec.key for spec in st.specs), st.name
    assert [s.key for s in STRUCTURES["smooth"].specs] == [
        "robot_coulomb_nm", "robot_friction_width_rad_s", "environment_coulomb_nm"]
    assert [s.key for s in STRUCTURES["dahl"].specs] == [
        "robot_coulomb_nm", "robot_bristle_stiffness_nm_per_rad", "environment_coulomb_nm"]
