"""Bags as other recorders write them: QoS spelled differently in metadata.yaml and the storage,
MCAP in every layout its specification allows (written with the mcap package and
mcap-ros2-support), unrelated topics whose definitions cannot be parsed, a file cut off before its
footer. Each reads to the metrics of the same recording written the usual way, or is refused
naming its real cause."""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from rosbags.typesys import Stores, get_typestore

from rigtwin.pipeline.api import load
from rigtwin.pipeline.cli import main
from rigtwin.pipeline.emulation.logwriters import (
    DEFAULT_TOPICS,
    JOINT_STATE,
    WRENCH_STAMPED,
    Recording,
    recording_from_signals,
    write_rosbag2,
)
from rigtwin.pipeline.ingest.batch import ingest
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest
from rigtwin.twin.signals import Signals
from tests.pipeline.ingest.conftest import manifest_text

TS = get_typestore(Stores.ROS2_HUMBLE)
DATA_CAMPAIGN = Path(__file__).resolve().parents[3] / "data" / "ros2_control_campaign"
METRICS = ["peak_force_n", "peak_displacement_rad", "peak_velocity_rad_s", "rms_power_w"]


def _ingest(tmp_path: Path, campaign: Callable[..., Path], log: str,
            name: str = "ds") -> Any:
    (result,) = ingest(load_manifest(campaign([log])), tmp_path / name, progress=False)
    return result


def _metrics(dataset: Path) -> pd.DataFrame:
    trials = load(dataset, trials=True)
    return trials[METRICS].reset_index(drop=True)


def _same_metrics(a: Path, b: Path) -> None:
    ours, theirs = _metrics(a), _metrics(b)
    assert len(ours) == len(theirs) == 3
    for column in METRICS:
        scale = float(np.abs(theirs[column]).max())
        np.testing.assert_allclose(ours[column], theirs[column], rtol=0, atol=1e-9 * scale)


@pytest.fixture(scope="session")
def reference(tmp_path_factory: pytest.TempPathFactory, signals: Signals) -> Path:
    """The recording written the usual way (rosbags' rosbag2 writer) and ingested, once."""
    root = tmp_path_factory.mktemp("reference")
    write_rosbag2(root / "logs" / "ref", recording_from_signals(signals, t0_s=1000.0))
    (root / "campaign.toml").write_text(manifest_text(["logs/ref"]))
    (result,) = ingest(load_manifest(root / "campaign.toml"), root / "ds", progress=False)
    assert result.status == "written", result.problems
    return root / "ds"


def _notes(dataset: Path) -> dict[str, Any]:
    (record,) = read_logs(dataset)
    return dict(record.meta.quality["notes"])


# ------------------------------------------------------------------ metadata.yaml's QoS

FOXY_QOS = ("- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n"
            "    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n"
            "    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n"
            "    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false")


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
@pytest.mark.parametrize("spelling", ["string", "list"])
def test_qos_spelled_differently_in_metadata(storage: str, spelling: str, tmp_path: Path,
                                             campaign: Callable[..., Path],
                                             recording: Recording, reference: Path) -> None:
    """A folder re-indexed on another distribution: metadata.yaml's QoS (a YAML string as Foxy
    writes it, or a list as Jazzy does) differs from the storage's; every message is read."""
    from ruamel.yaml import YAML

    bag = write_rosbag2(tmp_path / "logs" / "bag", recording, storage=storage)
    meta = bag / "metadata.yaml"
    data = YAML(typ="safe").load(meta.read_text())
    for item in data["rosbag2_bagfile_information"]["topics_with_message_count"]:
        topic = item["topic_metadata"]
        topic["offered_qos_profiles"] = FOXY_QOS if spelling == "string" else \
            YAML(typ="safe").load(FOXY_QOS)
        topic["type_description_hash"] = "RIHS01_" + "0" * 64
    data["rosbag2_bagfile_information"]["version"] = 10
    with meta.open("w") as handle:
        YAML(typ="safe").dump(data, handle)
    result = _ingest(tmp_path, campaign, "logs/bag")
    assert result.status == "written", result.problems
    _same_metrics(tmp_path / "ds", reference)
    assert "storage read directly" in _notes(tmp_path / "ds")["reader"] or storage == "mcap"


# ------------------------------------------------------------------------ MCAP layouts

def _definition(msgtype: str) -> bytes:
    return TS.generate_msgdef(msgtype, ros_version=2)[0].encode()


