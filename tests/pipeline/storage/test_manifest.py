"""The campaign manifest is read strictly: every problem named with its key, line and remedy."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from rigtwin.pipeline.analysis.segment import SegmentThresholds
from rigtwin.pipeline.errors import ManifestError
from rigtwin.pipeline.storage.manifest import LogEntry, Topics, load_manifest

GOOD = """\
[campaign]
name = "damping-test"   # required
description = "free text"

[rig]
pinion_radius_m = 0.04
kr_nm_per_rad = 8.0
load_cell_range_n = 50.0

[rig.trajectory]
l0_rad = 4.7
frequency_hz = 1.0

[rig.robot_motor]
counts_per_turn = 500
gear_ratio = 81
torque_constant_nm_per_a = 0.0302

[rig.environment_motor]
counts_per_turn = 500
gear_ratio = 1
environment_contact_qc = -12

[topics]
robot = "/rig/robot"

[segmentation]
onset_force_n = 1.5

[[log]]
path = "logs/h_eta0.5"
profile = "hyperbolic"
eta = 0.5

[[log]]
path = "logs/cp_eta0.5.bag"
profile = "peak_constant"
eta = 0.5
damping_nms_per_rad = 1.0
"""


def _write(tmp_path: Path, text: str, *, make_logs: bool = True) -> Path:
    path = tmp_path / "campaign.toml"
    path.write_text(text)
    if make_logs:
        (tmp_path / "logs" / "h_eta0.5").mkdir(parents=True, exist_ok=True)
        (tmp_path / "logs" / "cp_eta0.5.bag").write_bytes(b"")
    return path


def test_good_manifest(tmp_path: Path) -> None:
    m = load_manifest(_write(tmp_path, GOOD))
    assert m.name == "damping-test"
    assert m.description == "free text"
    assert m.root == tmp_path.resolve()
    assert m.rig.robot_motor.gear_ratio == 81
    assert m.rig.environment_motor.environment_contact_qc == -12
    assert m.rig.trajectory.amplitude_rad == 4.97  # default kept
    assert m.topics == Topics(robot="/rig/robot")
    assert m.thresholds == SegmentThresholds(onset_force_n=1.5)
    assert m.logs[0] == LogEntry(path="logs/h_eta0.5", profile="hyperbolic", eta=0.5,
                                 damping_nms_per_rad=None, line=30)
    assert m.logs[1].damping_nms_per_rad == 1.0
    assert m.logs[1].line == 35
    assert m.conditions() == [("hyperbolic", 0.5, None), ("peak_constant", 0.5, 1.0)]


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("kr_nm_per_rad = 8.0", "kr_nm_per_rad = 8.0\nkr = 3", r":8: \[rig\] key 'kr' is unknown"),
        ("kr_nm_per_rad = 8.0", 'kr_nm_per_rad = "8"', r":7: \[rig\] key 'kr_nm_per_rad' must "
         "be a number"),
        ("gear_ratio = 81", "gear_ratio = 81\nratio = 2", r":17: \[rig.robot_motor\] key "
         "'ratio' is unknown"),
        ("environment_contact_qc = -12", "environment_contact_qc = -12.5", r":22: \[rig."
         r"environment_motor\] key 'environment_contact_qc' must be an integer"),
        ('name = "damping-test"   # required', "", r":1: \[campaign\] key 'name' is required"),
        ('robot = "/rig/robot"', "robot = 3", r":25: \[topics\] key 'robot' must be a topic"),
        ("onset_force_n = 1.5", "onset_force_n = 1.5\nwindow = 2",
         r":29: \[segmentation\] key 'window' is unknown"),
        ("eta = 0.5\n\n[[log]]", "eta = -0.5\n\n[[log]]", r":33: \[\[log\]\] #1 key 'eta' = "
         r"-0.5 must be finite and >= 0"),
        ('profile = "hyperbolic"', 'profile = "hyperbolc"', r":32: \[\[log\]\] #1 key "
         "'profile' = 'hyperbolc' is not one of"),
        ("damping_nms_per_rad = 1.0\n", "", r":35: \[\[log\]\] #2 key 'damping_nms_per_rad' "
         "is required for profile 'peak_constant'"),
        ('eta = 0.5\n\n[[log]]', 'eta = 0.5\ndamping_nms_per_rad = 1.0\n\n[[log]]',
         r":34: \[\[log\]\] #1 key 'damping_nms_per_rad' is not allowed for the hyperbolic"),
        ('path = "logs/cp_eta0.5.bag"', 'path = "logs/missing.bag"', r":36: \[\[log\]\] #2 "
         "key 'path': .*missing.bag does not exist"),
        ('path = "logs/cp_eta0.5.bag"', 'path = "logs/h_eta0.5"', r":36: .*repeats the log of "
         "line 30"),
        ("eta = 0.5\ndamping", 'eta = "0.5"\ndamping', r":38: \[\[log\]\] #2 key 'eta' must be "
         "a number, got string"),
        ("[topics]", "[topic]", r":24: top level key 'topic' is unknown"),
        ("frequency_hz = 1.0", "frequency_hz = 0.0", r":12: .*frequency_hz must be > 0"),
    ],
)
def test_bad_manifest_names_key_and_line(tmp_path: Path, old: str, new: str, match: str) -> None:
    assert old in GOOD
    with pytest.raises(ManifestError, match=match):
        load_manifest(_write(tmp_path, GOOD.replace(old, new, 1)))


def test_every_problem_reported_at_once(tmp_path: Path) -> None:
    text = GOOD.replace("kr_nm_per_rad = 8.0", "kr = 8.0").replace(
        'profile = "peak_constant"', 'profile = "peak"')
    with pytest.raises(ManifestError, match="2 problems") as info:
        load_manifest(_write(tmp_path, text))
    assert "'kr' is unknown" in str(info.value)
    assert "'peak' is not one of" in str(info.value)


def test_every_bad_rig_value_reported_at_once(tmp_path: Path) -> None:
    """RigParams stops at its first bad value; the manifest names each one with its line."""
    text = GOOD.replace("kr_nm_per_rad = 8.0", "kr_nm_per_rad = -8.0").replace(
        "frequency_hz = 1.0", "frequency_hz = 0.0")
    with pytest.raises(ManifestError, match="2 problems") as info:
        load_manifest(_write(tmp_path, text))
    assert "campaign.toml:7: [rig]: rig parameter kr_nm_per_rad = -8.0 must be >= 0" in str(
        info.value)
    assert "campaign.toml:12: [rig].trajectory.frequency_hz must be > 0" in str(info.value)
    # the rule across keys is checked on the values together, not on each alone
    good = GOOD.replace("kr_nm_per_rad = 8.0", "c0_nms_per_rad = 6.0\ncmax_nms_per_rad = 7.0")
    assert load_manifest(_write(tmp_path, good)).rig.c0_nms_per_rad == 6.0
    with pytest.raises(ManifestError, match=r"(?s)1 problem.*cmax_nms_per_rad = 4.0 is below"):
        load_manifest(_write(tmp_path, good.replace("cmax_nms_per_rad = 7.0",
                                                    "cmax_nms_per_rad = 4.0")))


def test_good_actuator_keys_beside_a_bad_value_are_not_reported(tmp_path: Path) -> None:
    """The actuator keys' rules across keys (docs/actuator.md) fire only on the table as a
    whole: beside a bad kr, a delay with its period and a Stribeck hump with its velocity pass."""
    actuator = ("kr_nm_per_rad = -8.0\ncontroller_period_s = 0.001\ncontroller_delay_periods = 2"
                "\nrobot_stribeck_nm = 0.5\nrobot_stribeck_velocity_rad_s = 0.1")
    with pytest.raises(ManifestError, match="1 problem") as info:
        load_manifest(_write(tmp_path, GOOD.replace("kr_nm_per_rad = 8.0", actuator)))
    assert "kr_nm_per_rad = -8.0 must be >= 0" in str(info.value)
    with pytest.raises(ManifestError, match=r"(?s)1 problem.*controller_delay_periods = 1\.5 is "
                                            r"not a whole number"):
        load_manifest(_write(tmp_path, GOOD.replace(
            "kr_nm_per_rad = 8.0", "controller_period_s = 0.001\ncontroller_delay_periods = 1.5")))


def test_missing_paths_may_be_left_to_ingest(tmp_path: Path) -> None:
    m = load_manifest(_write(tmp_path, GOOD, make_logs=False), require_paths=False)
    assert len(m.logs) == 2


def test_syntax_error_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ManifestError, match="not valid TOML"):
        load_manifest(_write(tmp_path, GOOD + "\n[[log]\n"))
    with pytest.raises(ManifestError, match="cannot read the manifest"):
        load_manifest(tmp_path / "nope.toml")
    with pytest.raises(ManifestError, match=r"no \[\[log\]\] entries"):
        load_manifest(_write(tmp_path, GOOD.split("[[log]]")[0]))


CHANNELS = """\
[campaign]
name = "channels"

