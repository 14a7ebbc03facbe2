"""Writers of every rig-log form of docs/logs.md, for the emulator and round-trip tests.

A :class:`Recording` holds the three sampled streams (robot joint, environment joint, load cell)
in SI units at the pinion, each with its own sample times on the recorder's clock [s]. The
writers put them on disk exactly as the rig would:

- :func:`write_rosbag2` — a rosbag2 folder (``metadata.yaml`` + sqlite3 ``.db3`` or ``.mcap``),
- :func:`write_mcap` — a bare ``.mcap`` file (the storage file of a rosbag2 MCAP folder),
- :func:`write_ros1` — a ROS 1 ``.bag``,
- :func:`write_csv_trio` — ``robot.csv``, ``environment.csv``, ``load_cell.csv`` with the EPOS
  units (quadrature counts as a wrapping int32, rpm, mA) and the DAQ's own clock.

Bags are written with rosbags' writers and typestores (never by hand). ``header.stamp`` carries
the sample time; the bag's receive time is ``Recording.*_receive_s`` (defaults to the stamp).
"""

from __future__ import annotations

import math
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from rigtwin.pipeline.emulation.mcap_crc import set_chunk_crcs
from rigtwin.pipeline.ingest.convert import wrap_difference
from rigtwin.twin.params import MotorParams, RigParams
from rigtwin.twin.signals import Signals

__all__ = [
    "DEFAULT_TOPICS",
    "JOINT_STATE",
    "WRENCH_STAMPED",
    "JointStream",
    "Recording",
    "WrenchStream",
    "recording_from_signals",
    "write_csv_trio",
    "write_mcap",
    "write_ros1",
    "write_rosbag2",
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
