"""Writers of every rig-log form of docs/logs.md, for the emulator and round-trip tests.

A :class:`Recording` holds the three sampled streams (robot joint, environment joint, load cell)
in SI units at the pinion, each with its own sample times on the recorder's clock [s]. The
writers put them on disk exactly as the rig would:

- :func:`write_rosbag2` — a rosbag2 folder (``metadata.yaml`` + sqlite3 ``.db3`` or ``.mcap``),
- :func:`write_mcap` — a bare ``.mcap`` file (the storage file of a rosbag2 MCAP folder),
- :func:`write_ros1` — a ROS 1 ``.bag``,
- :func:`write_csv_trio` — ``robot.csv``, ``environment.csv``, ``load_cell.csv`` with the EPOS
  units (quadrature counts as a wrapping int32, rpm, mA) and the DAQ's own clock;
- Form 4, the drivers' own conventions: :func:`ros2_control_topics`, :func:`motor_joint_topics`
  (ros2_canopen, ROS 1 EPOS JointState, ``maxon_epos_msgs/MotorState``),
  :func:`scalar_force_topic` (``std_msgs/Float64``/``Float32``) written by :func:`write_bag`
  (any bag form, split or not); :func:`write_tdms_force` (NI TDMS), :func:`write_epos_csv` and
  :func:`write_daq_csv` (CSV with their own names, delimiters and units).

Bags are written with rosbags' writers and typestores (never by hand). ``header.stamp`` carries
the sample time; the bag's receive time is ``Recording.*_receive_s`` (defaults to the stamp).
"""

from __future__ import annotations

import io
import math
import shutil
import sqlite3
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from nptdms import ChannelObject, GroupObject, TdmsWriter
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

from rigtwin.pipeline.emulation.mcap_crc import set_chunk_crcs
from rigtwin.pipeline.ingest.convert import wrap_difference
from rigtwin.twin.params import MotorParams, RigParams
from rigtwin.twin.signals import Signals

__all__ = [
    "DEFAULT_TOPICS",
    "JOINT_STATE",
    "MOTOR_STATE",
    "MOTOR_STATE_MSG",
    "WRENCH_STAMPED",
    "JointStream",
    "Recording",
    "TopicMessages",
    "WrenchStream",
    "driver_typestore",
    "motor_joint_topics",
    "recording_from_signals",
    "ros2_control_topics",
    "scalar_force_topic",
    "write_bag",
    "write_csv_trio",
    "write_daq_csv",
    "write_epos_csv",
    "write_mcap",
    "write_ros1",
    "write_rosbag2",
    "write_tdms_force",
]

FloatArray = npt.NDArray[np.float64]

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
DEFAULT_TOPICS: Mapping[str, str] = {
    "robot": "/robot/joint_states",
    "environment": "/environment/joint_states",
    "load_cell": "/load_cell/wrench",
}
JOINT_NAMES: Mapping[str, str] = {"robot": "robot_joint", "environment": "environment_joint"}


@dataclass(frozen=True, kw_only=True, eq=False)
class JointStream:
    """One joint's samples: time [s, recorder clock], θ [rad], θ̇ [rad/s], torque [N·m]."""

    t_s: FloatArray
    theta_rad: FloatArray
    omega_rad_s: FloatArray
    effort_nm: FloatArray | None = None
    receive_s: FloatArray | None = None
    """Bag receive time per sample (``None``: equal to ``t_s``)."""


@dataclass(frozen=True, kw_only=True, eq=False)
class WrenchStream:
    """The load cell's samples: time [s, recorder clock], compressive force [N]."""

    t_s: FloatArray
    force_n: FloatArray
    receive_s: FloatArray | None = None
    missing: npt.NDArray[np.bool_] | None = None
    """CSV only: rows whose force field is left empty (no reading), as distinct from NaN."""


@dataclass(frozen=True, kw_only=True, eq=False)
class Recording:
    """The three streams of one rig log. A stream set to ``None`` is left out of the file."""

    robot: JointStream | None
    environment: JointStream | None
    load_cell: WrenchStream | None
    info: Mapping[str, Any] = field(default_factory=dict)


