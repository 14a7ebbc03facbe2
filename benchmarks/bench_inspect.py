"""``inspect_rss_vs_ingest``: peak resident memory of ``rigtwin inspect`` ÷ that of
``rigtwin ingest``, on the same bag with a camera topic, in this run (goal ≤ 1.5).

The bag is a rosbag2 MCAP folder (the default storage since Iron) of the rig's three 1 kHz topics
from Model 2 beside a ``sensor_msgs/Image`` topic (640×480 mono8 at 30 Hz, 300 KiB a message):
about 120 MB for 13 s (``--quick``: 3.5 s at 10 Hz, about 11 MB). ``inspect`` reads every topic,
the camera's included, and ingests its proposal on the bag before printing it; ``ingest`` reads
the rig's topics only. Each runs as its own process and the kernel's accounting of that child
(``os.wait4``) gives its peak RSS. A reader that held a topic's bytes would make the ratio grow
with the camera's size; streaming keeps it near 1.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from rigtwin.pipeline.emulation.logwriters import (
    TopicMessages,
    driver_typestore,
    recording_from_signals,
    ros2_control_topics,
    write_bag,
)
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical

_MANIFEST = """[campaign]
name = "bench"

[channels.robot]
topic = "/joint_states"
joint = "robot_pinion_joint"

[channels.environment]
topic = "/joint_states"
joint = "plate_pinion_joint"

[channels.load_cell]
topic = "/force_torque_sensor_broadcaster/wrench"
field = "wrench.force.z"
scale = -1.0

[[log]]
path = "logs/camera"
profile = "hyperbolic"
eta = 1.0
"""


def _camera(ts: Any, t0_ns: int, seconds: float, rate_hz: float) -> TopicMessages:
    image, header = ts.types["sensor_msgs/msg/Image"], ts.types["std_msgs/msg/Header"]
    stamp = ts.types["builtin_interfaces/msg/Time"]
    rng = np.random.default_rng(0)
    n = int(seconds * rate_hz)
    t = t0_ns + (np.arange(n) * (1e9 / rate_hz)).astype(np.int64)
    frame = rng.integers(0, 255, 640 * 480, dtype=np.uint8)
    messages = [image(header=header(stamp=stamp(sec=int(k // 10**9), nanosec=int(k % 10**9)),
                                    frame_id="camera"),
                      height=480, width=640, encoding="mono8", is_bigendian=0, step=640,
                      data=np.roll(frame, i)) for i, k in enumerate(t)]
    return TopicMessages(topic="/camera/image_raw", msgtype="sensor_msgs/msg/Image",
                         receive_ns=t, messages=messages)


def _write(root: Path, quick: bool) -> Path:
    rig = RigParams()
    seconds, rate = (3.5, 10.0) if quick else (13.0, 30.0)
    signals = simulate_physical(rig, Hyperbolic(eta=1.0), duration_s=seconds)
    rec = recording_from_signals(signals, t0_s=1000.0)
    ts = driver_typestore(False)
    topics = [*ros2_control_topics(ts, rec), _camera(ts, 1000 * 10**9, seconds, rate)]
    (root / "logs").mkdir(parents=True)
    write_bag(root / "logs" / "camera", topics, form="rosbag2-mcap", ts=ts)
    (root / "campaign.toml").write_text(_MANIFEST)
    return root


def _rss_mb(args: list[str]) -> float:
    proc = subprocess.Popen([sys.executable, "-m", "rigtwin.pipeline.cli", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    assert proc.stderr is not None
    err = proc.stderr.read().decode()
    proc.stderr.close()
    if proc.returncode != 0:
        raise RuntimeError(f"rigtwin {args[0]} failed ({proc.returncode}): {err[-2000:]}")
    return usage.ru_maxrss / 1024.0


def inspect_rss_vs_ingest(quick: bool) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="bench_inspect_") as tmp:
        root = _write(Path(tmp), quick)
        bag = root / "logs" / "camera"
        size = sum(p.stat().st_size for p in bag.iterdir())
        inspect = _rss_mb(["inspect", str(bag)])
        ingest = _rss_mb(["ingest", str(root / "campaign.toml"), "--dataset",
                          str(root / "ds"), "--quiet"])
    return {"value": round(inspect, 1), "unit": f"MB peak RSS of inspect, {size / 1e6:.0f} MB "
            "bag with a camera topic", "baseline": round(ingest, 1),
            "ratio": round(inspect / ingest, 3), "goal": "<= 1.5"}


BENCHMARKS = [("inspect_rss_vs_ingest", inspect_rss_vs_ingest)]
