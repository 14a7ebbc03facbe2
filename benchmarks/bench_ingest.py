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
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from nptdms import ChannelObject, GroupObject, TdmsFile, TdmsWriter
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from rigtwin.pipeline.emulation.logwriters import recording_from_signals, write_rosbag2
from rigtwin.pipeline.ingest.batch import ingest_log
from rigtwin.pipeline.ingest.files import read_file_signal
from rigtwin.pipeline.storage.manifest import Channel, load_manifest
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical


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


BENCHMARKS = [("ingest_vs_anyreader", ingest_vs_anyreader),
              ("ingest_tdms_vs_nptdms", ingest_tdms_vs_nptdms)]
