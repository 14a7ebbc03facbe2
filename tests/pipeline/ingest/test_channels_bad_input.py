"""Every bad channel mapping is refused by name (log, key, what was found, remedy); nothing of
that log is written and the good log beside it lands."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rigtwin.pipeline.cli import main
from rigtwin.pipeline.emulation.logwriters import (
    Recording,
    driver_typestore,
    motor_joint_topics,
    ros2_control_topics,
    scalar_force_topic,
    write_bag,
    write_daq_csv,
    write_ros1,
    write_tdms_force,
)
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.twin.params import RigParams

CHANNELS = """
[log.channels.robot]
topic = "/joint_states"
joint = "{robot}"
{robot_extra}
[log.channels.environment]
topic = "/joint_states"
joint = "plate_pinion_joint"
[log.channels.load_cell]
topic = "/force_torque_sensor_broadcaster/wrench"
field = "{field}"
scale = {scale}
{load_extra}
"""


def _run(tmp_path: Path, capsys: pytest.CaptureFixture[str], recording: Recording,
         bad_channels: str, *, bad_path: str = "logs/bad") -> tuple[int, str]:
    if not (tmp_path / "logs" / "good.bag").exists():
        (tmp_path / "logs").mkdir(exist_ok=True)
        write_ros1(tmp_path / "logs" / "good.bag", recording)
    manifest = tmp_path / "campaign.toml"
    manifest.write_text(
        '[campaign]\nname = "t"\n\n[[log]]\npath = "logs/good.bag"\nprofile = "hyperbolic"\n'
        f'eta = 1.0\n\n[[log]]\npath = "{bad_path}"\nprofile = "hyperbolic"\neta = 1.0\n'
        + bad_channels)
    code = main(["ingest", str(manifest), "--dataset", str(tmp_path / "ds"), "--no-progress"])
    _, err = capsys.readouterr()
    assert sorted(r.meta.log for r in read_logs(tmp_path / "ds")) == ["logs/good.bag"]
    assert not list((tmp_path / "ds").rglob("*.partial"))
    return code, err


def _ros2c(tmp_path: Path, rec: Recording, **kwargs: object) -> None:
    ts = driver_typestore(False)
    (tmp_path / "logs").mkdir(exist_ok=True)
    write_bag(tmp_path / "logs" / "bad", ros2_control_topics(ts, rec, **kwargs),  # type: ignore[arg-type]
              form="rosbag2-mcap", ts=ts)


def _channels(robot: str = "robot_pinion_joint", field: str = "wrench.force.z",
              scale: float = -1.0, robot_extra: str = "", load_extra: str = "") -> str:
    return CHANNELS.format(robot=robot, field=field, scale=scale, robot_extra=robot_extra,
                           load_extra=load_extra)


def test_joint_that_no_message_holds(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     recording: Recording) -> None:
    _ros2c(tmp_path, recording)
    code, err = _run(tmp_path, capsys, recording, _channels(robot="robot_joint_1"))
    assert code == 1
    assert re.search(r"logs/bad \(manifest line \d+\): topic '/joint_states' \(robot\): joint "
                     r"'robot_joint_1' \(joint\) is in no message; the messages name: "
                     r"'base_yaw_joint', 'gripper_joint', 'plate_pinion_joint', "
                     r"'robot_pinion_joint'; set joint = ", err), err


@pytest.mark.parametrize(("field", "what"), [
    ("wrench.force.q", "is not in the message"),
    ("wrench.force", "is a message, not a number"),
])
def test_field_that_does_not_exist_or_is_not_a_number(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], recording: Recording, field: str,
        what: str) -> None:
    _ros2c(tmp_path, recording)
    code, err = _run(tmp_path, capsys, recording, _channels(field=field))
    assert code == 1
    assert f"[channels.load_cell] field = {field!r} {what}" in err
    assert "geometry_msgs/msg/WrenchStamped holds the numbers: wrench.force.x (float64), " \
           "wrench.force.y (float64)" in err
    assert "fix field" in err


def test_nan_in_a_read_field(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                             recording: Recording) -> None:
    robot = recording.robot
    assert robot is not None
    theta = robot.theta_rad.copy()
    theta[[1200, 1201, 2500]] = math.nan
    _ros2c(tmp_path, replace(recording, robot=replace(robot, theta_rad=theta)))
    code, err = _run(tmp_path, capsys, recording, _channels())
    assert code == 1
    assert "/joint_states (robot): field (joint 'robot_pinion_joint') position is NaN in 3 of " \
           f"{len(theta)} samples, first at message 1200 (t = 1.200000 s from its first " \
           "sample)" in err


@pytest.mark.parametrize("empty", ["NaN", "zero"])
def test_axis_all_nan_or_zero_while_another_carries_the_signal(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], recording: Recording,
        empty: str) -> None:
    _ros2c(tmp_path, recording)
    field = "wrench.force.x"
    if empty == "zero":  # a Form 1 bag whose cell is wired to z: x reads exactly zero
        lc = recording.load_cell
        assert lc is not None
        ts = driver_typestore(False)
        topics = ros2_control_topics(ts, recording)
        for msg in topics[1].messages:
            msg.wrench.force.x = 0.0
        write_bag(tmp_path / "logs" / "bad2", topics, form="rosbag2-mcap", ts=ts)
        code, err = _run(tmp_path, capsys, recording, _channels(field=field),
                         bad_path="logs/bad2")
    else:
        code, err = _run(tmp_path, capsys, recording, _channels(field=field))
    assert code == 1
    assert f"field 'wrench.force.x' is {empty} in every message while 'wrench.force.z' " \
           "carries a signal" in err
    assert 'set [channels.load_cell] field = "wrench.force.z"' in err


def test_sign_that_makes_the_force_mostly_negative(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], recording: Recording) -> None:
    _ros2c(tmp_path, recording)  # tension positive: needs scale = -1
    code, err = _run(tmp_path, capsys, recording, _channels(scale=1.0))
    assert code == 1
    assert re.search(r"/force_torque_sensor_broadcaster/wrench \(load_cell\): the force is "
                     r"mostly negative \(\d+ of \d+ readings beyond ±1 N are below -1 N, down "
                     r"to -\d+\.?\d* N\); .*set scale = -1 in \[channels.load_cell\]", err), err


@pytest.mark.parametrize(("keys", "message"), [
    ('group = "Cell"\nchannel = "Force"',
     "group = 'Cell' is not in the file; its groups: 'Load cell'; fix group"),
    ('group = "Load cell"\nchannel = "F"',
     "channel = 'F' is not a channel of group 'Load cell'; its channels: 'Force'; fix channel"),
])
def test_tdms_group_or_channel_that_does_not_exist(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], recording: Recording, keys: str,
        message: str) -> None:
    assert recording.load_cell is not None
    (tmp_path / "logs").mkdir(exist_ok=True)
    write_ros1(tmp_path / "logs" / "joints.bag", replace(recording, load_cell=None))
    write_tdms_force(tmp_path / "logs" / "daq.tdms", recording.load_cell)
    code, err = _run(tmp_path, capsys, recording,
                     f'[log.channels.load_cell]\nfile = "daq.tdms"\n{keys}\n',
                     bad_path="logs/joints.bag")
    assert code == 1
    assert "logs/daq.tdms: [[log]] #2 [log.channels.load_cell] " + message in err


def test_unit_outside_the_vocabulary_refuses_that_log_only(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], recording: Recording) -> None:
    _ros2c(tmp_path, recording)
    code, err = _run(tmp_path, capsys, recording,
                     _channels(robot_extra='position_unit = "grad"', load_extra='unit = "kN"'))
    assert code == 1
    assert re.search(r"campaign.toml:\d+: \[\[log\]\] #2 \[log.channels.robot\] key "
                     r"'position_unit' = 'grad' is not in the vocabulary of docs/logs.md: one "
                     r"of rad, deg, qc, motor_rad, motor_deg", err), err
    assert "key 'unit' = 'kN' is not in the vocabulary of docs/logs.md: one of N, kgf, lbf, V" \
        in err


def test_tare_without_quiet_samples(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                    recording: Recording) -> None:
    lc = recording.load_cell
    assert lc is not None
    first = int(np.argmax(lc.force_n > 1.0))
    cut = replace(recording, load_cell=replace(lc, t_s=lc.t_s[first - 5:],
                                               force_n=lc.force_n[first - 5:]))
    _ros2c(tmp_path, cut)
    code, err = _run(tmp_path, capsys, recording, _channels(load_extra='tare = "auto"'))
    assert code == 1
    assert "tare = \"auto\" finds no quiet samples before the first collision" in err


def test_csv_file_channel_names_the_bad_row_and_the_columns(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], recording: Recording) -> None:
    assert recording.load_cell is not None
    (tmp_path / "logs").mkdir(exist_ok=True)
    write_ros1(tmp_path / "logs" / "joints.bag", replace(recording, load_cell=None))
    write_daq_csv(tmp_path / "logs" / "daq.csv", recording.load_cell)
    lines = (tmp_path / "logs" / "daq.csv").read_text().splitlines()
    lines[40] = lines[40].split(";")[0] + ";oops"
    (tmp_path / "logs" / "daq.csv").write_text("\n".join(lines) + "\n")
    channel = ('[log.channels.load_cell]\nfile = "daq.csv"\ntime_column = "t_ms"\n'
               'time_unit = "ms"\ndelimiter = ";"\ncolumn = "{column}"\n')
    code, err = _run(tmp_path, capsys, recording, channel.format(column="force"),
                     bad_path="logs/joints.bag")
    assert code == 1
    assert "daq.csv: line 41, column 'force': 'oops' is not a number; fix or remove that row" \
        in err
    code, err = _run(tmp_path, capsys, recording, channel.format(column="Force [N]"),
                     bad_path="logs/joints.bag")
    assert code == 1
    assert "column = 'Force [N]' is not a column of the file (delimiter ';'); its columns: " \
           "'t_ms', 'force'; fix column" in err


def test_text_field_and_joint_on_a_one_motor_message(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], recording: Recording) -> None:
    ts = driver_typestore(False)
    (tmp_path / "logs").mkdir(exist_ok=True)
    write_bag(tmp_path / "logs" / "bad", [
        *motor_joint_topics(ts, recording, RigParams(), style="motor_state",
                            topics={"robot": "/r", "environment": "/e"}),
        scalar_force_topic(ts, recording)], form="rosbag2-mcap", ts=ts)
    code, err = _run(tmp_path, capsys, recording,
                     '[log.channels.robot]\ntopic = "/r"\nposition_unit = "qc"\n'
                     'position_field = "motor_name"\n[log.channels.environment]\ntopic = "/e"\n'
                     'joint = "plate"\n[log.channels.load_cell]\ntopic = "/load_cell/force"\n')
    assert code == 1
    assert "[channels.robot] position_field = 'motor_name' is text, not a number; " \
           "maxon_epos_msgs/msg/MotorState holds the numbers: position (int32), velocity " \
           "(float64), current (float64)" in err
    assert "[channels.environment] joint = 'plate', but maxon_epos_msgs/msg/MotorState has no " \
           "name list" in err