def _rows(recording: Recording) -> list[tuple[int, str, str, bytes]]:
    """(receive ns, topic, type, CDR bytes) in receive order, as a recorder writes them."""
    rows = []
    js, header, stamp = TS.types[JOINT_STATE], TS.types["std_msgs/msg/Header"], \
        TS.types["builtin_interfaces/msg/Time"]
    vec, wrench, stamped = (TS.types["geometry_msgs/msg/Vector3"],
                            TS.types["geometry_msgs/msg/Wrench"], TS.types[WRENCH_STAMPED])

    def hdr(t: float, frame: str) -> Any:
        ns = round(t * 1e9)
        return header(stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame)

    names = {"robot": "robot_joint", "environment": "environment_joint"}
    for name in ("robot", "environment"):
        s = getattr(recording, name)
        for i in range(len(s.t_s)):
            effort = np.zeros(0) if s.effort_nm is None else np.array([s.effort_nm[i]])
            msg = js(header=hdr(float(s.t_s[i]), ""), name=[names[name]],
                     position=np.array([s.theta_rad[i]]), velocity=np.array([s.omega_rad_s[i]]),
                     effort=effort)
            rows.append((round(float(s.t_s[i]) * 1e9), DEFAULT_TOPICS[name], JOINT_STATE,
                         bytes(TS.serialize_cdr(msg, JOINT_STATE))))
    lc = recording.load_cell
    assert lc is not None
    zero = vec(x=0.0, y=0.0, z=0.0)
    for i in range(len(lc.t_s)):
        msg = stamped(header=hdr(float(lc.t_s[i]), "load_cell"),
                      wrench=wrench(force=vec(x=float(lc.force_n[i]), y=0.0, z=0.0),
                                    torque=zero))
        rows.append((round(float(lc.t_s[i]) * 1e9), DEFAULT_TOPICS["load_cell"], WRENCH_STAMPED,
                     bytes(TS.serialize_cdr(msg, WRENCH_STAMPED))))
    rows.sort(key=lambda r: r[0])
    return rows


