"""Form 4: the drivers' own recordings of one run ingest to the per-collision metrics of Form 1.

One Model 2 run (the ``recording`` fixture) is written once as Form 1 and once in each
convention of docs/logs.md Form 4; each Form 4 log is mapped by its own ``[log.channels.*]``
tables; all are ingested together and compared collision by collision (force within 2 %,
displacement and velocity within 3 %).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rigtwin.pipeline.analysis.metrics import log_trials
from rigtwin.pipeline.emulation.logwriters import (
    MOTOR_STATE,
    MOTOR_STATE_MSG,
    Recording,
    driver_typestore,
    motor_joint_topics,
    ros2_control_topics,
    scalar_force_topic,
    write_bag,
    write_daq_csv,
    write_epos_csv,
    write_rosbag2,
    write_tdms_force,
)
from rigtwin.pipeline.ingest import ingest, summary
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest
from rigtwin.twin.params import RigParams

RIG = RigParams()
VOLTS_PER_N = 0.05
ROS2C = """
[log.channels.robot]
topic = "/joint_states"
joint = "robot_pinion_joint"
[log.channels.environment]
topic = "/joint_states"
joint = "plate_pinion_joint"
[log.channels.load_cell]
topic = "/force_torque_sensor_broadcaster/wrench"
field = "wrench.force.z"
scale = -1.0
tare = "auto"
"""


def _drives(extra_robot: str = "", extra_env: str = "", robot: str = "/robot_drive/joint_states",
            environment: str = "/plate_drive/joint_states") -> str:
    return (f'[log.channels.robot]\ntopic = "{robot}"\n{extra_robot}\n'
            f'[log.channels.environment]\ntopic = "{environment}"\n{extra_env}\n')


EPOS_UNITS = 'position_unit = "qc"\nvelocity_unit = "rpm"\neffort_unit = "mA"\n'
CANOPEN_UNITS = ('position_unit = "qc"\nposition_scale = 1000.0\nvelocity_unit = "rpm"\n'
                 'velocity_scale = 1000.0\n')
MOTOR_STATE_UNITS = EPOS_UNITS + 'effort_field = "current"\n'


def _epos_csv_channel(name: str) -> str:
    return (f'file = "motor_{name}.csv"\ndelimiter = ";"\ntime_column = "Time [ms]"\n'
            'time_unit = "ms"\nposition_column = "Position [qc]"\n'
            'velocity_column = "Velocity [rpm]"\neffort_column = "Current [mA]"\n' + EPOS_UNITS)


def write_examples(logs: Path, rec: Recording) -> dict[str, str]:
    """Every Form 4 example of one recording in ``logs``; returns log path → its channel tables."""
    ts2, ts1 = driver_typestore(False), driver_typestore(True)
    out: dict[str, str] = {}
    # ros2_control: one /joint_states (extra joints, changing order), a z-axis wrench read
    # tension positive with a tare offset, NaN on the other axes
    ros2c = ros2_control_topics(ts2, rec, tare_n=1.7)
    write_bag(logs / "ros2c", ros2c, form="rosbag2-sqlite3", ts=ts2)
    out["logs/ros2c"] = ROS2C
    # the same split over three MCAP files, and over two sqlite3 files without metadata.yaml
    write_bag(logs / "split", ros2c, form="rosbag2-mcap", ts=ts2, parts=3)
    out["logs/split"] = ROS2C
    write_bag(logs / "split_nometa", ros2c, form="rosbag2-sqlite3", ts=ts2, parts=2,
              metadata=False)
    out["logs/split_nometa"] = ROS2C
    # ros2_canopen: a topic per drive, header.stamp never set, increments/1000; a Float64 cell
    # in kgf
    write_bag(logs / "canopen.mcap", [*motor_joint_topics(ts2, rec, RIG, style="canopen"),
                                      scalar_force_topic(ts2, rec, per_newton=1 / 9.80665)],
              form="mcap", ts=ts2)
    out["logs/canopen.mcap"] = _drives(CANOPEN_UNITS, CANOPEN_UNITS) + (
        '[log.channels.load_cell]\ntopic = "/load_cell/force"\nunit = "kgf"\n')
    # ROS 1 EPOS driver: quadcounts (an int32 counter that wraps), rpm, mA; a Float32 cell that
    # reads tension positive
    write_bag(logs / "epos.bag", [
        *motor_joint_topics(ts1, rec, RIG, style="epos", ros1=True, robot_qc0=2**31 - 3000),
        scalar_force_topic(ts1, rec, msgtype="std_msgs/msg/Float32", per_newton=-1.0)],
        form="ros1", ts=ts1)
    out["logs/epos.bag"] = _drives(EPOS_UNITS, EPOS_UNITS) + (
        '[log.channels.load_cell]\ntopic = "/load_cell/force"\nscale = -1.0\n')
    # custom maxon_epos_msgs/MotorState: ROS 1, and ROS 2 sqlite3 without definitions
    # (read through [types]); a cell in volts with a zero offset
    motor_topics = {"robot": "/robot/motor_state", "environment": "/plate/motor_state"}
    write_bag(logs / "motor_state.bag", [
        *motor_joint_topics(ts1, rec, RIG, style="motor_state", ros1=True, topics=motor_topics),
        scalar_force_topic(ts1, rec)], form="ros1", ts=ts1)
    motor_channels = _drives(MOTOR_STATE_UNITS, MOTOR_STATE_UNITS, motor_topics["robot"],
                             motor_topics["environment"])
    out["logs/motor_state.bag"] = motor_channels + (
        '[log.channels.load_cell]\ntopic = "/load_cell/force"\n')
    write_bag(logs / "motor_state", [
        *motor_joint_topics(ts2, rec, RIG, style="motor_state", topics=motor_topics),
        scalar_force_topic(ts2, rec, per_newton=VOLTS_PER_N, offset=0.31)],
        form="rosbag2-sqlite3", ts=ts2, definitions=False)
    out["logs/motor_state"] = motor_channels + (
        '[log.channels.load_cell]\ntopic = "/load_cell/force"\nunit = "V"\n'
        f'scale = {1 / VOLTS_PER_N}\ntare = "auto"\n')
    # a DAQ folder: the EPOS logger's own CSV export per motor and an NI TDMS load cell in
    # volts without a start time (its own clock)
    folder = logs / "daq"
    folder.mkdir()
    assert rec.robot is not None
    assert rec.environment is not None
    assert rec.load_cell is not None
    write_epos_csv(folder / "motor_robot.csv", rec.robot, RIG.robot_motor, qc0=-(2**31) + 500)
    write_epos_csv(folder / "motor_environment.csv", rec.environment, RIG.environment_motor,
                   qc0=RIG.environment_motor.environment_contact_qc)
    write_tdms_force(folder / "daq.tdms", rec.load_cell, volts_per_n=VOLTS_PER_N)
    out["logs/daq"] = ("[log.channels.robot]\n" + _epos_csv_channel("robot")
                       + "[log.channels.environment]\n" + _epos_csv_channel("environment")
                       + '[log.channels.load_cell]\nfile = "daq.tdms"\ngroup = "Load cell"\n'
                       f'channel = "Force"\nunit = "V"\nscale = {1 / VOLTS_PER_N}\n')
    # a bare MCAP of the joints with the load cell in a DAQ's CSV beside it (own clock, ms)
    write_bag(logs / "joints.mcap", ros2c[:1], form="mcap", ts=ts2)
    write_daq_csv(logs / "joints_daq.csv", rec.load_cell, daq_offset_s=996.5)
    out["logs/joints.mcap"] = ROS2C.split("[log.channels.load_cell]")[0] + (
        '[log.channels.load_cell]\nfile = "joints_daq.csv"\ntime_column = "t_ms"\n'
        'time_unit = "ms"\ncolumn = "force"\ndelimiter = ";"\n')
    return out


def manifest_with(root: Path, logs: dict[str, str], *, extra: str = "") -> Path:
    text = '[campaign]\nname = "form4"\n\n[types]\ndefinitions = ' \
           '["msgs/maxon_epos_msgs/msg/MotorState.msg"]\n' + extra + "\n"
    for path, channels in logs.items():
        text += f'[[log]]\npath = "{path}"\nprofile = "hyperbolic"\neta = 1.0\n{channels}\n'
    definition = root / "msgs" / "maxon_epos_msgs" / "msg" / "MotorState.msg"
    definition.parent.mkdir(parents=True, exist_ok=True)
    definition.write_text(MOTOR_STATE_MSG)
    manifest = root / "campaign.toml"
    manifest.write_text(text)
    return manifest


def _metrics(dataset: Path) -> dict[str, pd.DataFrame]:
    return {r.meta.log: log_trials(r.signals(), r.meta) for r in read_logs(dataset)}


def test_every_form4_example_gives_the_metrics_of_form1(
        tmp_path: Path, campaign: Callable[..., Path], recording: Recording) -> None:
    logs = tmp_path / "logs"
    logs.mkdir(exist_ok=True)
    write_rosbag2(logs / "form1", recording)
    examples = write_examples(logs, recording)
    manifest = load_manifest(manifest_with(tmp_path, {"logs/form1": "", **examples}))
    results = ingest(manifest, tmp_path / "ds", progress=False)
    assert [r.status for r in results] == ["written"] * len(results), [
        p for r in results for p in r.problems]
    assert MOTOR_STATE in str(results[-3].channels["robot"]["type"])
    metrics = _metrics(tmp_path / "ds")
    reference = metrics.pop("logs/form1")
    assert len(reference) == 3
    assert reference["complete"].all()
    for log, got in metrics.items():
        assert len(got) == len(reference), log
        for column, tolerance in (("peak_force_n", 0.02), ("peak_displacement_rad", 0.03),
                                  ("peak_velocity_rad_s", 0.03)):
            np.testing.assert_allclose(got[column], reference[column], rtol=tolerance,
                                       err_msg=f"{log} {column}")
    text = summary(results)
    assert "load_cell: /force_torque_sensor_broadcaster/wrench" in text
    assert "field 'wrench.force.z' N scale -1 (sign -) offset 0 N tare -1.7" in text
    records = {r.meta.log: r.meta for r in read_logs(tmp_path / "ds")}
    ros2c = records["logs/ros2c"].quality["channels"]
    assert ros2c["robot"]["joint"] == "robot_pinion_joint"
    assert ros2c["load_cell"]["tare_subtracted_n"] == pytest.approx(-1.7, abs=0.01)
    assert ros2c["robot"]["effort"] == "recorded"
    assert ros2c["environment"]["effort"] == "not recorded"  # NaN: no effort interface
    canopen = records["logs/canopen.mcap"].quality["channels"]
    assert canopen["robot"]["stamp"] == "receive (header.stamp never set)"
    assert records["logs/split"].quality["notes"]["storage_files"] == [
        "split_0.mcap", "split_1.mcap", "split_2.mcap"]
    assert "metadata_yaml" in records["logs/split_nometa"].quality["notes"]
    daq = records["logs/daq"].quality["channels"]["load_cell"]
    assert daq["clock"] == "own"
    assert "1904 epoch" in daq["timing"]
    assert records["logs/joints.mcap"].clock_offset_s == pytest.approx(996.5, abs=2e-3)
    # no per-message path: every message of every topic of every bag decoded in bulk
    n = len(reference_signals(recording))
    for log, meta in records.items():
        decoded = meta.quality["notes"].get("bulk_decoded", {})
        assert all(count == n for count in decoded.values()), (log, decoded)
        if log not in ("logs/daq", "logs/form1"):
            assert decoded, log


def reference_signals(rec: Recording) -> np.ndarray:
    assert rec.robot is not None
    return rec.robot.t_s


def test_campaign_channels_and_topics_short_form(tmp_path: Path, recording: Recording) -> None:
    """``[channels]`` for the whole campaign maps every bag; ``[topics]`` stays the short form
    and gives the same table as the equivalent ``[channels]``."""
    logs = tmp_path / "logs"
    logs.mkdir()
    write_rosbag2(logs / "renamed", recording, topics={"robot": "/r", "environment": "/e",
                                                       "load_cell": "/f"})
    short = tmp_path / "short"
    short.mkdir()
    (short / "campaign.toml").write_text(
        '[campaign]\nname = "t"\n[topics]\nrobot = "/r"\nenvironment = "/e"\nload_cell = "/f"\n'
        '[[log]]\npath = "../logs/renamed"\nprofile = "hyperbolic"\neta = 1.0\n')
    long = tmp_path / "long"
    long.mkdir()
    (long / "campaign.toml").write_text(
        '[campaign]\nname = "t"\n[channels.robot]\ntopic = "/r"\n[channels.environment]\n'
        'topic = "/e"\n[channels.load_cell]\ntopic = "/f"\nfield = "wrench.force.x"\n'
        '[[log]]\npath = "../logs/renamed"\nprofile = "hyperbolic"\neta = 1.0\n')
    for folder in (short, long):
        (result,) = ingest(load_manifest(folder / "campaign.toml"), folder / "ds",
                           progress=False)
        assert result.status == "written", result.problems
    a, b = (next(iter(read_logs(f / "ds"))).table for f in (short, long))
    assert a.equals(b)
