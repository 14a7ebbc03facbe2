"""``rigtwin inspect`` on recordings as they come: unrelated topics (``/rosout``, a type with no
definition), folder logs, a camera-sized topic; its proposals pasted into a manifest ingest to
the metrics of the original recording."""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import get_types_from_msg

from rigtwin.pipeline.api import load
from rigtwin.pipeline.cli import main
from rigtwin.pipeline.emulation.logwriters import (
    Recording,
    TopicMessages,
    driver_typestore,
    ros2_control_topics,
    write_bag,
    write_rosbag2,
)
from rigtwin.pipeline.ingest.batch import ingest
from rigtwin.pipeline.storage.manifest import load_manifest

METRICS = ["peak_force_n", "peak_displacement_rad", "peak_velocity_rad_s", "rms_power_w"]
DYNAMIC = "control_msgs/msg/DynamicJointState"
DYNAMIC_MSG = "std_msgs/Header header\nstring[] joint_names\n"
DATA = Path(__file__).resolve().parents[3] / "data"


def _extra_topics(ts: object, n: int) -> list[TopicMessages]:
    """``/rosout`` (a time stamp and a scalar ``string name``) and ros2_control's
    ``/dynamic_joint_states``, whose type the reader has no definition of."""
    types = ts.types  # type: ignore[attr-defined]
    log, stamp = types["rcl_interfaces/msg/Log"], types["builtin_interfaces/msg/Time"]
    header, dyn = types["std_msgs/msg/Header"], types[DYNAMIC]
    t = 1000_000_000_000 + np.arange(n, dtype=np.int64) * 7_000_000
    rosout = [log(stamp=stamp(sec=int(k // 10**9), nanosec=int(k % 10**9)), level=20,
                  name="robot", msg="tick", file="x.cpp", function="f", line=1) for k in t]
    dynamic = [dyn(header=header(stamp=stamp(sec=int(k // 10**9), nanosec=int(k % 10**9)),
                                 frame_id=""), joint_names=["a", "b"]) for k in t]
    return [TopicMessages(topic="/rosout", msgtype="rcl_interfaces/msg/Log", receive_ns=t,
                          messages=rosout),
            TopicMessages(topic="/dynamic_joint_states", msgtype=DYNAMIC, receive_ns=t,
                          messages=dynamic)]


@pytest.fixture
def busy_bag(tmp_path: Path, recording: Recording) -> Path:
    """ros2_control's topics beside /rosout and /dynamic_joint_states, in a sqlite3 bag whose
    definitions (storage before version 4) are absent: the reader's defaults know every type
    but DynamicJointState."""
    ts = driver_typestore(False)
    ts.register(get_types_from_msg(DYNAMIC_MSG, DYNAMIC))
    topics = [*ros2_control_topics(ts, recording), *_extra_topics(ts, 400)]
    return write_bag(tmp_path / "logs" / "busy", topics, form="rosbag2-sqlite3", ts=ts,
                     definitions=False)


def _metrics(dataset: Path) -> dict[str, np.ndarray]:
    trials = load(dataset, trials=True)
    return {m: trials[m].to_numpy() for m in METRICS}


def test_inspect_busy_bag_proposes_the_rig_and_ingests_to_the_original(
        busy_bag: Path, tmp_path: Path, campaign: Callable[..., Path], recording: Recording,
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(busy_bag)]) == 0
    out = capsys.readouterr().out
    assert "topic /dynamic_joint_states  cannot be read: the bag carries no definition of " \
           f"{DYNAMIC}" in out
    assert "name: 'robot'" in out            # a scalar string: a name, not joints r, o, b, ...
    assert "joints: r, o" not in out
    assert "checked: the proposal ingests this log: 3 collisions" in out
    assert main(["inspect", str(busy_bag), "--toml"]) == 0
    proposed = capsys.readouterr().out
    tables = tomllib.loads(proposed)["channels"]
    assert tables["load_cell"]["topic"] == "/force_torque_sensor_broadcaster/wrench"
    assert tables["load_cell"]["field"] == "wrench.force.z"   # never /rosout's stamp.nanosec
    assert tables["robot"]["position_unit"] == "rad"          # float radians are not counts
    (tmp_path / "pasted.toml").write_text('[campaign]\nname = "pasted"\n\n' + proposed
                                          + '\n[[log]]\npath = "logs/busy"\nprofile = '
                                          '"hyperbolic"\neta = 1.0\n')
    (result,) = ingest(load_manifest(tmp_path / "pasted.toml"), tmp_path / "ds", progress=False)
    assert result.status == "written", result.problems
    assert result.flags == []
    write_rosbag2(tmp_path / "logs" / "ref", recording)
    (ref,) = ingest(load_manifest(campaign(["logs/ref"])), tmp_path / "ref_ds", progress=False)
    assert ref.status == "written"
    ours, theirs = _metrics(tmp_path / "ds"), _metrics(tmp_path / "ref_ds")
    for m in METRICS:
        scale = float(np.abs(theirs[m]).max())
        # the ros2_control topic samples the plate at the robot's times: same recording
        np.testing.assert_allclose(ours[m], theirs[m], rtol=0, atol=1e-6 * scale)


def test_inspect_a_folder_log_reads_file_by_file(capsys: pytest.CaptureFixture[str]) -> None:
    folder = DATA / "ros2_control_campaign" / "logs" / "cp_eta1"
    assert main(["inspect", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "folder cp_eta1: 3 files, read one by one" in out
    assert '# position_unit = "qc"  # its column name says so' in out
    assert '# velocity_unit = "rpm"  # its column name says so' in out
    assert '# effort_unit = "mA"  # its column name says so' in out
    assert 'unit = "V"' in out


def test_inspect_a_csv_trio_folder(tmp_path: Path, recording: Recording,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    from rigtwin.pipeline.emulation.logwriters import write_csv_trio
    from rigtwin.twin.params import RigParams

    write_csv_trio(tmp_path / "trio", recording, RigParams())
    assert main(["inspect", str(tmp_path / "trio")]) == 0
    out = capsys.readouterr().out
    assert "CSV robot.csv" in out
    assert "CSV load_cell.csv" in out
    assert '# position_unit = "qc"  # its column name says so' in out


def test_inspect_quoted_csv_headers(tmp_path: Path, recording: Recording,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    import pandas as pd

    robot = recording.robot
    assert robot is not None
    frame = pd.DataFrame({"Time [ms]": robot.t_s * 1e3, "Position [qc]": np.round(
        robot.theta_rad * 1000).astype(int), "Velocity [rpm]": robot.omega_rad_s,
        "Current [mA]": np.zeros(len(robot.t_s))})
    frame.to_csv(tmp_path / "epos.csv", index=False, quoting=1)  # QUOTE_ALL
    assert main(["inspect", str(tmp_path / "epos.csv")]) == 0
    out = capsys.readouterr().out
    assert "column 'Position [qc]'" in out
    assert '# position_column = "Position [qc]"' in out


def test_a_proposal_that_ingests_implausibly_carries_a_warning(
        tmp_path: Path, recording: Recording, capsys: pytest.CaptureFixture[str]) -> None:
    """JointStates in degrees look like SI radians to any guess; the check by ingesting the
    proposal finds a motion the trajectory cannot produce and says so above the tables."""
    from dataclasses import replace

    deg = {name: replace(s, theta_rad=np.degrees(s.theta_rad),
                         omega_rad_s=np.degrees(s.omega_rad_s))
           for name, s in (("robot", recording.robot), ("environment", recording.environment))}
    write_rosbag2(tmp_path / "deg", replace(recording, **deg))
    assert main(["inspect", str(tmp_path / "deg"), "--toml"]) == 0
    proposed = capsys.readouterr().out
    warning = next(line for line in proposed.splitlines() if line.startswith("# WARNING"))
    assert "the proposal, ingested on this log, is refused" in warning
    assert "far more than the manifest's trajectory allows" in warning
    assert "position_unit" in warning
    tomllib.loads(proposed)  # still valid TOML: the warning is a comment


def test_folder_proposals_pasted_ingest_to_the_shipped_metrics(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The EPOS CSV + TDMS folder: inspect's commented file-channel keys, uncommented under the
    signal each file is, and its TDMS table (with the cell's calibration, which no file
    states) ingest to the metrics of the shipped manifest's mapping."""
    import re
    import shutil

    campaign_dir = DATA / "ros2_control_campaign"
    folder = campaign_dir / "logs" / "cp_eta1"
    assert main(["inspect", str(folder), "--toml"]) == 0
    proposed = capsys.readouterr().out
    blocks: dict[str, list[str]] = {}
    current = None
    for line in proposed.splitlines():
        found = re.match(r"# (\S+\.csv): as \[channels", line)
        if found:
            current = found.group(1)
            blocks[current] = []
        elif current and line.startswith("# ") and " = " in line:
            blocks[current].append(line[2:])
    tables = proposed[:proposed.index("# epos_")]
    shipped = (campaign_dir / "campaign.toml").read_text()
    scale = re.search(r"\[log\.channels\.load_cell\][^\[]*?scale = ([0-9.]+)", shipped)
    assert scale is not None
    tables = tables.replace("scale = 1.0  # REQUIRED", f"scale = {scale.group(1)}  # REQUIRED")
    rig = shipped[shipped.index("[rig.environment_motor]"):].split("\n\n")[0]
    text = (f'[campaign]\nname = "pasted"\n\n{rig}\n\n{tables}\n[channels.robot]\n'
            + "\n".join(blocks["epos_robot.csv"]) + "\n\n[channels.environment]\n"
            + "\n".join(blocks["epos_plate.csv"]) + "\n\n[[log]]\npath = \"logs/cp_eta1\"\n"
            'profile = "peak_constant"\neta = 1.0\ndamping_nms_per_rad = 0.5\n')
    shutil.copytree(folder, tmp_path / "logs" / "cp_eta1")
    (tmp_path / "pasted.toml").write_text(text)
    (ours,) = ingest(load_manifest(tmp_path / "pasted.toml"), tmp_path / "ds", progress=False)
    assert ours.status == "written", ours.problems
    results = ingest(load_manifest(campaign_dir / "campaign.toml"), tmp_path / "ref",
                     progress=False)
    assert all(r.status == "written" for r in results)
    theirs_all = load(tmp_path / "ref", trials=True)
    theirs = theirs_all[theirs_all["log"] == "logs/cp_eta1"]
    got = load(tmp_path / "ds", trials=True)
    assert len(got) == len(theirs) == 4
    for m in METRICS:
        scale_m = float(np.abs(theirs[m]).max())
        np.testing.assert_allclose(got[m].to_numpy(), theirs[m].to_numpy(), rtol=0,
                                   atol=1e-9 * scale_m)


def test_inspect_tdms_with_time_stamps_and_a_damaged_tdms(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from nptdms import ChannelObject, GroupObject, TdmsWriter

    stamps = np.datetime64("2026-03-01T09:00:00", "us") + np.arange(50).astype(
        "timedelta64[ms]")
    with TdmsWriter(tmp_path / "daq.tdms") as writer:
        writer.write_segment([GroupObject("Load cell"),
                              ChannelObject("Load cell", "Time", stamps),
                              ChannelObject("Load cell", "Force", np.sin(np.arange(50.0)))])
    assert main(["inspect", str(tmp_path / "daq.tdms")]) == 0
    out = capsys.readouterr().out
    assert "channel 'Time': 50 time stamps" in out
    good = (tmp_path / "daq.tdms").read_bytes()
    (tmp_path / "bad.tdms").write_bytes(good[:20] + b"\xff" * (len(good) - 20))
    assert main(["inspect", str(tmp_path / "bad.tdms")]) == 2
    assert "bad.tdms: not a readable TDMS file" in capsys.readouterr().err


@pytest.mark.parametrize("form", ["sqlite3", "mcap", "ros1"])
@pytest.mark.parametrize("damage", ["truncated", "scribbled"])
def test_inspect_a_damaged_bag_never_raises(form: str, damage: str, tmp_path: Path,
                                            recording: Recording,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    from rigtwin.pipeline.emulation.logwriters import write_mcap, write_ros1

    if form == "sqlite3":
        target = write_rosbag2(tmp_path / "bag", recording)
        storage = next(target.glob("*.db3"))
    elif form == "mcap":
        target = storage = write_mcap(tmp_path / "x.mcap", recording)
    else:
        target = storage = write_ros1(tmp_path / "x.bag", recording)
    data = bytearray(storage.read_bytes())
    if damage == "truncated":
        data = data[: len(data) // 2]
    else:
        mid = len(data) // 2
        data[mid:mid + 4096] = b"\xa5" * 4096
    storage.write_bytes(bytes(data))
    code = main(["inspect", str(target)])
    out, err = capsys.readouterr()
    assert code in (0, 2)
    if code == 2:
        assert err.startswith("rigtwin: error: ")
        assert str(target) in err
    else:
        assert "WARNING" in out or "checked: the proposal ingests" in out
