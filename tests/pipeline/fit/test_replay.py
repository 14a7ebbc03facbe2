"""Replay: the twin driven by a recorded plate motion reproduces the recording."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import tomli_w

from rigtwin.pipeline.cli import main
from rigtwin.pipeline.errors import ReplayError
from rigtwin.pipeline.fit.replay import replay
from rigtwin.twin.variation import StrikeVariation
from tests.pipeline.emulated_logs import PLANT, emulate_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One log, three strikes, from the Model 2 ODE with the test plant and unseen per-strike
    contact offsets (ε, std 0.02 rad)."""
    path = tmp_path_factory.mktemp("replay") / "dataset"
    emulate_dataset(path, model="physical", conditions=(("hyperbolic", 1.0, None),),
                    n_collisions=3, seed=7,
                    variation=StrikeVariation(contact_stiffness_rel_std=0.0,
                                              friction_rel_std=0.0,
                                              contact_offset_std_rad=0.02, seed=8))
    return path


@pytest.fixture(scope="module")
def truth(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("truth") / "identified.toml"
    path.write_text(tomli_w.dumps({"rig": PLANT.to_manifest()}))
    return path


def test_replay_with_the_true_parameters_reproduces_the_force_peaks(
        dataset: Path, truth: Path, tmp_path: Path) -> None:
    result = replay(dataset, "logs/hyperbolic_eta1", tmp_path, params_file=truth)
    s = result.summary
    assert [row["collision"] for row in s["collisions"]] == [1, 2, 3]
    for row in s["collisions"]:
        assert abs(row["peak_force_error_pct"]) < 5.0, row
        assert abs(row["peak_displacement_error_pct"]) < 5.0, row
    assert s["nrmse"]["force"] < 0.03
    assert s["params"]["kr_nm_per_rad"] == PLANT.kr_nm_per_rad
    doc = json.loads((tmp_path / "replay.json").read_text())
    assert doc["alignment"]["contact_offset_rad"].keys() == {"1", "2", "3"}
    assert (tmp_path / "replay_overlay.png").stat().st_size > 1000
    assert (tmp_path / "replay_collision_1.png").stat().st_size > 1000


def test_nominal_parameters_miss_what_the_true_ones_hit(dataset: Path, tmp_path: Path) -> None:
    nominal = replay(dataset, "logs/hyperbolic_eta1", tmp_path, collision=2)
    assert nominal.summary["collision"] == 2
    assert nominal.summary["params_source"].startswith("the log's nominal")
    assert nominal.summary["nrmse"]["theta_r"] > 0.02  # kr, cir 15 % off


def test_cli_collision_with_video(dataset: Path, truth: Path, tmp_path: Path,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code = main(["replay", str(dataset), "--log", "hyperbolic_eta1", "--collision", "1",
                 "--params", str(truth), "--out", str(out), "--video"])
    assert code == 0
    doc = json.loads((out / "replay.json").read_text())
    video = out / doc["video"]
    assert video.suffix in (".gif", ".mp4")
    assert video.stat().st_size > 10_000
    assert "replay: wrote" in capsys.readouterr().out


def test_bad_input_names_the_log_collision_and_file(dataset: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ReplayError, match=r"no hardware log 'nope' \(--log\); hardware logs: "
                                          r"logs/hyperbolic_eta1"):
        replay(dataset, "nope", tmp_path)
    with pytest.raises(ReplayError, match=r"no complete collision 9 \(--collision\); complete "
                                          r"collisions: \[1, 2, 3\]"):
        replay(dataset, "logs/hyperbolic_eta1", tmp_path, collision=9)
    bad = tmp_path / "bad.toml"
    bad.write_text("[campaign]\nname = 'x'\n")
    assert main(["replay", str(dataset), "--log", "logs/hyperbolic_eta1", "--params", str(bad),
                 "--out", str(tmp_path / "replay")]) == 2
    assert "no [rig] table" in capsys.readouterr().err
