"""Hostile manifests: paths that reach outside the campaign folder, links to system files, deep
nesting, huge strings and long names. Each is an exit-2 error naming the file and the limit or
the remedy; none echoes the content of a file it was pointed at."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from rigtwin.pipeline import cli
from rigtwin.pipeline.emulation.logwriters import recording_from_signals, write_csv_trio
from rigtwin.pipeline.errors import ManifestError
from rigtwin.pipeline.storage.dataset import log_path
from rigtwin.pipeline.storage.manifest import (
    MAX_DEPTH,
    MAX_NAME_CHARS,
    MAX_STRING_CHARS,
    load_manifest,
)
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical
from tests.pipeline.storage.test_dataset import make_meta

SECRET = "root:x:0:0:root:/root:/bin/bash"  # the first line of a system file


def _manifest(folder: Path, path: str, *, extra: str = "", name: str = "hostile") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    manifest = folder / "campaign.toml"
    manifest.write_text(f'[campaign]\nname = "{name}"\n{extra}\n[[log]]\npath = "{path}"\n'
                        'profile = "hyperbolic"\neta = 1.0\n')
    return manifest


def _refused(manifest: Path, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> str:
    """Run ``rigtwin ingest`` on ``manifest``; assert exit 2 and return what it said."""
    code = cli.main(["ingest", str(manifest), "--dataset", str(tmp_path / "ds"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "rigtwin: error:" in err or "refused" in err, err
    return err


@pytest.fixture
def outside(tmp_path: Path) -> Path:
    """A log folder outside the campaign folder ``tmp_path / "campaign"``."""
    target = tmp_path / "elsewhere" / "log"
    target.mkdir(parents=True)
    return target


@pytest.mark.parametrize("how", ["parent", "absolute", "symlink"])
def test_a_log_path_outside_the_campaign_is_refused(
    tmp_path: Path, outside: Path, how: str, capsys: pytest.CaptureFixture[str]
) -> None:
    campaign = tmp_path / "campaign"
    campaign.mkdir()
    path = {"parent": "../elsewhere/log", "absolute": str(outside), "symlink": "link"}[how]
    if how == "symlink":
        (campaign / "link").symlink_to(outside)
    manifest = _manifest(campaign, path)
    with pytest.raises(ManifestError, match="resolves outside the manifest's folder") as caught:
        load_manifest(manifest)
    assert str(manifest) in str(caught.value)
    assert "allow_outside = true" in str(caught.value)
    assert "resolves outside" in _refused(manifest, capsys, tmp_path)
    # the campaign may say it means it
    allowed = _manifest(campaign, path, extra="allow_outside = true")
    assert load_manifest(allowed).log_path(load_manifest(allowed).logs[0]).resolve() == outside


def test_allow_outside_must_be_a_boolean(tmp_path: Path) -> None:
    manifest = _manifest(tmp_path, "log", extra='allow_outside = "yes"')
    (tmp_path / "log").mkdir()
    with pytest.raises(ManifestError, match="'allow_outside' must be true or false"):
        load_manifest(manifest)


def test_a_csv_linked_to_a_system_file_is_not_echoed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rig = RigParams()
    signals = simulate_physical(rig, Hyperbolic(eta=1.0), duration_s=rig.trajectory.duration_for(1))
    campaign = tmp_path / "campaign"
    trio = campaign / "trio"
    write_csv_trio(trio, recording_from_signals(signals, t0_s=1000.0), rig)
    system_file = tmp_path / "passwd"
    system_file.write_text(f"{SECRET}\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n")
    robot = next(p for p in trio.iterdir() if p.name.startswith("robot"))
    robot.unlink()
    robot.symlink_to(system_file)
    manifest = _manifest(campaign, "trio")
    code = cli.main(["ingest", str(manifest), "--dataset", str(tmp_path / "ds"), "--quiet"])
    said = capsys.readouterr()
    assert code == 1, said.err  # the log is refused (a manifest's other logs would still land)
    assert str(robot) in said.err, "the refusal must name the file"
    for fragment in ("root:x", "/bin/bash", "daemon", "nologin"):
        assert fragment not in said.out + said.err, said.out + said.err


def test_nesting_100000_deep_is_an_error_naming_the_limit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    depth = 100_000
    manifest = tmp_path / "campaign.toml"
    manifest.write_text('[campaign]\nname = "deep"\n[rig]\nx = ' + "[" * depth + "]" * depth
                        + "\n")
    with pytest.raises(ManifestError, match=f"limit of {MAX_DEPTH} levels"):
        load_manifest(manifest)
    assert f"limit of {MAX_DEPTH} levels" in _refused(manifest, capsys, tmp_path)


def test_deep_tables_are_an_error_naming_the_limit(tmp_path: Path) -> None:
    manifest = tmp_path / "campaign.toml"
    manifest.write_text('[campaign]\nname = "deep"\n[' + ".".join(["t"] * 5000) + "]\nx = 1\n")
    with pytest.raises(ManifestError, match=f"limit of {MAX_DEPTH} levels"):
        load_manifest(manifest)


def test_huge_strings_and_keys_are_errors_naming_the_limit(tmp_path: Path) -> None:
    manifest = tmp_path / "campaign.toml"
    manifest.write_text(f'[campaign]\nname = "n"\ndescription = "{"x" * 50_000}"\n')
    with pytest.raises(ManifestError, match=f"limit of {MAX_STRING_CHARS}"):
        load_manifest(manifest)
    manifest.write_text(f'[campaign]\nname = "n"\n{"k" * 50_000} = 1\n')
    with pytest.raises(ManifestError, match=f"limit of {MAX_STRING_CHARS}"):
        load_manifest(manifest)


def test_a_300_character_campaign_name_is_an_error_naming_the_limit(tmp_path: Path) -> None:
    (tmp_path / "log").mkdir()
    manifest = _manifest(tmp_path, "log", name="c" * 300)
    with pytest.raises(ManifestError, match=f"300 characters, over the limit of {MAX_NAME_CHARS}"):
        load_manifest(manifest)
    assert load_manifest(_manifest(tmp_path, "log", name="c" * MAX_NAME_CHARS)).name


def test_long_names_make_safe_file_names(tmp_path: Path) -> None:
    names = ["é" * MAX_NAME_CHARS, "é" * (MAX_NAME_CHARS - 1) + "a"]
    paths = [log_path(tmp_path, make_meta(campaign=name)) for name in names]
    assert paths[0] != paths[1], "distinct names must stay distinct"
    for path in paths:
        for part in path.relative_to(tmp_path).parts:
            assert len(os.fsencode(part)) <= 255
        path.parent.mkdir(parents=True)  # no ENAMETOOLONG