def recording_from_signals(signals: Signals, *, t0_s: float = 0.0) -> Recording:
    """All three streams on the simulator's grid, shifted to start at ``t0_s`` (no noise)."""
    t = np.asarray(signals.t_s, dtype=float) + t0_s
    return Recording(
        robot=JointStream(t_s=t, theta_rad=signals.theta_r_rad, omega_rad_s=signals.omega_r_rad_s,
                          effort_nm=signals.tau_r_nm),
        environment=JointStream(t_s=t, theta_rad=signals.theta_e_rad,
                                omega_rad_s=signals.omega_e_rad_s),
        load_cell=WrenchStream(t_s=t.copy(), force_n=signals.force_n),
    )


# ------------------------------------------------------------------------------ messages

def _ns(t_s: float) -> int:
    return round(t_s * 1e9)


def _stamp(ts: Typestore, t_s: float) -> Any:
    ns = _ns(t_s)
    return ts.types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000,
                                                   nanosec=ns % 1_000_000_000)


def _header(ts: Typestore, t_s: float, frame: str, ros1: bool, seq: int) -> Any:
    header = ts.types["std_msgs/msg/Header"]
    if ros1:
        return header(seq=seq, stamp=_stamp(ts, t_s), frame_id=frame)
    return header(stamp=_stamp(ts, t_s), frame_id=frame)


def _messages(ts: Typestore, rec: Recording, ros1: bool) -> dict[str, list[tuple[int, Any, str]]]:
    """Per stream: ``(receive_ns, message, msgtype)``."""
    out: dict[str, list[tuple[int, Any, str]]] = {}
    joint_state = ts.types[JOINT_STATE]
    for name in ("robot", "environment"):
        stream = getattr(rec, name)
        if stream is None:
            continue
        msgtype = JOINT_STATE
        receive = stream.t_s if stream.receive_s is None else stream.receive_s
        rows = []
        empty = np.zeros(0)
        for i in range(len(stream.t_s)):
            effort = empty if stream.effort_nm is None else np.array([stream.effort_nm[i]])
            msg = joint_state(
                header=_header(ts, float(stream.t_s[i]), "", ros1, i),
                name=[JOINT_NAMES[name]],
                position=np.array([stream.theta_rad[i]]),
                velocity=np.array([stream.omega_rad_s[i]]),
                effort=effort,
            )
            rows.append((_ns(float(receive[i])), msg, msgtype))
        out[name] = rows
    if rec.load_cell is not None:
        stream = rec.load_cell
        receive = stream.t_s if stream.receive_s is None else stream.receive_s
        wrench, vector = ts.types[WRENCH_STAMPED], ts.types["geometry_msgs/msg/Vector3"]
        inner = ts.types["geometry_msgs/msg/Wrench"]
        zero = vector(x=0.0, y=0.0, z=0.0)
        rows = []
        for i in range(len(stream.t_s)):
            msg = wrench(header=_header(ts, float(stream.t_s[i]), "load_cell", ros1, i),
                         wrench=inner(force=vector(x=float(stream.force_n[i]), y=0.0, z=0.0),
                                      torque=zero))
            rows.append((_ns(float(receive[i])), msg, WRENCH_STAMPED))
        out["load_cell"] = rows
    return out


def _merged(per_stream: dict[str, list[tuple[int, Any, str]]]) -> list[tuple[int, str, Any, str]]:
    rows = [(t, name, msg, typ) for name, items in per_stream.items() for t, msg, typ in items]
    rows.sort(key=lambda r: r[0])  # a recorder writes in receive order
    return rows


def write_rosbag2(path: str | Path, rec: Recording, *, storage: str = "sqlite3",
                  topics: Mapping[str, str] = DEFAULT_TOPICS, compress: bool = False) -> Path:
    """Write a rosbag2 folder (``storage`` = ``"sqlite3"`` or ``"mcap"``); return its path.

    ``compress``: zstd, as ``ros2 bag record`` does it: the whole ``.db3`` file for sqlite3
    (``compression_mode: file``), zstd chunks inside the file for MCAP.
    """
    path = Path(path)
    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    per_stream = _messages(ts, rec, False)
    writer = Ros2Writer(path, version=9, storage_plugin=plugin)
    if compress:
        mode = CompressionMode.FILE if storage == "sqlite3" else CompressionMode.STORAGE
        writer.set_compression(mode, CompressionFormat.ZSTD)
    with writer:
        conns = {
            name: writer.add_connection(topics[name], per_stream[name][0][2], typestore=ts)
            for name in per_stream if per_stream[name]
        }
        for t_ns, name, msg, typ in _merged(per_stream):
            writer.write(conns[name], t_ns, ts.serialize_cdr(msg, typ))
    for storage_file in path.glob("*.mcap"):
        set_chunk_crcs(storage_file)
    return path


