"""Every file a log is read from stays inside the manifest's folder (symlinks followed) unless the
campaign sets ``[campaign] allow_outside = true``: a folder log's members, a rosbag2 folder's
storage files, ``[log.channels.*] file`` and ``[types] definitions``. No refusal echoes the
content of the file it was pointed at."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from rigtwin.pipeline.emulation.logwriters import Recording, write_csv_trio, write_rosbag2
from rigtwin.pipeline.errors import ManifestError
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest
from tests.faults.campaigns import RIG, two_strikes
from tests.faults.campaigns import ingest as _ingest
from tests.faults.campaigns import one_log_manifest as _manifest

SECRET = "root:x:0:0:root:/root:/bin/bash"  # the first line of a system file
FRAGMENTS = ("root:x", "/bin/bash", "daemon:x", "nologin")


@pytest.fixture(scope="module")
def recording() -> Recording:
    return two_strikes()


def _no_content(text: str) -> None:
    for fragment in FRAGMENTS:
        assert fragment not in text, text


def _secret_file(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "passwd"
    path.write_text(f"{SECRET}\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n")
    return path


def _moved_out(file: Path, outside: Path) -> Path:
    """Move ``file`` to the folder ``outside`` (made); its new path."""
    outside.mkdir(parents=True)
    return Path(shutil.move(file, outside / file.name))


def test_a_symlinked_csv_in_a_log_folder_is_refused(
    tmp_path: Path, recording: Recording, capsys: pytest.CaptureFixture[str]
) -> None:
    campaign = tmp_path / "campaign"
    trio = write_csv_trio(campaign / "trio", recording, RIG)
    # a good copy of the same file outside the campaign: only confinement can refuse it
    (trio / "robot.csv").symlink_to(_moved_out(trio / "robot.csv", tmp_path / "elsewhere"))
    manifest = _manifest(campaign, "trio")
    code, said = _ingest(manifest, tmp_path / "ds", capsys)
    assert code == 1, said
    assert f"{trio / 'robot.csv'}: a file of the log resolves outside the manifest's folder" \
        in said
    assert "allow_outside = true" in said
    assert not (tmp_path / "ds").exists() or not read_logs(tmp_path / "ds")
    allowed = _manifest(campaign, "trio", campaign_extra="allow_outside = true")
    code, said = _ingest(allowed, tmp_path / "ds", capsys)
    assert code == 0, said
    assert [r.meta.log for r in read_logs(tmp_path / "ds")] == ["trio"]


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_symlinked_bag_storage_file_is_refused(
    tmp_path: Path, recording: Recording, storage: str, capsys: pytest.CaptureFixture[str]
) -> None:
    campaign = tmp_path / "campaign"
    bag = write_rosbag2(campaign / "bag", recording, storage=storage)
    (stored,) = (p for p in bag.iterdir() if p.name != "metadata.yaml")
    stored.symlink_to(_moved_out(stored, tmp_path / "elsewhere"))
    code, said = _ingest(_manifest(campaign, "bag"), tmp_path / "ds", capsys)
    assert code == 1, said
    assert f"{stored}: a file of the log resolves outside the manifest's folder" in said


def test_a_storage_file_named_outside_by_metadata_yaml_is_refused(
    tmp_path: Path, recording: Recording, capsys: pytest.CaptureFixture[str]
) -> None:
    campaign = tmp_path / "campaign"
    bag = write_rosbag2(campaign / "bag", recording)
    (stored,) = bag.glob("*.db3")
    _moved_out(stored, tmp_path / "elsewhere")
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace(f"- {stored.name}",
                                             f"- ../../elsewhere/{stored.name}"))
    assert "../../elsewhere/" in meta.read_text()
    code, said = _ingest(_manifest(campaign, "bag"), tmp_path / "ds", capsys)
    assert code == 1, said
    assert "a storage file its metadata.yaml names resolves outside the manifest's folder" \
        in said


@pytest.mark.parametrize("how", ["parent", "absolute"])
def test_a_channel_file_outside_the_campaign_is_refused(
    tmp_path: Path, recording: Recording, how: str, capsys: pytest.CaptureFixture[str]
) -> None:
    campaign = tmp_path / "campaign"
    trio = write_csv_trio(campaign / "trio", recording, RIG)
    outside = _moved_out(trio / "load_cell.csv", tmp_path / "elsewhere")
    name = {"parent": "../../elsewhere/load_cell.csv", "absolute": str(outside)}[how]
    channel = (f'[log.channels.load_cell]\nfile = "{name}"\ntime_column = "time_s"\n'
               'column = "force_n"\n')
    code, said = _ingest(_manifest(campaign, "trio", log_extra=channel), tmp_path / "ds", capsys)
    assert code == 1, said
    assert f"[[log]] #1 [log.channels.load_cell] file = {name!r} resolves outside the " \
           "manifest's folder" in said
    allowed = _manifest(campaign, "trio", campaign_extra="allow_outside = true",
                        log_extra=channel)
    code, said = _ingest(allowed, tmp_path / "ds", capsys)
    assert code == 0, said


@pytest.mark.parametrize("how", ["parent", "absolute", "symlink"])
def test_types_definitions_outside_the_campaign_are_refused(tmp_path: Path, how: str) -> None:
    campaign = tmp_path / "campaign"
    campaign.mkdir()
    (campaign / "log").mkdir()
    definition = tmp_path / "elsewhere" / "pkg" / "msg" / "Force.msg"
    definition.parent.mkdir(parents=True)
    definition.write_text("float64 newtons\n")
    if how == "symlink":
        (campaign / "msgs").symlink_to(tmp_path / "elsewhere")
    value = {"parent": "../elsewhere/pkg/msg/Force.msg", "absolute": str(definition),
             "symlink": "msgs/pkg/msg/Force.msg"}[how]
    types = f'[types]\ndefinitions = ["{value}"]\n'
    with pytest.raises(ManifestError, match=r"\[types\] definitions: .* resolves outside the "
                                            r"manifest's folder") as caught:
        load_manifest(_manifest(campaign, "log", extra=types))
    assert "allow_outside = true" in str(caught.value)
    allowed = load_manifest(_manifest(campaign, "log", campaign_extra="allow_outside = true",
                                      extra=types))
    assert [p.resolve() for p in allowed.types] == [definition.resolve()]


def test_a_bad_message_definition_is_refused_without_its_content(
    tmp_path: Path, recording: Recording, capsys: pytest.CaptureFixture[str]
) -> None:
    campaign = tmp_path / "campaign"
    write_rosbag2(campaign / "bag", recording)
    definition = campaign / "msgs" / "pkg" / "msg" / "Odd.msg"
    definition.parent.mkdir(parents=True)
    definition.write_text(f"{SECRET}\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n")
    types = '[types]\ndefinitions = ["msgs/pkg/msg/Odd.msg"]\n'
    code, said = _ingest(_manifest(campaign, "bag", extra=types), tmp_path / "ds", capsys)
    assert code == 1, said
    assert f"[types] definitions: {definition}" in said
    _no_content(said)


def test_a_damaged_tdms_file_is_refused_without_its_content(
    tmp_path: Path, recording: Recording, capsys: pytest.CaptureFixture[str]
) -> None:
    campaign = tmp_path / "campaign"
    write_csv_trio(campaign / "trio", recording, RIG)
    (campaign / "trio" / "cell.tdms").write_text(f"hunter2:{SECRET}\n" * 4)
    channel = '[log.channels.load_cell]\nfile = "cell.tdms"\nchannel = "Force"\n'
    code, said = _ingest(_manifest(campaign, "trio", log_extra=channel), tmp_path / "ds", capsys)
    assert code == 1, said
    assert f"{campaign / 'trio' / 'cell.tdms'}: not a readable TDMS file" in said
    assert "hunt" not in said, said
    _no_content(said)


def test_a_bad_csv_field_is_not_echoed(
    tmp_path: Path, recording: Recording, capsys: pytest.CaptureFixture[str]
) -> None:
    campaign = tmp_path / "campaign"
    trio = write_csv_trio(campaign / "trio", recording, RIG)
    lines = (trio / "load_cell.csv").read_text().splitlines()
    header = next(k for k, line in enumerate(lines) if line.startswith("time_s"))
    lines[header + 5] = f"{lines[header + 5].split(',')[0]},{SECRET.replace(':', ';')}"
    (trio / "load_cell.csv").write_text("\n".join(lines) + "\n")
    code, said = _ingest(_manifest(campaign, "trio"), tmp_path / "ds", capsys)
    assert code == 1, said
    assert "column 'force_n': a field of" in said
    assert "root;x" not in said
    assert "/bin/bash" not in said


def test_a_damaged_metadata_yaml_is_never_echoed(
    tmp_path: Path, recording: Recording, capsys: pytest.CaptureFixture[str]
) -> None:
    """The bag is read from its storage file (its messages are intact), and nothing of the
    unreadable metadata.yaml appears in what ingest prints."""
    campaign = tmp_path / "campaign"
    bag = write_rosbag2(campaign / "bag", recording)
    (bag / "metadata.yaml").write_text(f"{SECRET}\n  daemon:x: [nologin\n")
    code, said = _ingest(_manifest(campaign, "bag"), tmp_path / "ds", capsys)
    assert code == 0, said
    assert "written" in said
    _no_content(said)