[channels.robot]
topic = "/joint_states"
joint = "robot_pinion_joint"
position_unit = "qc"
position_scale = 1000.0

[channels.load_cell]
topic = "/ft/wrench"
field = "wrench.force.z"
scale = -1.0
tare = "auto"

[types]
definitions = ["msgs/maxon_epos_msgs/msg/MotorState.msg"]

[[log]]
path = "logs/a"
profile = "hyperbolic"
eta = 0.5

[[log]]
path = "logs/b"
profile = "hyperbolic"
eta = 1.0

[log.channels.load_cell]
file = "daq.tdms"
channel = "Force"
unit = "V"
scale = 20.0
"""


def _channels_manifest(tmp_path: Path, text: str = CHANNELS) -> Path:
    msg = tmp_path / "msgs" / "maxon_epos_msgs" / "msg" / "MotorState.msg"
    msg.parent.mkdir(parents=True, exist_ok=True)
    msg.write_text("int32 position\n")
    path = tmp_path / "campaign.toml"
    path.write_text(text)
    return path


def test_channels_types_and_per_log_tables(tmp_path: Path) -> None:
    m = load_manifest(_channels_manifest(tmp_path), require_paths=False)
    assert m.channels["robot"].settings == {"topic": "/joint_states",
                                            "joint": "robot_pinion_joint",
                                            "position_unit": "qc", "position_scale": 1000.0}
    assert m.types == (tmp_path / "msgs" / "maxon_epos_msgs" / "msg" / "MotorState.msg",)
    a, b = m.logs
    assert m.channels_for(a)["load_cell"].get("topic") == "/ft/wrench"
    own = m.channels_for(b)["load_cell"]
    assert own.is_file
    assert own.get("topic") is None  # replaced whole, not merged
    assert own.origin == "[[log]] #2 [log.channels.load_cell]"
    assert m.channels_for(b)["robot"] is m.channels["robot"]
    assert "channels" in b.as_dict()
    assert "channels" not in a.as_dict()


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ('joint = "robot_pinion_joint"', 'joint = "robot_pinion_joint"\nchanel = "x"',
         r":7: \[channels.robot\] key 'chanel' is unknown"),
        ('position_unit = "qc"', 'position_unit = "grad"', r":7: \[channels.robot\] key "
         "'position_unit' = 'grad' is not in the vocabulary of docs/logs.md: one of rad, deg"),
        ("position_scale = 1000.0", "position_scale = 0.0", r"'position_scale' = 0 would erase"),
        ('tare = "auto"', 'tare = "yes"', r":14: .*'tare' = 'yes' is not in the vocabulary"),
        ('tare = "auto"', 'tare = "auto"\ndelimiter = ";"', r":15: \[channels.load_cell\] key "
         "'delimiter' applies to a file channel only"),
        ("[channels.load_cell]", '[topics]\nload_cell = "/x"\n\n[channels.load_cell]',
         r"\[channels.load_cell\] and \[topics\] load_cell both name"),
        ('definitions = ["msgs/', 'definitions = ["nope/', r"\[types\] definitions: .* must be "
         "a .msg file inside a <package>/msg/ folder|does not exist"),
        ('scale = -1.0\n', 'scale = -1.0\nunit = "V"\noffset_n = "1"\n',
         r"'offset_n' must be a finite number"),
    ],
)
def test_bad_channel_tables_name_key_and_line(tmp_path: Path, old: str, new: str,
                                              match: str) -> None:
    assert old in CHANNELS
    with pytest.raises(ManifestError, match=match):
        load_manifest(_channels_manifest(tmp_path, CHANNELS.replace(old, new, 1)),
                      require_paths=False)


def test_bad_per_log_table_stays_with_its_log(tmp_path: Path) -> None:
    """A bad [log.channels.*] refuses that log at ingest, not the whole manifest."""
    text = CHANNELS.replace('unit = "V"\nscale = 20.0', 'unit = "V"\ngroup = 3\n')
    m = load_manifest(_channels_manifest(tmp_path, text), require_paths=False)
    a, b = m.logs
    assert a.problems == ()
    assert b.channels == {}
    assert any(re.search(r"campaign.toml:33: \[\[log\]\] #2 \[log.channels.load_cell\] key "
                         "'group' must be a non-empty string", p) for p in b.problems), b.problems
    text = CHANNELS.replace('scale = 20.0\n', "")
    (b,) = load_manifest(_channels_manifest(tmp_path, text), require_paths=False).logs[1:]
    assert any("'unit' = \"V\" needs scale" in p for p in b.problems), b.problems
