"""``ingest_vs_anyreader``: messages/s of rigtwin ingest ÷ a plain rosbags loop, same bag, same run;
``ingest_tdms_vs_nptdms``: samples/s of rigtwin's TDMS channel read ÷ a plain npTDMS read.

The bag is a 1 kHz ROS 2 rosbag2 (sqlite3) of the three topics, made here from Model 2. The
baseline opens it with ``AnyReader`` and deserializes every message (``reader.deserialize``), the
loop any script would write; ingest reads the same bag and goes on to check, resample, split
collisions and write the Parquet file. Each side runs alternately ``repeats`` times; the ratio of
the medians is reported (goal ≥ 1.0).

The TDMS file is a DAQ's: a group with the load cell's waveform channel (volts) beside three
more channels. The baseline reads it the plain way (``TdmsFile.read(path)[group][channel][:]``);
rigtwin's read (``read_file_signal``: the channel, its waveform times, checks) runs on the same
file alternately; goal ≥ 0.8.

``ingest_rss_mb_1h_bag``: peak resident memory [MB] of a ``rigtwin ingest`` process on a 1 h,
1 kHz rosbag2 (sqlite3) log of the three topics (3.6 M messages each), read from the kernel's
accounting of that process alone (``os.wait4`` in a small launcher, so the benchmark's own
memory before ``exec`` is not counted); the baseline is the same ingest of a 10 min log, so
``value ≈ baseline`` says memory does not grow with the log's length; goal ≤ 500 MB.
``ingest_csv_linearity``: time of ``ingest_log`` on a 60 min CSV trio ÷ 6 × its time on a 10 min
one, in this run; goal ≤ 1.5 (1.0 is linear). ``--quick`` uses 6 and 1 min (RSS: 6 min against
1 min).

The long logs are an emulated minute of Model 2 (59 strikes) tiled end to end, written with
rosbags' writer (CDR messages of the shipped writers' layout, their numbers patched per message)
and ``write_csv_trio`` one tile at a time; they are cached in the system's temporary folder
(``rigtwin-bench-longlogs``), since writing an hour takes minutes.
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from nptdms import ChannelObject, GroupObject, TdmsFile, TdmsWriter
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

from rigtwin.pipeline.emulation.logwriters import (
    DEFAULT_TOPICS,
    JOINT_NAMES,
    JOINT_STATE,
    WRENCH_STAMPED,
    recording_from_signals,
    write_csv_trio,
    write_rosbag2,
)
from rigtwin.pipeline.ingest.batch import ingest_log
from rigtwin.pipeline.ingest.decode import message_layout
from rigtwin.pipeline.ingest.files import read_file_signal
from rigtwin.pipeline.storage.manifest import Channel, load_manifest
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical
from rigtwin.twin.signals import SIGNAL_COLUMNS, Signals


def _baseline(bag: Path) -> int:
    count = 0
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            count += 1
    return count


def ingest_vs_anyreader(quick: bool) -> dict[str, Any]:
    rig = RigParams()
    duration = 5.0 if quick else 20.0
    repeats = 3 if quick else 5
    signals = simulate_physical(rig, Hyperbolic(eta=1.0), duration_s=duration)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        write_rosbag2(root / "logs" / "bag", recording_from_signals(signals, t0_s=1000.0))
        (root / "campaign.toml").write_text(
            '[campaign]\nname = "bench"\n\n[[log]]\npath = "logs/bag"\nprofile = "hyperbolic"\n'
            "eta = 1.0\n")
        manifest = load_manifest(root / "campaign.toml")
        n = 3 * len(signals)
        ours, theirs = [], []
        for k in range(repeats):
            t0 = time.perf_counter()
            assert _baseline(root / "logs" / "bag") == n
            theirs.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            result = ingest_log(manifest, manifest.logs[0], root / f"ds{k}")
            ours.append(time.perf_counter() - t0)
            assert result.status == "written", result.problems
    value = n / statistics.median(ours)
    baseline = n / statistics.median(theirs)
    return {"value": round(value), "unit": "messages/s", "baseline": round(baseline),
            "ratio": round(value / baseline, 3), "goal": ">= 1.0"}


def _tdms(path: Path, n: int) -> None:
    rng = np.random.default_rng(0)
    props = {"wf_start_time": np.datetime64("2026-03-01T10:00:00", "us"),
             "wf_increment": 1e-3, "wf_start_offset": 0.0, "unit_string": "V"}
    channels = [ChannelObject("Load cell", name, rng.normal(size=n), properties=props)
                for name in ("Force", "Bridge excitation", "Temperature", "Spare")]
    with TdmsWriter(path) as writer:
        for k in range(0, n, n // 8):  # a DAQ writes in segments
            writer.write_segment([GroupObject("Load cell"),
                                  *[ChannelObject("Load cell", c.channel, c.data[k:k + n // 8],
                                                  properties=props) for c in channels]])


def ingest_tdms_vs_nptdms(quick: bool) -> dict[str, Any]:
    n = 400_000 if quick else 2_000_000
    repeats = 5 if quick else 7
    channel = Channel(signal="load_cell", origin="bench", settings={
        "file": "daq.tdms", "group": "Load cell", "channel": "Force", "unit": "V",
        "scale": 20.0})
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        _tdms(root / "daq.tdms", n)
        ours, theirs = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            data = TdmsFile.read(root / "daq.tdms")["Load cell"]["Force"][:]
            theirs.append(time.perf_counter() - t0)
            assert len(data) == n
            t0 = time.perf_counter()
            got, problems, _ = read_file_signal(root, channel, "bench")
            ours.append(time.perf_counter() - t0)
            assert got is not None
            assert not problems
            assert len(got.t_ns) == n
    value = n / statistics.median(ours)
    baseline = n / statistics.median(theirs)
    return {"value": round(value), "unit": "samples/s", "baseline": round(baseline),
            "ratio": round(value / baseline, 3), "goal": ">= 0.8"}


_CACHE = Path(tempfile.gettempdir()) / "rigtwin-bench-longlogs"
_FORMAT = 1
"""Bumped when the cached long logs would be written differently."""
_T0_S = 1000
_MANIFEST = ('[campaign]\nname = "long"\n\n[[log]]\npath = "log"\nprofile = "hyperbolic"\n'
             "eta = 1.0\n")


def _minute() -> Signals:
    cached = _CACHE / f"minute-v{_FORMAT}.npz"
    if cached.is_file():
        with np.load(cached) as data:
            return Signals(**{name: data[name] for name in SIGNAL_COLUMNS})
    rig = RigParams()
    minute = simulate_physical(rig, Hyperbolic(eta=1.0),
                               duration_s=rig.trajectory.duration_for(59))
    _CACHE.mkdir(parents=True, exist_ok=True)
    work = cached.with_name(f".{cached.stem}.{os.getpid()}.npz")
    np.savez(work, **minute.columns())
    work.rename(cached)
    return minute


def _tiles(minute: Signals, seconds: int) -> list[tuple[int, int, int]]:
    """``(first sample, sample in the minute, count)`` of each piece of a ``seconds`` log."""
    n_total, period = seconds * 1000, len(minute)
    return [(k, 0, min(period, n_total - k)) for k in range(0, n_total, period)]


def _templates(ts: Any) -> dict[str, tuple[bytes, dict[str, int]]]:
    """One serialized message per stream, as the shipped writers make them, and the byte
    offsets of the numbers patched per message."""
    vector = ts.types["geometry_msgs/msg/Vector3"]
    stamp = ts.types["builtin_interfaces/msg/Time"](sec=1, nanosec=1)
    out = {}
    for name in ("robot", "environment"):
        msg = ts.types[JOINT_STATE](
            header=ts.types["std_msgs/msg/Header"](stamp=stamp, frame_id=""),
            name=[JOINT_NAMES[name]], position=np.array([1.0]), velocity=np.array([1.0]),
            effort=np.array([1.0]) if name == "robot" else np.zeros(0))
        out[name] = ts.serialize_cdr(msg, JOINT_STATE), JOINT_STATE
    zero = vector(x=0.0, y=0.0, z=0.0)
    msg = ts.types[WRENCH_STAMPED](
        header=ts.types["std_msgs/msg/Header"](stamp=stamp, frame_id="load_cell"),
        wrench=ts.types["geometry_msgs/msg/Wrench"](force=vector(x=1.0, y=0.0, z=0.0),
                                                    torque=zero))
    out["load_cell"] = ts.serialize_cdr(msg, WRENCH_STAMPED), WRENCH_STAMPED
    result = {}
    for name, (raw, msgtype) in out.items():
        layout = message_layout(bytes(raw), msgtype, ts.fielddefs, ros1=False)
        assert layout is not None
        result[name] = bytes(raw), {path: at for path, (at, _, _) in layout.numbers.items()}
    return result


def _rows(raw: bytes, offsets: dict[str, int], stamp_ns: np.ndarray,
          values: dict[str, np.ndarray]) -> np.ndarray:
    rows = np.tile(np.frombuffer(raw, dtype=np.uint8), (len(stamp_ns), 1))
    parts = {"header.stamp.sec": (stamp_ns // 1_000_000_000).astype("<i4"),
             "header.stamp.nanosec": (stamp_ns % 1_000_000_000).astype("<u4"),
             **{path: v.astype("<f8") for path, v in values.items()}}
    for path, column in parts.items():
        at = offsets[path]
        rows[:, at:at + column.itemsize] = column.view(np.uint8).reshape(len(column), -1)
    return rows


def _write_long_bag(folder: Path, seconds: int) -> None:
    """A ``seconds`` long rosbag2 (sqlite3) of the three topics, one tile at a time."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    minute = _minute()
    templates = _templates(ts)
    with Ros2Writer(folder, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {name: writer.add_connection(DEFAULT_TOPICS[name], msgtype, typestore=ts)
                 for name, msgtype in (("robot", JOINT_STATE), ("environment", JOINT_STATE),
                                       ("load_cell", WRENCH_STAMPED))}
        for first, _, count in _tiles(minute, seconds):
            stamp = (_T0_S * 1_000_000_000
                     + (first + np.arange(count, dtype=np.int64)) * 1_000_000)
            cut = slice(0, count)
            rows = {
                "robot": _rows(*templates["robot"], stamp, {
                    "position[0]": minute.theta_r_rad[cut],
                    "velocity[0]": minute.omega_r_rad_s[cut],
                    "effort[0]": minute.tau_r_nm[cut]}),
                "environment": _rows(*templates["environment"], stamp, {
                    "position[0]": minute.theta_e_rad[cut],
                    "velocity[0]": minute.omega_e_rad_s[cut]}),
                "load_cell": _rows(*templates["load_cell"], stamp, {
                    "wrench.force.x": minute.force_n[cut]})}
            stamps = stamp.tolist()
            for i in range(count):  # a recorder writes in receive order
                for name in ("robot", "environment", "load_cell"):
                    writer.write(conns[name], stamps[i], rows[name][i].tobytes())


def _write_long_csv(folder: Path, seconds: int) -> None:
    """A ``seconds`` long CSV trio (``write_csv_trio`` per tile, appended)."""
    minute = _minute()
    rig = RigParams()
    folder.mkdir(parents=True)
    with tempfile.TemporaryDirectory(dir=folder.parent) as tmp:
        for k, (first, _, count) in enumerate(_tiles(minute, seconds)):
            piece = recording_from_signals(_cut(minute, count), t0_s=_T0_S + first / 1000)
            write_csv_trio(Path(tmp) / "tile", piece, rig, daq_offset_s=250.0)
            for name in ("robot.csv", "environment.csv", "load_cell.csv"):
                text = (Path(tmp) / "tile" / name).read_bytes()
                with open(folder / name, "ab") as out:
                    out.write(text if k == 0 else text.split(b"\n", 1)[1])


def _cut(minute: Signals, count: int) -> Signals:
    return Signals(**{name: np.asarray(getattr(minute, name))[:count]
                      for name in SIGNAL_COLUMNS})


def _long_log(kind: str, seconds: int) -> Path:
    """The cached campaign folder of a ``seconds`` long log (``kind`` ``bag`` or ``csv``)."""
    root = _CACHE / f"{kind}-{seconds}s-v{_FORMAT}"
    if (root / "campaign.toml").is_file():
        return root
    shutil.rmtree(root, ignore_errors=True)
    work = _CACHE / f".{root.name}.{os.getpid()}"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    (_write_long_bag if kind == "bag" else _write_long_csv)(work / "log", seconds)
    (work / "campaign.toml").write_text(_MANIFEST)
    work.rename(root)
    return root


_LAUNCHER = """
import os, subprocess, sys
child = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL)
_, status, usage = os.wait4(child.pid, 0)
print(os.waitstatus_to_exitcode(status), usage.ru_maxrss, flush=True)
"""
"""Runs the ingest and reports its exit status and peak RSS [kB]. The kernel's peak of a process
counts the memory it had before ``exec``, which for a child of the benchmark is the benchmark's
own (just after it wrote an hour's bag: gigabytes): a small interpreter started first, whose own
child the ingest is, keeps that out of the figure."""


def peak_rss_mb(command: list[str]) -> float:
    """Peak RSS [MB] of the process ``command`` alone (the kernel's count for that process,
    started by a small launcher: :data:`_LAUNCHER`); raises when it fails."""
    done = subprocess.run([sys.executable, "-c", _LAUNCHER, *command], capture_output=True,
                          text=True, check=False)
    try:
        status, maxrss_kb = (int(word) for word in done.stdout.split())
    except ValueError:
        raise RuntimeError(f"the launcher failed ({done.returncode}): {done.stderr[-2000:]}"
                           ) from None
    if status != 0:
        raise RuntimeError(f"{command[2:4]} failed ({status}): {done.stderr[-2000:]}")
    return maxrss_kb / 1024.0


def _ingest_rss_mb(campaign: Path, dataset: Path) -> float:
    """Peak RSS [MB] of one ``rigtwin ingest`` process alone (:func:`peak_rss_mb`)."""
    return peak_rss_mb([sys.executable, "-m", "rigtwin.pipeline.cli", "ingest",
                        str(campaign / "campaign.toml"), "--dataset", str(dataset), "--quiet"])


def ingest_rss_mb_1h_bag(quick: bool) -> dict[str, Any]:
    long_s, short_s = (360, 60) if quick else (3600, 600)
    with tempfile.TemporaryDirectory(prefix="bench_ingest_rss_") as tmp:
        value = _ingest_rss_mb(_long_log("bag", long_s), Path(tmp) / "long")
        baseline = _ingest_rss_mb(_long_log("bag", short_s), Path(tmp) / "short")
    return {"value": round(value, 1), "unit": f"MB peak RSS, {long_s // 60} min log",
            "baseline": round(baseline, 1), "ratio": round(value, 1), "goal": "<= 500",
            "baseline_log_min": short_s // 60}


def ingest_csv_linearity(quick: bool) -> dict[str, Any]:
    long_s, short_s = (360, 60) if quick else (3600, 600)
    logs = {s: _long_log("csv", s) for s in (long_s, short_s)}
    times: dict[int, list[float]] = {long_s: [], short_s: []}
    with tempfile.TemporaryDirectory(prefix="bench_ingest_csv_") as tmp:
        for k in range(1 if quick else 2):
            for seconds, root in logs.items():
                manifest = load_manifest(root / "campaign.toml")
                t0 = time.perf_counter()
                result = ingest_log(manifest, manifest.logs[0], Path(tmp) / f"ds{seconds}-{k}")
                times[seconds].append(time.perf_counter() - t0)
                assert result.status == "written", result.problems
    long_t, short_t = min(times[long_s]), min(times[short_s])
    factor = long_s / short_s
    return {"value": round(long_t, 2), "unit": f"s, {long_s // 60} min CSV trio",
            "baseline": round(short_t, 2), "ratio": round(long_t / (factor * short_t), 3),
            "goal": "<= 1.5"}


BENCHMARKS = [("ingest_vs_anyreader", ingest_vs_anyreader),
              ("ingest_tdms_vs_nptdms", ingest_tdms_vs_nptdms),
              ("ingest_rss_mb_1h_bag", ingest_rss_mb_1h_bag),
              ("ingest_csv_linearity", ingest_csv_linearity)]