def write_with_mcap(path: Path, recording: Recording, *, extra: tuple[tuple[str, str, str, bytes,
                                                                            bytes], ...] = (),
                    schema_encodings: dict[str, str] | None = None,
                    **options: Any) -> Path:
    """The recording as an MCAP written by the mcap package's writer with ``options`` (the
    layouts rosbag2's storage options give); ``extra``: (topic, type, schema encoding, schema
    text, one message) topics of other nodes, one message each."""
    schema_encodings = schema_encodings or {}
    with path.open("wb") as handle:
        writer = McapWriter(handle, **options)
        writer.start(profile="ros2", library="test")
        channels = {}
        for topic, msgtype in ((DEFAULT_TOPICS["robot"], JOINT_STATE),
                               (DEFAULT_TOPICS["environment"], JOINT_STATE),
                               (DEFAULT_TOPICS["load_cell"], WRENCH_STAMPED)):
            sid = writer.register_schema(msgtype, schema_encodings.get(topic, "ros2msg"),
                                         _definition(msgtype))
            channels[topic] = writer.register_channel(topic, "cdr", sid)
        rows = _rows(recording)
        for topic, msgtype, encoding, text, _raw in extra:
            sid = writer.register_schema(msgtype, encoding, text)
            channels[topic] = writer.register_channel(topic, "cdr", sid)
        for topic, _msgtype, _encoding, _text, raw in extra:
            rows.insert(len(rows) // 2, (rows[len(rows) // 2][0], topic, "", raw))
        for seq, (t, topic, _msgtype, raw) in enumerate(rows):
            writer.add_message(channels[topic], log_time=t, data=raw, publish_time=t,
                               sequence=seq)
        writer.finish()
    return path


LAYOUTS: dict[str, dict[str, Any]] = {
    "default": {},
    "no_message_index": {"index_types": IndexType.ALL & ~IndexType.MESSAGE},
    "chunk_index_only": {"index_types": IndexType.CHUNK},
    "no_index": {"index_types": IndexType.NONE},
    "no_repeated_channels": {"repeat_channels": False},
    "no_repeated_schemas": {"repeat_schemas": False},
    "no_summary_records": {"repeat_channels": False, "repeat_schemas": False,
                           "use_statistics": False, "use_summary_offsets": False,
                           "index_types": IndexType.NONE},
    "unchunked": {"use_chunking": False},
    "lz4_small_chunks": {"compression": CompressionType.LZ4, "chunk_size": 4096},
    "uncompressed": {"compression": CompressionType.NONE},
}


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_mcap_layouts(layout: str, tmp_path: Path, campaign: Callable[..., Path],
                      recording: Recording, reference: Path) -> None:
    write_with_mcap(tmp_path / "logs" / "x.mcap", recording, **LAYOUTS[layout])
    result = _ingest(tmp_path, campaign, "logs/x.mcap")
    assert result.status == "written", result.problems
    assert result.flags == []
    _same_metrics(tmp_path / "ds", reference)
    assert _notes(tmp_path / "ds")["reader"].startswith("mcap (the official MCAP package")


def test_mcap_ros2_support_writer(tmp_path: Path, campaign: Callable[..., Path],
                                  recording: Recording, reference: Path) -> None:
    """mcap-ros2-support's own writer (its own CDR serializer, from plain dicts)."""
    from mcap_ros2.writer import Writer as Ros2McapWriter

    path = tmp_path / "logs" / "x.mcap"
    with path.open("wb") as handle:
        writer = Ros2McapWriter(handle)
        schemas = {t: writer.register_msgdef(t, _definition(t).decode())
                   for t in (JOINT_STATE, WRENCH_STAMPED)}
        for t, topic, msgtype, raw in _rows(recording):
            msg = TS.deserialize_cdr(raw, msgtype)
            stamp = {"sec": msg.header.stamp.sec, "nanosec": msg.header.stamp.nanosec}
            header = {"stamp": stamp, "frame_id": msg.header.frame_id}
            if msgtype == JOINT_STATE:
                body: dict[str, Any] = {"header": header, "name": list(msg.name),
                                        "position": msg.position.tolist(),
                                        "velocity": msg.velocity.tolist(),
                                        "effort": msg.effort.tolist()}
            else:
                f = msg.wrench.force
                body = {"header": header, "wrench": {
                    "force": {"x": f.x, "y": f.y, "z": f.z},
                    "torque": {"x": 0.0, "y": 0.0, "z": 0.0}}}
            writer.write_message(topic, schemas[msgtype], body, log_time=t, publish_time=t)
        writer.finish()
    result = _ingest(tmp_path, campaign, "logs/x.mcap")
    assert result.status == "written", result.problems
    _same_metrics(tmp_path / "ds", reference)


# ----------------------------------------------------------- topics that cannot be parsed

SERVICE_EVENT = ("rcl_interfaces/srv/GetParameters_Event", "ros2msg",
                 b"string[] names\n---\nParameterValue[] values\n")
UNKNOWN = ("vendor/msg/Blob", "unknown", b"\x00\x01binary schema")


def test_unparseable_unrelated_topics_are_skipped_and_named(
        tmp_path: Path, campaign: Callable[..., Path], recording: Recording,
        reference: Path) -> None:
    raw = b"\x00\x01\x00\x00" + b"\x00" * 8
    extra = (("/node/get_parameters/_service_event", *SERVICE_EVENT, raw),
             ("/vendor/blob", *UNKNOWN, raw))
    write_with_mcap(tmp_path / "logs" / "x.mcap", recording, extra=extra)
    result = _ingest(tmp_path, campaign, "logs/x.mcap")
    assert result.status == "written", result.problems
    _same_metrics(tmp_path / "ds", reference)
    unreadable = _notes(tmp_path / "ds")["unreadable_topics"]
    assert "service definition" in unreadable["/node/get_parameters/_service_event"]
    assert "schema encoding 'unknown'" in unreadable["/vendor/blob"]


def test_unparseable_rig_topic_is_refused_naming_it(
        tmp_path: Path, campaign: Callable[..., Path], recording: Recording) -> None:
    write_with_mcap(tmp_path / "logs" / "x.mcap", recording,
                    schema_encodings={DEFAULT_TOPICS["load_cell"]: "unknown"})
    result = _ingest(tmp_path, campaign, "logs/x.mcap")
    assert result.status == "refused"
    (problem,) = result.problems
    assert "topic '/load_cell/wrench' (load_cell) cannot be read: its schema encoding " \
           "'unknown' is not a ROS message definition" in problem
    assert "corrupt" not in problem


# ----------------------------------------------------------------------- crash-left MCAP

def _cut_before_footer(path: Path) -> int:
    """Cut the file where a killed recorder leaves it: after its last chunk (every chunk
    intact, no message index, summary or footer). Return the file's new length."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    end = 0
    with path.open("rb") as handle:
        for record in StreamReader(handle, emit_chunks=True).records:
            if isinstance(record, Chunk):
                end = handle.tell()
    data = path.read_bytes()
    path.write_bytes(data[:end])
    return end


def test_crash_left_mcap_is_recovered(tmp_path: Path, campaign: Callable[..., Path],
                                      recording: Recording, reference: Path) -> None:
    path = write_with_mcap(tmp_path / "logs" / "x.mcap", recording, chunk_size=65536,
                           index_types=IndexType.CHUNK)
    _cut_before_footer(path)
    result = _ingest(tmp_path, campaign, "logs/x.mcap")
    assert result.status == "written", result.problems
    assert "recovered" in result.flags
    recovered = _notes(tmp_path / "ds")["recovered"]
    assert recovered["bytes_lost"] == 0
    assert recovered["messages_read"] == 3 * 3301
    _same_metrics(tmp_path / "ds", reference)


def test_mcap_cut_inside_a_chunk_keeps_the_intact_ones(
        tmp_path: Path, campaign: Callable[..., Path], recording: Recording) -> None:
    path = write_with_mcap(tmp_path / "logs" / "x.mcap", recording, chunk_size=32768)
    end = _cut_before_footer(path)
    path.write_bytes(path.read_bytes()[:end - 5000])  # the last chunk half written
    result = _ingest(tmp_path, campaign, "logs/x.mcap")
    assert result.status == "written", result.problems
    assert "recovered" in result.flags
    recovered = _notes(tmp_path / "ds")["recovered"]
    assert recovered["bytes_lost"] > 0
    assert 0 < recovered["messages_read"] < 3 * 3301


# ------------------------------------------------------------------ forms and refusals

def test_mcap_zstd_file_is_labelled_mcap(tmp_path: Path, campaign: Callable[..., Path],
                                         recording: Recording, reference: Path) -> None:
    """A rosbag2 MCAP folder compressed whole-file (``compression_mode: file``)."""
    import importlib

    try:
        zstd = importlib.import_module("compression.zstd")
    except ImportError:
        zstd = importlib.import_module("backports.zstd")

    bag = write_rosbag2(tmp_path / "src", recording, storage="mcap")
    folder = tmp_path / "logs" / "bag"
    folder.mkdir()
    (storage,) = bag.glob("*.mcap")
    (folder / f"{storage.name}.zstd").write_bytes(zstd.compress(storage.read_bytes()))
    meta = (bag / "metadata.yaml").read_text()
    meta = re.sub(r"compression_mode: .*", "compression_mode: FILE", meta)
    meta = re.sub(r"compression_format: .*", "compression_format: zstd", meta)
    meta = meta.replace(f"- {storage.name}", f"- {storage.name}.zstd")
    (folder / "metadata.yaml").write_text(meta)
    result = _ingest(tmp_path, campaign, "logs/bag")
    assert result.status == "written", result.problems
    assert result.form == "rosbag2-mcap"
    _same_metrics(tmp_path / "ds", reference)


def test_unsupported_mcap_profile_says_so(tmp_path: Path, campaign: Callable[..., Path],
                                          capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "logs" / "x.mcap"
    with path.open("wb") as handle:
        writer = McapWriter(handle)
        writer.start(profile="protobuf", library="test")
        writer.finish()
    code = main(["ingest", str(campaign(["logs/x.mcap"])), "--dataset", str(tmp_path / "ds"),
                 "--quiet"])
    err = capsys.readouterr().err
    assert code == 1
    assert "its MCAP profile is 'protobuf'; rigtwin reads the ros2 (and ros1) profile" in err
    assert "corrupt" not in err


def test_empty_topics_are_named_when_needed(tmp_path: Path, campaign: Callable[..., Path],
                                            recording: Recording) -> None:
    from dataclasses import replace

    write_rosbag2(tmp_path / "logs" / "bag", replace(recording, load_cell=None))
    # a declared, empty load-cell topic: the recorder subscribed, nothing was published
    shutil.rmtree(tmp_path / "logs" / "bag")
    from rosbags.rosbag2 import Writer

    with Writer(tmp_path / "logs" / "bag", version=9) as writer:
        for name, msgtype in (("robot", JOINT_STATE), ("environment", JOINT_STATE),
                              ("load_cell", WRENCH_STAMPED)):
            writer.add_connection(DEFAULT_TOPICS[name], msgtype, typestore=TS)
    result = _ingest(tmp_path, campaign, "logs/bag")
    assert result.status == "refused"
    assert any("'/load_cell/wrench' (load_cell) has no messages; re-record" in p
               for p in result.problems)


# ------------------------------------------------------------- implausible conversions

@pytest.mark.parametrize("unit", ["qc", "deg"])
def test_radians_read_in_another_unit_are_refused_naming_the_key(
        unit: str, tmp_path: Path, campaign: Callable[..., Path], recording: Recording) -> None:
    """Radians read as counts (a span far too small) or as degrees (too large for qc, too
    small for deg: the plate's span is checked both ways)."""
    write_rosbag2(tmp_path / "logs" / "bag", recording)
    extra = "".join(f'[channels.{s}]\nposition_unit = "{unit}"\n\n'
                    for s in ("robot", "environment"))
    (result,) = ingest(load_manifest(campaign(["logs/bag"], extra=extra)), tmp_path / "ds",
                       progress=False)
    assert result.status == "refused"
    text = " ".join(result.problems)
    assert "(environment): the joint's angle spans" in text
    assert "far less than the manifest's trajectory allows" in text
    assert f"the position is read in {unit!r}" in text
    assert "check [channels.environment] position_unit" in text


def test_a_current_without_effort_unit_is_refused(tmp_path: Path,
                                                  campaign: Callable[..., Path]) -> None:
    """An EPOS CSV's ``Current [mA]`` given as the effort with no effort_unit."""
    src = DATA_CAMPAIGN / "logs" / "cp_eta1"
    shutil.copytree(src, tmp_path / "logs" / "cp")
    text = (DATA_CAMPAIGN / "campaign.toml").read_text()
    block = text[text.index("[log.channels.robot]"):text.index("[log.channels.load_cell]")]
    block += text[text.index("[log.channels.load_cell]"):].split("\n\n")[0] + "\n"
    extra = block.replace("[log.channels.", "[channels.").replace('effort_unit = "mA"\n', "")
    manifest = load_manifest(campaign(["logs/cp"], extra=extra))
    (result,) = ingest(manifest, tmp_path / "ds", progress=False)
    assert result.status == "refused"
    assert any("Current [mA]: its name says it is a current (mA), but effort_unit is not "
               "given" in p and 'set effort_unit = "mA"' in p for p in result.problems)


def _shipped_daq_manifest(tmp_path: Path, log: str, *, load_cell: str | None = None,
                          drop: str = "") -> Path:
    """The shipped EPOS CSV + TDMS log's channel tables, as a manifest for ``log``."""
    text = (DATA_CAMPAIGN / "campaign.toml").read_text()
    start = text.index("[log.channels.robot]")
    block = text[start:].split("\n\n[[log]]")[0].split("\n[[log]]")[0]
    block = block.replace("[log.channels.", "[channels.")
    if load_cell is not None:
        block = block[:block.index("[channels.load_cell]")] + load_cell
    if drop:
        block = block.replace(drop, "")
    path = tmp_path / f"{log.replace('/', '_')}.toml"
    rig = text[text.index("[rig.environment_motor]"):].split("\n\n")[0]
    path.write_text(f'[campaign]\nname = "daq"\n\n{rig}\n\n{block}\n\n[[log]]\npath = "{log}"\n'
                    'profile = "peak_constant"\neta = 1.0\ndamping_nms_per_rad = 0.5\n')
    return path


def test_tdms_time_channel_of_time_stamps(tmp_path: Path) -> None:
    """A DAQ that writes its sample times as TDMS time stamps (absolute), not seconds."""
    import warnings

    from nptdms import ChannelObject, GroupObject, TdmsFile, TdmsWriter

    src = DATA_CAMPAIGN / "logs" / "cp_eta1"
    shutil.copytree(src, tmp_path / "logs" / "ref")
    shutil.copytree(src, tmp_path / "logs" / "stamped")
    with TdmsFile.open(src / "daq.tdms") as tdms:
        force = tdms["Load cell"]["Force"]
        volts = np.asarray(force[:], dtype=np.float64)
        step_us = round(float(force.properties["wf_increment"]) * 1e6)
    stamps = np.datetime64("2026-03-01T09:00:00", "us") + (
        np.arange(len(volts)) * step_us).astype("timedelta64[us]")
    with TdmsWriter(tmp_path / "logs" / "stamped" / "daq.tdms") as writer:
        writer.write_segment([GroupObject("Load cell"),
                              ChannelObject("Load cell", "Time", stamps),
                              ChannelObject("Load cell", "Force", volts,
                                            properties={"unit_string": "V"})])
    ref = _shipped_daq_manifest(tmp_path, "logs/ref")
    scale = re.search(r"scale = ([0-9.]+)", ref.read_text().split("[channels.load_cell]")[1])
    assert scale is not None
    stamped = _shipped_daq_manifest(
        tmp_path, "logs/stamped", load_cell='[channels.load_cell]\nfile = "daq.tdms"\n'
        f'group = "Load cell"\nchannel = "Force"\ntime_column = "Time"\nunit = "V"\n'
        f"scale = {scale.group(1)}\n")
    (a,) = ingest(load_manifest(ref), tmp_path / "ds_ref", progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        (b,) = ingest(load_manifest(stamped), tmp_path / "ds", progress=False)
    assert a.status == b.status == "written", (a.problems, b.problems)
    ours, theirs = _metrics(tmp_path / "ds"), _metrics(tmp_path / "ds_ref")
    assert len(ours) == len(theirs) == 4
    for column in METRICS:
        scale_m = float(np.abs(theirs[column]).max())
        np.testing.assert_allclose(ours[column], theirs[column], rtol=0, atol=1e-6 * scale_m)


def test_missing_contact_count_is_named_not_blamed_on_the_daq_clock(
        tmp_path: Path, campaign: Callable[..., Path], recording: Recording) -> None:
    from dataclasses import replace as dc_replace

    from rigtwin.pipeline.emulation.logwriters import write_csv_trio
    from rigtwin.twin.params import RigParams

    rig = RigParams()
    shifted = dc_replace(rig, environment_motor=dc_replace(rig.environment_motor,
                                                           environment_contact_qc=-250_000))
    write_csv_trio(tmp_path / "logs" / "trio", recording, shifted, daq_offset_s=990.0)
    (result,) = ingest(load_manifest(campaign(["logs/trio"])), tmp_path / "ds", progress=False)
    assert result.status == "refused"
    text = " ".join(result.problems)
    assert "the encoders never meet" in text
    assert "[rig.environment_motor] environment_contact_qc" in text
    assert "DAQ clock" not in text


# --------------------------------------------------------------- CSV trio by pandas

@pytest.mark.parametrize("style", ["quote_all", "r_write_csv", "semicolon"])
def test_csv_trio_rewritten_by_pandas(style: str, tmp_path: Path,
                                      campaign: Callable[..., Path],
                                      recording: Recording) -> None:
    """The same trio re-saved by pandas: every field quoted (QUOTE_ALL; R's write.csv quotes
    the names), or ';'-separated: read to the same metrics."""
    import csv

    from rigtwin.pipeline.emulation.logwriters import write_csv_trio
    from rigtwin.twin.params import RigParams

    write_csv_trio(tmp_path / "logs" / "ref", recording, RigParams(), daq_offset_s=990.0)
    (tmp_path / "logs" / "trio").mkdir()
    for name in ("robot.csv", "environment.csv", "load_cell.csv"):
        frame = pd.read_csv(tmp_path / "logs" / "ref" / name, dtype=str, keep_default_na=False)
        out = tmp_path / "logs" / "trio" / name
        if style == "quote_all":
            frame.to_csv(out, index=False, quoting=csv.QUOTE_ALL)
        elif style == "r_write_csv":
            frame.to_csv(out, index=False, quoting=csv.QUOTE_NONNUMERIC)
        else:
            frame.to_csv(out, index=False, sep=";")
    (ref,) = ingest(load_manifest(campaign(["logs/ref"])), tmp_path / "ds_ref", progress=False)
    (got,) = ingest(load_manifest(campaign(["logs/trio"])), tmp_path / "ds", progress=False)
    assert ref.status == got.status == "written", (ref.problems, got.problems)
    _same_metrics(tmp_path / "ds", tmp_path / "ds_ref")


def test_another_serialization_format_is_named(tmp_path: Path, campaign: Callable[..., Path],
                                               recording: Recording, reference: Path) -> None:
    """A topic recorded in another serialization (e.g. a JSON bridge): skipped and named where
    the rig's topics are CDR; refused naming the format where it is a rig topic."""
    import sqlite3

    bag = write_rosbag2(tmp_path / "logs" / "bag", recording)
    db = next(bag.glob("*.db3"))
    conn = sqlite3.connect(db)
    conn.execute("INSERT INTO topics (id, name, type, serialization_format, "
                 "offered_qos_profiles, type_description_hash) VALUES (99, '/bridge', "
                 "'std_msgs/msg/String', 'json', '', '')")
    conn.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (99, 1, '{}')")
    conn.commit()
    conn.close()
    result = _ingest(tmp_path, campaign, "logs/bag")
    assert result.status == "written", result.problems
    _same_metrics(tmp_path / "ds", reference)
    assert "serialization format is 'json'" in _notes(tmp_path / "ds")["unreadable_topics"][
        "/bridge"]
    conn = sqlite3.connect(db)
    conn.execute("UPDATE topics SET serialization_format = 'json' WHERE name = "
                 "'/load_cell/wrench'")
    conn.commit()
    conn.close()
    result = _ingest(tmp_path, campaign, "logs/bag", "ds2")
    assert result.status == "refused"
    assert any("'/load_cell/wrench' (load_cell) cannot be read: its serialization format is "
               "'json'" in p for p in result.problems)


# ------------------------------------------------------------------- inspect on each

def _wal_bag(tmp_path: Path, recording: Recording) -> Path:
    """A sqlite3 bag whose last messages are still in its ``-wal`` (a recorder killed)."""
    import sqlite3

    src = write_rosbag2(tmp_path / "src", recording)
    bag = tmp_path / "logs" / "wal"
    bag.mkdir(parents=True)
    shutil.copy(src / "metadata.yaml", bag / "metadata.yaml")
    db = next(src.glob("*.db3"))
    conn = sqlite3.connect(db)
    conn.execute("PRAGMA journal_mode=WAL")
    rows = conn.execute("SELECT id, topic_id, timestamp, data FROM messages WHERE id > 6000"
                        ).fetchall()
    conn.execute("DELETE FROM messages WHERE id > 6000")
    conn.commit()
    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    conn.execute("PRAGMA wal_autocheckpoint=0")
    conn.executemany("INSERT INTO messages VALUES (?, ?, ?, ?)", rows)
    conn.commit()
    for item in src.iterdir():  # copied while the recorder still holds the database open
        if item.name != "metadata.yaml":
            shutil.copy(item, bag / item.name)
    conn.close()
    assert Path(f"{bag / db.name}-wal").stat().st_size > 0
    return bag


INSPECTED: dict[str, Callable[[Path, Recording], Path]] = {
    "mcap_no_index": lambda t, r: write_with_mcap(t / "logs" / "x.mcap", r,
                                                  **LAYOUTS["no_summary_records"]),
    "mcap_crash_left": lambda t, r: (lambda p: (_cut_before_footer(p), p)[1])(
        write_with_mcap(t / "logs" / "x.mcap", r, chunk_size=65536)),
    "mcap_service_event": lambda t, r: write_with_mcap(
        t / "logs" / "x.mcap", r, extra=(("/srv/_service_event", *SERVICE_EVENT,
                                          b"\x00\x01\x00\x00" + b"\x00" * 8),)),
    "sqlite_wal": _wal_bag,
}


@pytest.mark.parametrize("case", sorted(INSPECTED))
def test_inspect_reads_what_ingest_reads(case: str, tmp_path: Path, recording: Recording,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    import tomllib

    (tmp_path / "logs").mkdir(exist_ok=True)
    path = INSPECTED[case](tmp_path, recording)
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "topic /robot/joint_states  [sensor_msgs/msg/JointState]  3301 messages" in out
    assert "checked: the proposal ingests this log: 3 collisions" in out
    assert "WARNING" not in out
    tables = tomllib.loads(out[out.index("# rigtwin inspect"):])["channels"]
    assert tables["load_cell"]["field"] == "wrench.force.x"
    if case == "sqlite_wal":
        assert "sqlite journal replayed (as ingest does)" in out
    if case == "mcap_crash_left":
        assert "the file ends before its footer" in out
    if case == "mcap_service_event":
        assert "topic /srv/_service_event  cannot be read: its definition" in out


def test_sqlite_compressed_per_message(tmp_path: Path, campaign: Callable[..., Path],
                                       recording: Recording, reference: Path) -> None:
    """``compression_mode: message`` (each message zstd-compressed in the storage)."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, Writer

    rows = _rows(recording)
    writer = Writer(tmp_path / "logs" / "bag", version=9)
    writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with writer:
        conns = {}
        for name, msgtype in (("robot", JOINT_STATE), ("environment", JOINT_STATE),
                              ("load_cell", WRENCH_STAMPED)):
            conns[DEFAULT_TOPICS[name]] = writer.add_connection(DEFAULT_TOPICS[name], msgtype,
                                                                typestore=TS)
        for t, topic, _msgtype, raw in rows:
            writer.write(conns[topic], t, raw)
    result = _ingest(tmp_path, campaign, "logs/bag")
    assert result.status == "written", result.problems
    _same_metrics(tmp_path / "ds", reference)


def test_a_split_recording_copied_in_part_is_named(
        tmp_path: Path, campaign: Callable[..., Path], recording: Recording) -> None:
    from rigtwin.pipeline.emulation.logwriters import driver_typestore, ros2_control_topics
    from rigtwin.pipeline.emulation.logwriters import write_bag as write_any_bag

    ts = driver_typestore(False)
    bag = write_any_bag(tmp_path / "logs" / "split", ros2_control_topics(ts, recording),
                        form="rosbag2-sqlite3", ts=ts, parts=3)
    sorted(bag.glob("*.db3"))[1].unlink()
    result = _ingest(tmp_path, campaign, "logs/split")
    assert result.status == "refused"
    assert any("metadata.yaml lists storage files the folder does not hold: split_1.db3" in p
               for p in result.problems)


def test_mcap_in_the_ros1_profile(tmp_path: Path, campaign: Callable[..., Path],
                                  recording: Recording, reference: Path) -> None:
    """An MCAP of ROS 1 messages (``ros1`` profile, ``ros1msg`` schemas named ``pkg/Name``),
    as a ROS 1 recorder writing MCAP leaves it."""
    ts1 = get_typestore(Stores.ROS1_NOETIC)
    header, stamp = ts1.types["std_msgs/msg/Header"], ts1.types["builtin_interfaces/msg/Time"]
    vec, wrench = ts1.types["geometry_msgs/msg/Vector3"], ts1.types["geometry_msgs/msg/Wrench"]

    def hdr(t: float, i: int) -> Any:
        ns = round(t * 1e9)
        return header(seq=i, stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="")

    rows = []
    for name, joint in (("robot", "robot_joint"), ("environment", "environment_joint")):
        s = getattr(recording, name)
        for i in range(len(s.t_s)):
            effort = np.zeros(0) if s.effort_nm is None else np.array([s.effort_nm[i]])
            msg = ts1.types[JOINT_STATE](header=hdr(float(s.t_s[i]), i), name=[joint],
                                         position=np.array([s.theta_rad[i]]),
                                         velocity=np.array([s.omega_rad_s[i]]), effort=effort)
            rows.append((round(float(s.t_s[i]) * 1e9), name,
                         bytes(ts1.serialize_ros1(msg, JOINT_STATE))))
    lc = recording.load_cell
    assert lc is not None
    zero = vec(x=0.0, y=0.0, z=0.0)
    for i in range(len(lc.t_s)):
        msg = ts1.types[WRENCH_STAMPED](header=hdr(float(lc.t_s[i]), i), wrench=wrench(
            force=vec(x=float(lc.force_n[i]), y=0.0, z=0.0), torque=zero))
        rows.append((round(float(lc.t_s[i]) * 1e9), "load_cell",
                     bytes(ts1.serialize_ros1(msg, WRENCH_STAMPED))))
    rows.sort(key=lambda r: r[0])
    with (tmp_path / "logs" / "x.mcap").open("wb") as handle:
        writer = McapWriter(handle)
        writer.start(profile="ros1", library="test")
        channels = {}
        for name, msgtype in (("robot", JOINT_STATE), ("environment", JOINT_STATE),
                              ("load_cell", WRENCH_STAMPED)):
            text = ts1.generate_msgdef(msgtype, ros_version=1)[0].encode()
            sid = writer.register_schema(msgtype.replace("/msg/", "/"), "ros1msg", text)
            channels[name] = writer.register_channel(DEFAULT_TOPICS[name], "ros1", sid)
        for t, name, raw in rows:
            writer.add_message(channels[name], log_time=t, data=raw, publish_time=t)
        writer.finish()
    result = _ingest(tmp_path, campaign, "logs/x.mcap")
    assert result.status == "written", result.problems
    _same_metrics(tmp_path / "ds", reference)
