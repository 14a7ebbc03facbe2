"""Form 4: the drivers' own recordings of one run ingest to the per-collision metrics of Form 1.

One Model 2 run (the ``recording`` fixture) is written once as Form 1 and once in each
convention of docs/logs.md Form 4; each Form 4 log is mapped by its own ``[log.channels.*]``
tables; all are ingested together and compared collision by collision (force within 2 %,
displacement and velocity within 3 %).
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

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
from rigtwin.pipeline.ingest.batch import ingest, summary
from rigtwin.pipeline.ingest.channels import SignalData, convert_force, convert_joint
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import Channel, load_manifest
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
    out["logs/split_nometa"] = ROS2C.replace('joint = "plate_pinion_joint"\n',
                                             'joint = "plate_pinion_joint"\nstamp = "receive"\n')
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
    # the same DAQ with the TDMS's start time on the motors' clock, and with a time channel
    for name, kwargs, extra in (
            ("daq_shared", {"start_s": float(rec.load_cell.t_s[0])}, 'clock = "shared"\n'),
            ("daq_time", {"time_channel": "Time"}, 'time_column = "Time"\n')):
        other = logs / name
        shutil.copytree(folder, other)
        write_tdms_force(other / "daq.tdms", rec.load_cell, volts_per_n=VOLTS_PER_N, **kwargs)
        out[f"logs/{name}"] = out["logs/daq"] + extra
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
    by_log = {r.entry.path: r for r in results}
    assert by_log["logs/motor_state"].channels["robot"]["type"] == MOTOR_STATE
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
    assert records["logs/split_nometa"].quality["channels"]["environment"]["stamp"] == "receive"
    assert records["logs/daq_shared"].clock_offset_s is None
    assert "time channel 'Time'" in records["logs/daq_time"].quality["channels"]["load_cell"][
        "timing"]
    daq = records["logs/daq"].quality["channels"]["load_cell"]
    assert daq["clock"] == "own"
    assert "1904 epoch" in daq["timing"]
    assert records["logs/joints.mcap"].clock_offset_s == pytest.approx(996.5, abs=2e-3)
    # no per-message path: every message of every topic of every bag decoded in bulk
    n = len(reference_signals(recording))
    for log, meta in records.items():
        decoded = meta.quality["notes"].get("bulk_decoded", {})
        assert all(count == n for count in decoded.values()), (log, decoded)
        if not log.startswith(("logs/daq", "logs/form1")):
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
        '[campaign]\nname = "t"\nallow_outside = true\n'  # the logs are in a sibling folder
        '[topics]\nrobot = "/r"\nenvironment = "/e"\nload_cell = "/f"\n'
        '[[log]]\npath = "../logs/renamed"\nprofile = "hyperbolic"\neta = 1.0\n')
    long = tmp_path / "long"
    long.mkdir()
    (long / "campaign.toml").write_text(
        '[campaign]\nname = "t"\nallow_outside = true\n'
        '[channels.robot]\ntopic = "/r"\n[channels.environment]\n'
        'topic = "/e"\n[channels.load_cell]\ntopic = "/f"\nfield = "wrench.force.x"\n'
        '[[log]]\npath = "../logs/renamed"\nprofile = "hyperbolic"\neta = 1.0\n')
    for folder in (short, long):
        (result,) = ingest(load_manifest(folder / "campaign.toml"), folder / "ds",
                           progress=False)
        assert result.status == "written", result.problems
    a, b = (next(iter(read_logs(f / "ds"))).table for f in (short, long))
    assert a.equals(b)


def _data(values: dict[str, Any], signal: str = "robot") -> SignalData:
    n = len(next(iter(values.values())))
    return SignalData(signal=signal, source="test", t_ns=np.arange(n, dtype=np.int64) * 10**6,
                      values={k: np.asarray(v, dtype=np.float64) for k, v in values.items()},
                      index=np.arange(n, dtype=np.int64))


@pytest.mark.parametrize(("unit", "recorded"), [
    ("rad", lambda th, m: th), ("deg", lambda th, m: np.degrees(th)),
    ("qc", lambda th, m: np.round(m.rad_to_qc(th))),
    ("motor_rad", lambda th, m: th * m.gear_ratio),
    ("motor_deg", lambda th, m: np.degrees(th * m.gear_ratio)),
])
@pytest.mark.parametrize("environment", [False, True])
def test_every_position_unit(unit: str, recorded: Callable[..., Any], environment: bool) -> None:
    motor = RIG.environment_motor if environment else RIG.robot_motor
    motor = type(motor)(counts_per_turn=motor.counts_per_turn, gear_ratio=motor.gear_ratio,
                        torque_constant_nm_per_a=motor.torque_constant_nm_per_a,
                        environment_contact_qc=300 if environment else 0)
    theta = np.linspace(0.2, 1.4, 50)
    motor_units = unit not in ("rad", "deg")
    # a value recorded with scale 2 is half the counter (the zero counts true counter steps)
    true = theta + (motor.qc_to_rad(motor.environment_contact_qc) if environment else 0.0)
    raw = recorded(true if motor_units else theta, motor) / 2.0
    ch = Channel(signal="robot", settings={"position_unit": unit, "position_scale": 2.0,
                                           "position_offset_rad": 0.5}, origin="test")
    got, problems = convert_joint(_data({"position": raw}), ch, motor, environment=environment,
                                  label="field ")
    assert not problems
    base = theta - theta[0] if motor_units and not environment else theta
    step = motor.qc_to_rad(1.0) if unit == "qc" else 1e-9
    np.testing.assert_allclose(got["position"], base + 0.5, atol=step)


def test_every_velocity_effort_and_force_unit() -> None:
    motor = RIG.robot_motor
    omega = np.linspace(-2.0, 2.0, 30)
    torque = np.linspace(-1.0, 1.0, 30)
    gear, kt = motor.gear_ratio, motor.torque_constant_nm_per_a
    velocities = {"rad/s": omega, "deg/s": np.degrees(omega),
                  "rpm": motor.rad_s_to_rpm(omega), "motor_rad/s": omega * gear}
    efforts = {"N*m": torque, "motor_N*m": torque / gear, "A": torque / (kt * gear),
               "mA": torque / (kt * gear) * 1000.0,
               "permille": torque / gear / 0.5 * 1000.0}
    for (vu, v), (eu, e) in zip(velocities.items(), [*efforts.items(), ("N*m", torque)],
                                strict=False):
        ch = Channel(signal="robot", origin="test", settings={
            "velocity_unit": vu, "effort_unit": eu, "velocity_scale": -1.0,
            "rated_torque_nm": 0.5})
        got, problems = convert_joint(_data({"position": omega, "velocity": v, "effort": e}),
                                      ch, motor, environment=False, label="")
        assert not problems
        np.testing.assert_allclose(got["velocity"], -omega, atol=1e-12, err_msg=vu)
        np.testing.assert_allclose(got["effort"], torque, atol=1e-12, err_msg=eu)
    ch = Channel(signal="robot", origin="test", settings={"effort_unit": "permille",
                                                         "rated_torque_nm": 0.5})
    got, _ = convert_joint(_data({"position": omega, "effort": efforts["permille"]}), ch, motor,
                           environment=False, label="")
    np.testing.assert_allclose(got["effort"], torque, atol=1e-12)
    force = np.r_[np.zeros(200), np.linspace(0.0, 20.0, 50)]
    for unit, per in (("N", 1.0), ("kgf", 1 / 9.80665), ("lbf", 1 / 4.4482216152605),
                      ("V", 0.05)):
        settings = {"unit": unit, "offset_n": 0.25, **({"scale": 20.0} if unit == "V" else {})}
        ch = Channel(signal="load_cell", origin="test", settings=settings)
        data = _data({"force": force * per}, "load_cell")
        got_f, problems = convert_force(data, ch, onset_force_n=1.0, label="")
        assert not problems
        assert got_f is not None
        np.testing.assert_allclose(got_f, force + 0.25, atol=1e-9, err_msg=unit)
    ch = Channel(signal="load_cell", origin="test", settings={"tare": "auto"})
    data = _data({"force": force + 3.0}, "load_cell")
    got_f, _ = convert_force(data, ch, onset_force_n=1.0, label="")
    assert got_f is not None
    np.testing.assert_allclose(got_f, force, atol=1e-12)
    assert data.mapping["tare_subtracted_n"] == pytest.approx(3.0)
    assert not math.isnan(data.mapping["tare_subtracted_n"])


def test_mapped_bags_decode_alike_in_bulk_and_with_rosbags(tmp_path: Path,
                                                           recording: Recording) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    examples = write_examples(logs, recording)
    chosen = {k: examples[k] for k in ("logs/ros2c", "logs/epos.bag", "logs/motor_state",
                                       "logs/canopen.mcap")}
    manifest = load_manifest(manifest_with(tmp_path, chosen))
    for decode in ("bulk", "rosbags"):
        results = ingest(manifest, tmp_path / decode, progress=False, decode=decode)
        assert [r.status for r in results] == ["written"] * 4, [r.problems for r in results]
    bulk = {r.meta.log: r.table for r in read_logs(tmp_path / "bulk")}
    plain = {r.meta.log: r.table for r in read_logs(tmp_path / "rosbags")}
    assert bulk.keys() == plain.keys() == chosen.keys()
    for log in bulk:
        assert bulk[log].equals(plain[log]), log


@pytest.mark.parametrize(("position_unit", "velocity_unit", "effort_unit"), [
    ("rad", "rad/s", "N*m"), ("deg", "deg/s", "A"), ("motor_rad", "rpm", "mA"),
    ("qc", "motor_rad/s", "permille")])
def test_converting_in_the_recorded_arrays_gives_the_same_numbers(
        position_unit: str, velocity_unit: str, effort_unit: str) -> None:
    """``reuse`` (what ``assemble`` asks for: the recorded arrays may hold the converted
    numbers) changes where the numbers are made, not one bit of them; a field read for two
    roles is one array, converted for neither in place."""
    motor = RIG.robot_motor
    rng = np.random.default_rng(11)
    recorded = {"position": np.round(rng.normal(size=200) * 1000.0), "velocity": rng.normal(
        size=200), "effort": rng.normal(size=200)}
    recorded["position"][3] = -0.0
    ch = Channel(signal="robot", origin="test", settings={
        "position_unit": position_unit, "velocity_unit": velocity_unit,
        "effort_unit": effort_unit, "position_scale": 0.5, "position_offset_rad": -0.25,
        "velocity_scale": -2.0, "effort_scale": 3.0, "rated_torque_nm": 0.5})
    fresh, _ = convert_joint(_data({k: v.copy() for k, v in recorded.items()}), ch, motor,
                             environment=False, label="")
    data = _data({k: v.copy() for k, v in recorded.items()})
    reused, problems = convert_joint(data, ch, motor, environment=False, label="", reuse=True)
    assert not problems
    for role in ("position", "velocity", "effort"):
        assert reused[role] is not None
        assert fresh[role] is not None
        np.testing.assert_array_equal(reused[role], fresh[role], err_msg=role)
        assert np.signbit(reused[role]).tolist() == np.signbit(fresh[role]).tolist()
    shared = recorded["velocity"].copy()
    data = SignalData(signal="robot", source="test", t_ns=np.arange(200, dtype=np.int64),
                      values={"position": shared, "velocity": shared}, index=None)
    ch = Channel(signal="robot", origin="test", settings={"velocity_field": "position",
                                                         "velocity_scale": -2.0})
    got, _ = convert_joint(data, ch, motor, environment=False, label="", reuse=True)
    assert got["position"] is not None
    assert got["velocity"] is not None
    np.testing.assert_array_equal(got["position"], recorded["velocity"])
    np.testing.assert_array_equal(got["velocity"], -2.0 * recorded["velocity"])
