"""``rigtwin inspect``: what a log holds, and a proposed [channels] block that ingests the
shipped ros2_control campaign unchanged."""

from __future__ import annotations

import re
import shutil
import tomllib
from pathlib import Path

import pytest

from rigtwin.pipeline.cli import main
from rigtwin.pipeline.emulation.logwriters import (
    Recording,
    driver_typestore,
    motor_joint_topics,
    scalar_force_topic,
    write_bag,
)
from rigtwin.pipeline.ingest.batch import READERS, detect_reader, ingest
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest
from rigtwin.twin.params import RigParams

DATA = Path(__file__).resolve().parents[3] / "data"
CAMPAIGN = DATA / "ros2_control_campaign" / "campaign.toml"


def _ingest_pasted(root: Path, proposed: str, log: str) -> int:
    """Ingest ``log`` with ``inspect --toml``'s output pasted into a manifest, unchanged; the
    number of complete collisions."""
    (root / "campaign.toml").write_text('[campaign]\nname = "pasted"\n\n' + proposed
                                        + f'\n[[log]]\npath = "{log}"\nprofile = '
                                        '"hyperbolic"\neta = 1.0\n')
    (result,) = ingest(load_manifest(root / "campaign.toml"), root / "ds", progress=False)
    assert result.status == "written", result.problems
    return result.complete


def test_inspect_toml_ingests_the_ros2_control_example(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    bag = CAMPAIGN.parent / "logs" / "h_eta1"
    assert main(["inspect", str(bag)]) == 0
    report = capsys.readouterr().out
    assert "topic /joint_states  [sensor_msgs/msg/JointState]" in report
    assert re.search(r"joints: .*robot_pinion_joint", report)
    assert main(["inspect", str(bag), "--toml"]) == 0
    proposed = capsys.readouterr().out
    tables = tomllib.loads(proposed)["channels"]
    assert tables["robot"]["joint"] == "robot_pinion_joint"
    assert tables["environment"]["joint"] == "plate_pinion_joint"
    assert tables["load_cell"]["field"] == "wrench.force.z"
    assert tables["load_cell"]["scale"] == -1.0
    assert tables["load_cell"]["tare"] == "auto"
    assert "# guessed" in proposed
    shutil.copytree(bag, tmp_path / "logs" / "h_eta1")
    assert _ingest_pasted(tmp_path, proposed, "logs/h_eta1") == 4
    # the same table as the shipped manifest's mapping
    ingest(load_manifest(CAMPAIGN), tmp_path / "ds2", progress=False)
    ours = next(iter(read_logs(tmp_path / "ds"))).table
    theirs = next(r for r in read_logs(tmp_path / "ds2") if r.meta.log == "logs/h_eta1").table
    assert ours.equals(theirs)


def test_inspect_tdms_and_csv(capsys: pytest.CaptureFixture[str]) -> None:
    folder = CAMPAIGN.parent / "logs" / "cp_eta1"
    assert main(["inspect", str(folder / "daq.tdms"), "--toml"]) == 0
    tables = tomllib.loads(capsys.readouterr().out)["channels"]
    assert tables["load_cell"] == {"file": "daq.tdms", "group": "Load cell", "channel": "Force",
                                   "unit": "V", "scale": 1.0}
    assert main(["inspect", str(folder / "epos_robot.csv")]) == 0
    out = capsys.readouterr().out
    assert "delimiter ';'" in out
    assert "column 'Position [qc]'" in out


def test_inspect_bad_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(tmp_path / "nope.mcap")]) == 2
    assert "nope.mcap: no such file or folder" in capsys.readouterr().err


def test_shipped_ros2_control_campaign(tmp_path: Path) -> None:
    """Small, made by code, and every log lands with the mapping the manifest states."""
    size = sum(p.stat().st_size for p in CAMPAIGN.parent.rglob("*") if p.is_file())
    assert size < 8e6
    manifest = load_manifest(CAMPAIGN)
    forms = {detect_reader(manifest.log_path(e), manifest.channels_for(e)).form
             for e in manifest.logs}
    assert forms == {"rosbag2", "files"}
    assert "files" in READERS
    split = manifest.log_path(manifest.logs[1])
    assert len(list(split.glob("*.mcap"))) == 2
    results = ingest(manifest, tmp_path / "ds", progress=False)
    assert [r.status for r in results] == ["written"] * 3, [r.problems for r in results]
    assert all(r.complete == 4 for r in results)
    daq = next(r for r in results if r.entry.path == "logs/cp_eta1")
    assert daq.clock_offset_s is not None
    assert daq.channels["load_cell"]["unit"] == "V"


@pytest.mark.slow
def test_report_shows_the_channel_mapping(tmp_path: Path) -> None:
    """The HTML report's data section lists the mapping ingest applied to each log."""
    manifest = load_manifest(CAMPAIGN)
    ingest(manifest, tmp_path / "ds", progress=False)
    assert main(["report", str(tmp_path / "ds"), "--out", str(tmp_path / "report"),
                 "--bootstrap", "0", "--no-figures", "--quiet"]) == 0
    page = (tmp_path / "report" / "index.html").read_text(encoding="utf-8")
    assert "<h3>Channel mapping</h3>" in page
    assert "<code>/force_torque_sensor_broadcaster/wrench</code>" in page
    assert "wrench.force.z" in page
    assert "<code>daq.tdms</code>" in page


@pytest.mark.parametrize("style", ["epos", "canopen"])
def test_inspect_proposes_motor_units_from_the_counters(
        style: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        recording: Recording) -> None:
    """Whole counts (a ROS 1 EPOS driver) and counts/1000 (ros2_canopen) are proposed as qc;
    the EPOS proposal, cell sign included, ingests as it is."""
    ros1 = style == "epos"
    ts = driver_typestore(ros1)
    name = "x.bag" if ros1 else "x.mcap"
    write_bag(tmp_path / name, [
        *motor_joint_topics(ts, recording, RigParams(), style=style, ros1=ros1),
        scalar_force_topic(ts, recording, per_newton=-1.0)], form="ros1" if ros1 else "mcap",
        ts=ts)
    assert main(["inspect", str(tmp_path / name), "--toml"]) == 0
    proposed = capsys.readouterr().out
    tables = tomllib.loads(proposed)["channels"]
    assert tables["robot"]["topic"] == "/robot_drive/joint_states"
    assert tables["environment"]["topic"] == "/plate_drive/joint_states"
    assert tables["robot"]["position_unit"] == "qc"
    assert tables["load_cell"]["scale"] == -1.0
    if not ros1:
        assert tables["robot"]["position_scale"] == 1000.0
        return
    assert tables["robot"]["effort_unit"] == "mA"
    assert _ingest_pasted(tmp_path, proposed, name) == 3
