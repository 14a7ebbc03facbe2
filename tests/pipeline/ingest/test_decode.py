"""Bulk field decoding gives exactly what rosbags' deserializer gives, message for message."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from rigtwin.pipeline.emulation.logwriters import (
    Recording,
    driver_typestore,
    motor_joint_topics,
    ros2_control_topics,
    write_ros1,
    write_rosbag2,
)
from rigtwin.pipeline.ingest.batch import ingest
from rigtwin.pipeline.ingest.decode import decode_fields, decode_joint_states, decode_wrenches
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest
from rigtwin.twin.params import RigParams


@pytest.mark.parametrize("ros1", [False, True])
def test_mixed_layouts_match_rosbags(ros1: bool) -> None:
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    js, header = ts.types["sensor_msgs/msg/JointState"], ts.types["std_msgs/msg/Header"]
    time = ts.types["builtin_interfaces/msg/Time"]
    rng = np.random.default_rng(1)
    msgs = []
    for i in range(60):
        names = [["robot_joint"], ["other", "robot_joint"], ["robot_joint"]][i % 3]
        frame = "" if i % 4 else "base_link"
        n = len(names)
        kw = {"seq": i} if ros1 else {}
        msgs.append(js(header=header(stamp=time(sec=100 + i, nanosec=i * 1000), frame_id=frame,
                                     **kw), name=names, position=rng.normal(size=n),
                       velocity=rng.normal(size=n) if i % 5 else np.zeros(0),
                       effort=rng.normal(size=n) if i % 2 else np.zeros(0)))
    serialize = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    deserialize = ts.deserialize_ros1 if ros1 else ts.deserialize_cdr
    raws = [bytes(serialize(m, "sensor_msgs/msg/JointState")) for m in msgs]

    def des(raw: bytes) -> object:
        return deserialize(raw, "sensor_msgs/msg/JointState")

    bulk = decode_joint_states(raws, ros1=ros1, joint="robot_joint", deserialize=des)
    plain = decode_joint_states(raws, ros1=ros1, joint="robot_joint", deserialize=des, bulk=False)
    assert bulk.bulk > 30
    assert plain.bulk == 0
    for field in ("stamp_ns", "position", "velocity", "effort"):
        np.testing.assert_array_equal(getattr(bulk, field), getattr(plain, field))
    j = [list(m.name).index("robot_joint") for m in msgs]
    np.testing.assert_array_equal(bulk.position, [m.position[k] for m, k in zip(msgs, j,
                                                                                strict=True)])
    assert (bulk.stamp_ns[1] == 101 * 10**9 + 1000)
    wrench = ts.types["geometry_msgs/msg/WrenchStamped"]
    vec, wr = ts.types["geometry_msgs/msg/Vector3"], ts.types["geometry_msgs/msg/Wrench"]
    raws = [bytes(serialize(wrench(header=m.header, wrench=wr(force=vec(x=float(i), y=0.0,
                                                                       z=0.0),
                                                             torque=vec(x=0.0, y=0.0, z=0.0))),
                            "geometry_msgs/msg/WrenchStamped")) for i, m in enumerate(msgs)]
    got = decode_wrenches(raws, ros1=ros1, deserialize=lambda r: deserialize(
        r, "geometry_msgs/msg/WrenchStamped"))
    np.testing.assert_array_equal(got.force_x, np.arange(60.0))
    assert got.bulk == 60


def test_ingest_bulk_equals_rosbags(tmp_path: Path, campaign: Callable[..., Path],
                                    recording: Recording) -> None:
    write_rosbag2(tmp_path / "logs" / "sq", recording)
    write_ros1(tmp_path / "logs" / "x.bag", recording)
    manifest = load_manifest(campaign(["logs/sq", "logs/x.bag"]))
    ingest(manifest, tmp_path / "bulk", progress=False)
    ingest(manifest, tmp_path / "plain", progress=False, decode="rosbags")
    a = {r.meta.log: r.table for r in read_logs(tmp_path / "bulk")}
    b = {r.meta.log: r.table for r in read_logs(tmp_path / "plain")}
    assert a.keys() == b.keys() == {"logs/sq", "logs/x.bag"}
    for log in a:
        assert a[log].equals(b[log])


@pytest.mark.parametrize("ros1", [False, True])
def test_any_message_type_decodes_in_bulk_as_rosbags_does(ros1: bool,
                                                          recording: Recording) -> None:
    """Custom messages (MotorState), a /joint_states whose joints change order and NaN-padded
    wrenches: every layout in bulk, value for value what rosbags' deserializer gives."""
    ts = driver_typestore(ros1)
    serialize = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    deserialize = ts.deserialize_ros1 if ros1 else ts.deserialize_cdr
    topics = [*ros2_control_topics(ts, recording, ros1=ros1),
              *motor_joint_topics(ts, recording, RigParams(), style="motor_state", ros1=ros1)]
    cases = [(topics[0], ("position", "velocity", "effort"), "plate_pinion_joint"),
             (topics[1], ("wrench.force.z", "wrench.force.x"), None),
             (topics[2], ("position", "velocity", "current"), None)]
    for tm, paths, joint in cases:
        raws = [bytes(serialize(m, tm.msgtype)) for m in tm.messages[:1500]]

        def des(raw: bytes, msgtype: str = tm.msgtype) -> object:
            return deserialize(raw, msgtype)

        kwargs = {"msgtype": tm.msgtype, "fielddefs": ts.fielddefs, "ros1": ros1,
                  "paths": paths, "deserialize": des, "joint": joint}
        bulk = decode_fields(raws, **kwargs)  # type: ignore[arg-type]
        plain = decode_fields(raws, bulk=False, **kwargs)  # type: ignore[arg-type]
        assert bulk.bulk == len(raws), tm.topic
        assert plain.bulk == 0
        for path in paths:
            np.testing.assert_array_equal(bulk.values[path], plain.values[path])
        assert bulk.stamp_ns is not None
        assert plain.stamp_ns is not None
        np.testing.assert_array_equal(bulk.stamp_ns, plain.stamp_ns)
        if joint is not None:  # the joints came in three orders: three layouts, all in bulk
            assert len(bulk.names) == 3
            assert bulk.names == plain.names