def write_mcap(path: str | Path, rec: Recording, *,
               topics: Mapping[str, str] = DEFAULT_TOPICS, compress: bool = False) -> Path:
    """Write a bare ``.mcap`` file (a rosbag2 MCAP storage file without its folder)."""
    path = Path(path)
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        folder = write_rosbag2(Path(tmp) / "bag", rec, storage="mcap", topics=topics,
                               compress=compress)
        (storage_file,) = folder.glob("*.mcap")
        shutil.move(storage_file, path)
    return path


def write_ros1(path: str | Path, rec: Recording, *,
               topics: Mapping[str, str] = DEFAULT_TOPICS, compress: bool = False) -> Path:
    """Write a ROS 1 ``.bag`` (``sensor_msgs/JointState``, ``geometry_msgs/WrenchStamped``).

    ``compress`` writes bz2-compressed chunks (what ``rosbag record --bz2`` does).
    """
    path = Path(path)
    ts = get_typestore(Stores.ROS1_NOETIC)
    per_stream = _messages(ts, rec, True)
    writer = Ros1Writer(path)
    if compress:
        writer.set_compression(Ros1Writer.CompressionFormat.BZ2)
    with writer:
        conns = {name: writer.add_connection(topics[name], per_stream[name][0][2], typestore=ts)
                 for name in per_stream if per_stream[name]}
        for t_ns, name, msg, typ in _merged(per_stream):
            writer.write(conns[name], t_ns, ts.serialize_ros1(msg, typ))
    return path


# ------------------------------------------------------------------------------ CSV trio

def wrap_int32(counts: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """Integer counts as an int32 counter shows them (wrapping at ±2³¹): the fold the reader
    applies to each step (``rigtwin.pipeline.ingest.convert.wrap_difference``)."""
    return wrap_difference(counts)


def _joint_rows(stream: JointStream, motor: MotorParams, qc0: int,
                quantise: bool) -> tuple[FloatArray, npt.NDArray[np.int64], FloatArray, FloatArray]:
    counts = np.asarray(motor.rad_to_qc(np.asarray(stream.theta_rad)), dtype=float)
    qc = wrap_int32(np.round(counts).astype(np.int64) + qc0)
    rpm = np.asarray(motor.rad_s_to_rpm(np.asarray(stream.omega_rad_s)), dtype=float)
    effort = np.zeros(len(stream.t_s)) if stream.effort_nm is None else stream.effort_nm
    ma = np.asarray(motor.nm_to_ma(np.asarray(effort)), dtype=float)
    if quantise:  # what the EPOS reports: rpm and mA as integers
        rpm, ma = np.round(rpm), np.round(ma)
    return np.asarray(stream.t_s, dtype=float), qc, rpm, ma


def _write_text(path: Path, header: str, columns: list[list[str]], comment: str) -> None:
    lines = [f"# {line}" for line in comment.splitlines()] if comment else []
    lines.append(header)
    lines.extend(",".join(row) for row in zip(*columns, strict=True))
    path.write_text("\n".join(lines) + "\n")


def write_csv_trio(folder: str | Path, rec: Recording, rig: RigParams, *,
                   robot_qc0: int = 0, daq_offset_s: float = 0.0, quantise: bool = True,
                   comment: str = "", headers: Mapping[str, str] | None = None) -> Path:
    """Write the CSV trio of docs/logs.md Form 3 into ``folder``; return it.

    Positions become motor-shaft quadrature counts (rounded, int32-wrapped): the robot's counter
    starts at ``robot_qc0`` for θr = 0, the environment's reads ``environment_contact_qc`` at
    θe = 0. The load cell's times are written on the DAQ clock, ``t_daq = t_pc − daq_offset_s``.
    ``headers`` replaces a file's header row (tests of wrong units). Load-cell rows flagged
    ``missing`` get an empty force field; NaN readings are written as ``nan``.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    headers = headers or {}
    joint_header = "time_s,position_qc,velocity_rpm,current_ma"
    for name, motor, qc0 in (
        ("robot", rig.robot_motor, robot_qc0),
        ("environment", rig.environment_motor, rig.environment_motor.environment_contact_qc),
    ):
        stream = getattr(rec, name)
        if stream is None:
            continue
        t, qc, rpm, ma = _joint_rows(stream, motor, qc0, quantise)
        _write_text(folder / f"{name}.csv", headers.get(name, joint_header),
                    [[f"{v:.6f}" for v in t], [str(int(v)) for v in qc],
                     [_num(v, 3) for v in rpm], [_num(v, 2) for v in ma]], comment)
    if rec.load_cell is not None:
        lc = rec.load_cell
        missing = np.zeros(len(lc.t_s), bool) if lc.missing is None else lc.missing
        t_daq = np.asarray(lc.t_s, dtype=float) - daq_offset_s
        force = ["" if m else _num(v, 4) for v, m in zip(lc.force_n, missing, strict=True)]
        _write_text(folder / "load_cell.csv", headers.get("load_cell", "time_s,force_n"),
                    [[f"{v:.6f}" for v in t_daq], force], comment)
    return folder


def _num(value: float, digits: int) -> str:
    if math.isnan(value):
        return "nan"
    return f"{value:.{digits}f}"


# ------------------------------------------------------------- drivers' conventions (Form 4)
#
# What the rig's drivers record (docs/logs.md Form 4, docs/channels.md): the same Recording,
# dressed as ros2_control, ros2_canopen, ROS 1 EPOS drivers, single-axis cells, NI TDMS and DAQ
# CSV write it. Each builder returns the topics of a bag (TopicMessages); write_bag puts them in
# any bag form, optionally split over several storage files and without metadata.yaml or
# message definitions, as recorders and old storage versions leave them.

MOTOR_STATE = "maxon_epos_msgs/msg/MotorState"
MOTOR_STATE_MSG = """\
std_msgs/Header header
string motor_name
int32 position
float64 velocity
float64 current
"""
"""A custom single-motor message as ROS 1 EPOS drivers publish it (counts, rpm, mA)."""


@dataclass(frozen=True, kw_only=True, eq=False)
class TopicMessages:
    """One topic of a bag: its type and, per message, the receive time [ns] and the message."""

    topic: str
    msgtype: str
    receive_ns: npt.NDArray[np.int64]
    messages: list[Any]


def driver_typestore(ros1: bool) -> Typestore:
    """The default typestore plus :data:`MOTOR_STATE`."""
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    ts.register(get_types_from_msg(MOTOR_STATE_MSG, MOTOR_STATE))
    return ts


def _receive_ns(stream: JointStream | WrenchStream) -> npt.NDArray[np.int64]:
    t = stream.t_s if stream.receive_s is None else stream.receive_s
    return np.round(np.asarray(t) * 1e9).astype(np.int64)


def ros2_control_topics(ts: Typestore, rec: Recording, *, ros1: bool = False,
                        joints: Mapping[str, str] | None = None,
                        extra_joints: tuple[str, ...] = ("gripper_joint", "base_yaw_joint"),
                        order_seed: int = 0, axis: str = "z", tension_positive: bool = True,
                        tare_n: float = 0.0,
                        wrench_topic: str = "/force_torque_sensor_broadcaster/wrench",
                        ) -> list[TopicMessages]:
    """``joint_state_broadcaster``'s one ``/joint_states`` (every joint at the robot's sample
    times, the order changing from message to message, NaN effort where a joint has no effort
    interface) and ``force_torque_sensor_broadcaster``'s wrench (the cell on ``axis``, NaN on
    the other axes, tension positive if so wired, plus a tare offset)."""
    if rec.robot is None or rec.environment is None or rec.load_cell is None:
        raise ValueError("ros2_control_topics needs all three streams")
    joints = joints or {"robot": "robot_pinion_joint", "environment": "plate_pinion_joint"}
    rng = np.random.default_rng(order_seed)
    r, e = rec.robot, rec.environment
    theta_e = np.interp(r.t_s, e.t_s, e.theta_rad)
    omega_e = np.interp(r.t_s, e.t_s, e.omega_rad_s)
    js = ts.types[JOINT_STATE]
    names = [joints["robot"], joints["environment"], *extra_joints]
    orders = [rng.permutation(len(names)) for _ in range(3)]
    messages = []
    for i in range(len(r.t_s)):
        effort_r = math.nan if r.effort_nm is None else float(r.effort_nm[i])
        rows = [(names[0], r.theta_rad[i], r.omega_rad_s[i], effort_r),
                (names[1], theta_e[i], omega_e[i], math.nan)]
        rows += [(n, 0.1 * k, 0.0, math.nan) for k, n in enumerate(extra_joints)]
        order = orders[(i // 250) % len(orders)]
        rows = [rows[int(k)] for k in order]
        messages.append(js(header=_header(ts, float(r.t_s[i]), "", ros1, i),
                           name=[row[0] for row in rows],
                           position=np.array([row[1] for row in rows], dtype=np.float64),
                           velocity=np.array([row[2] for row in rows], dtype=np.float64),
                           effort=np.array([row[3] for row in rows], dtype=np.float64)))
    lc = rec.load_cell
    sign = -1.0 if tension_positive else 1.0
    wrench, vector = ts.types[WRENCH_STAMPED], ts.types["geometry_msgs/msg/Vector3"]
    inner = ts.types["geometry_msgs/msg/Wrench"]
    nan = vector(x=math.nan, y=math.nan, z=math.nan)
    cell = []
    for i in range(len(lc.t_s)):
        axes = {"x": math.nan, "y": math.nan, "z": math.nan}
        axes[axis] = sign * float(lc.force_n[i]) + tare_n
        cell.append(wrench(header=_header(ts, float(lc.t_s[i]), "ft_sensor", ros1, i),
                           wrench=inner(force=vector(**axes), torque=nan)))
    return [TopicMessages(topic="/joint_states", msgtype=JOINT_STATE, receive_ns=_receive_ns(r),
                          messages=messages),
            TopicMessages(topic=wrench_topic, msgtype=WRENCH_STAMPED, receive_ns=_receive_ns(lc),
                          messages=cell)]


def motor_joint_topics(ts: Typestore, rec: Recording, rig: RigParams, *, style: str,
                       ros1: bool = False, robot_qc0: int = 0,
                       topics: Mapping[str, str] | None = None) -> list[TopicMessages]:
    """One topic per drive, in motor-shaft units.

    ``style``: ``"canopen"`` (ros2_canopen's CiA 402 driver: JointState, ``header.stamp``
    never set, position in increments/1000, velocity in rpm/1000, no effort); ``"epos"`` (a
    ROS 1 EPOS driver's JointState in quadrature counts, rpm and mA); ``"motor_state"``
    (:data:`MOTOR_STATE`: counts, rpm, mA). The robot's counter reads ``robot_qc0`` at θr = 0,
    the environment's ``environment_contact_qc`` at θe = 0."""
    topics = topics or {"robot": "/robot_drive/joint_states",
                        "environment": "/plate_drive/joint_states"}
    out = []
    for name, motor, qc0 in (("robot", rig.robot_motor, robot_qc0),
                             ("environment", rig.environment_motor,
                              rig.environment_motor.environment_contact_qc)):
        stream = getattr(rec, name)
        assert stream is not None
        _, qc, rpm, ma = _joint_rows(stream, motor, qc0, quantise=False)
        messages = []
        for i in range(len(stream.t_s)):
            stamp_t = 0.0 if style == "canopen" else float(stream.t_s[i])
            header = _header(ts, stamp_t, "", ros1, i)
            if style == "motor_state":
                messages.append(ts.types[MOTOR_STATE](
                    header=header, motor_name=f"{name}_motor", position=int(qc[i]),
                    velocity=float(rpm[i]), current=float(ma[i])))
                continue
            scale = 1e-3 if style == "canopen" else 1.0
            effort = np.zeros(0) if style == "canopen" else np.array([ma[i]])
            messages.append(ts.types[JOINT_STATE](
                header=header, name=[f"{name}_drive_joint"],
                position=np.array([qc[i] * scale]), velocity=np.array([rpm[i] * scale]),
                effort=effort))
        out.append(TopicMessages(topic=topics[name],
                                 msgtype=MOTOR_STATE if style == "motor_state" else JOINT_STATE,
                                 receive_ns=_receive_ns(stream), messages=messages))
    return out


def scalar_force_topic(ts: Typestore, rec: Recording, *, msgtype: str = "std_msgs/msg/Float64",
                       per_newton: float = 1.0, offset: float = 0.0,
                       topic: str = "/load_cell/force") -> TopicMessages:
    """A single-axis cell as ``std_msgs/Float64`` or ``Float32`` (no header: only the receive
    time), publishing ``per_newton·F + offset`` (e.g. volts per newton and a zero offset)."""
    lc = rec.load_cell
    assert lc is not None
    cls = ts.types[msgtype]
    messages = [cls(data=float(per_newton * f + offset)) for f in lc.force_n]
    # the cell has no stamp: it is received when it was sampled (plus the recorder's latency)
    return TopicMessages(topic=topic, msgtype=msgtype, receive_ns=_receive_ns(
        WrenchStream(t_s=lc.t_s, force_n=lc.force_n)), messages=messages)


def write_bag(path: str | Path, topics: list[TopicMessages], *, form: str,
              ts: Typestore, parts: int = 1, metadata: bool = True,
              definitions: bool = True) -> Path:
    """Write ``topics`` as a bag of ``form`` (``rosbag2-sqlite3``, ``rosbag2-mcap``, ``mcap``,
    ``ros1``); return its path.

    ``parts`` > 1 splits a rosbag2 recording by receive time over that many storage files in one
    folder (as ``ros2 bag record --max-bag-duration`` does), with a ``metadata.yaml`` listing them
    unless ``metadata`` is false. ``definitions=False`` leaves the message definitions out of a
    sqlite3 bag (storage before version 4 carried none)."""
    path = Path(path)
    rows = sorted(((int(t), k, m) for k, tm in enumerate(topics)
                   for t, m in zip(tm.receive_ns, tm.messages, strict=True)),
                  key=lambda r: r[0])
    if form == "ros1":
        writer1 = Ros1Writer(path)
        with writer1:
            conns1 = [writer1.add_connection(tm.topic, tm.msgtype, typestore=ts) for tm in topics]
            for t, k, msg in rows:
                writer1.write(conns1[k], t, ts.serialize_ros1(msg, topics[k].msgtype))
        return path
    if form == "mcap":
        with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
            folder = write_bag(Path(tmp) / "bag", topics, form="rosbag2-mcap", ts=ts)
            (storage_file,) = folder.glob("*.mcap")
            shutil.move(storage_file, path)
        return path
    storage = form.removeprefix("rosbag2-")
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    bounds = np.linspace(rows[0][0], rows[-1][0] + 1, parts + 1)
    path.mkdir(parents=True, exist_ok=True)
    metas = []
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        for part in range(parts):
            mine = [r for r in rows if bounds[part] <= r[0] < bounds[part + 1]]
            folder = Path(tmp) / f"part{part}"
            writer = Ros2Writer(folder, version=9, storage_plugin=plugin)
            with writer:
                conns = [writer.add_connection(tm.topic, tm.msgtype, typestore=ts)
                         for tm in topics]
                for t, k, msg in mine:
                    writer.write(conns[k], t, ts.serialize_cdr(msg, topics[k].msgtype))
            (storage_file,) = [p for p in folder.iterdir() if p.name != "metadata.yaml"]
            name = f"{path.name}_{part}{storage_file.suffix}" if parts > 1 else \
                f"{path.name}{storage_file.suffix}"
            shutil.move(storage_file, path / name)
            if not definitions and storage == "sqlite3":
                _drop_definitions(path / name)
            metas.append((name, _yaml_load(folder / "metadata.yaml")))
    if metadata:
        (path / "metadata.yaml").write_text(_merged_metadata(metas))
    return path


def _drop_definitions(db: Path) -> None:
    conn = sqlite3.connect(db)
    try:
        conn.execute("DELETE FROM message_definitions")
        conn.commit()
    finally:
        conn.close()


def _yaml_load(path: Path) -> dict[str, Any]:
    return dict(YAML(typ="safe").load(path.read_text()))


def _merged_metadata(parts: list[tuple[str, dict[str, Any]]]) -> str:
    """One ``metadata.yaml`` for storage files written one by one."""
    infos = [meta["rosbag2_bagfile_information"] for _, meta in parts]
    merged = dict(infos[0])
    start = min(i["starting_time"]["nanoseconds_since_epoch"] for i in infos)
    end = max(i["starting_time"]["nanoseconds_since_epoch"] + i["duration"]["nanoseconds"]
              for i in infos)
    merged["relative_file_paths"] = [name for name, _ in parts]
    merged["files"] = [{**i["files"][0], "path": name} for (name, _), i in zip(parts, infos,
                                                                                strict=True)]
    merged["message_count"] = sum(i["message_count"] for i in infos)
    merged["starting_time"] = {"nanoseconds_since_epoch": start}
    merged["duration"] = {"nanoseconds": end - start}
    topics = []
    for k, topic in enumerate(infos[0]["topics_with_message_count"]):
        count = sum(i["topics_with_message_count"][k]["message_count"] for i in infos)
        topics.append({**topic, "message_count": count})
    merged["topics_with_message_count"] = topics
    out = io.StringIO()
    YAML(typ="safe").dump({"rosbag2_bagfile_information": merged}, out)
    return out.getvalue()


def write_tdms_force(path: str | Path, stream: WrenchStream, *, group: str = "Load cell",
                     channel: str = "Force", volts_per_n: float = 1.0, offset_v: float = 0.0,
                     start_s: float | None = None, time_channel: str | None = None) -> Path:
    """An NI DAQ's TDMS file of the load cell in volts (``volts_per_n·F + offset_v``).

    Without ``time_channel`` the channel is a waveform: ``wf_increment`` is the mean sample
    period and ``wf_start_time`` the time of the first sample (``start_s``, Unix seconds) or
    LabVIEW's 1904 epoch (``None``: DAQ software without a clock writes that, meaning "no start
    time"); with it, the sample times [s from the first sample] are a channel of the group."""
    path = Path(path)
    t = np.asarray(stream.t_s, dtype=np.float64)
    volts = volts_per_n * np.asarray(stream.force_n, dtype=np.float64) + offset_v
    props: dict[str, Any] = {"unit_string": "V", "NI_ChannelName": channel}
    objects = []
    if time_channel is None:
        start = (np.datetime64("1904-01-01T00:00:00", "us") if start_s is None else
                 np.datetime64(round(start_s * 1e6), "us"))
        props.update(wf_start_time=start, wf_increment=float(np.mean(np.diff(t))),
                     wf_start_offset=0.0, wf_samples=len(t))
    else:
        objects.append(ChannelObject(group, time_channel, t - t[0], properties={
            "unit_string": "s"}))
    objects.append(ChannelObject(group, channel, volts, properties=props))
    with TdmsWriter(path) as writer:
        writer.write_segment([GroupObject(group, properties={"description": "DAQ load cell"}),
                              *objects])
    return path


def write_epos_csv(path: str | Path, stream: JointStream, motor: MotorParams, *, qc0: int,
                   delimiter: str = ";", time_ms: bool = True,
                   columns: tuple[str, str, str, str] = ("Time [ms]", "Position [qc]",
                                                         "Velocity [rpm]", "Current [mA]"),
                   ) -> Path:
    """A motor as an EPOS logger's own CSV export writes it: its column names, ``delimiter``,
    time in ms, position in quadrature counts (int32, wrapping) from ``qc0`` at θ = 0."""
    path = Path(path)
    t, qc, rpm, ma = _joint_rows(stream, motor, qc0, quantise=True)
    times = [f"{v * 1000.0:.3f}" if time_ms else f"{v:.6f}" for v in t]
    _write_text_delimited(path, delimiter.join(columns),
                          [times, [str(int(v)) for v in qc], [_num(v, 3) for v in rpm],
                           [_num(v, 2) for v in ma]], delimiter)
    return path


def write_daq_csv(path: str | Path, stream: WrenchStream, *, daq_offset_s: float = 0.0,
                  delimiter: str = ";", per_newton: float = 1.0,
                  columns: tuple[str, str] = ("t_ms", "force"), time_ms: bool = True) -> Path:
    """A DAQ's CSV of the load cell on its own clock (``t_daq = t − daq_offset_s``)."""
    path = Path(path)
    t = np.asarray(stream.t_s, dtype=float) - daq_offset_s
    times = [f"{v * 1000.0:.4f}" if time_ms else f"{v:.7f}" for v in t]
    _write_text_delimited(path, delimiter.join(columns),
                          [times, [_num(per_newton * v, 5) for v in stream.force_n]], delimiter)
    return path


def _write_text_delimited(path: Path, header: str, columns: list[list[str]],
                          delimiter: str) -> None:
    lines = [header]
    lines.extend(delimiter.join(row) for row in zip(*columns, strict=True))
    path.write_text("\n".join(lines) + "\n")
