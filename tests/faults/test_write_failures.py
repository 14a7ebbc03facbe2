"""Every write the system refuses — a full disk, a file-size limit, a read-only file system,
permission denied, a dataset or output path under a file — is ``rigtwin: error: …`` naming the
path and the remedy, exit 2, never a traceback; ingest stops its batch there, keeps what landed
and leaves no partial file, and a re-run once the remedy is applied lands the rest."""

from __future__ import annotations

import os
import resource
import shutil
import stat
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from rigtwin.pipeline.emulation.logwriters import recording_from_signals, write_rosbag2
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical
from rigtwin.twin.variation import StrikeVariation
from tests.faults.conftest import REPOSITORY, child_env, rigtwin_cmd
from tests.pipeline.report.report_data import write_dataset

STRIKES = (2, 8, 2)
"""Strikes of the campaign's three logs: the second is the large one."""

ROOT_TOOLS = os.geteuid() == 0 and shutil.which("unshare") is not None


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three rosbag2 logs, the middle one four times longer, and their manifest."""
    root = tmp_path_factory.mktemp("campaign")
    rig = RigParams()
    entries = []
    for i, strikes in enumerate(STRIKES):
        signals = simulate_physical(rig, Hyperbolic(eta=1.0),
                                    duration_s=rig.trajectory.duration_for(strikes),
                                    variation=StrikeVariation(seed=40 + i))
        write_rosbag2(root / "logs" / f"b{i}", recording_from_signals(signals, t0_s=1000.0))
        entries.append(f'[[log]]\npath = "logs/b{i}"\nprofile = "hyperbolic"\neta = 1.0\n')
    manifest = root / "campaign.toml"
    manifest.write_text('[campaign]\nname = "full"\n\n' + "\n".join(entries))
    return manifest


@pytest.fixture(scope="module")
def sizes(campaign: Path, tmp_path_factory: pytest.TempPathFactory) -> list[int]:
    """The size of each log's dataset file, measured by an ingest with room enough."""
    dataset = tmp_path_factory.mktemp("measure") / "ds"
    done = subprocess.run(rigtwin_cmd("ingest", str(campaign), "--dataset", str(dataset),
                                      "--quiet"), cwd=REPOSITORY, env=child_env(),
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    by_log = {r.meta.log: r.path.stat().st_size for r in read_logs(dataset)}
    return [by_log[f"logs/b{i}"] for i in range(len(STRIKES))]


def _no_traceback(stderr: str) -> None:
    assert "Traceback" not in stderr, stderr
    assert stderr.count("rigtwin: error: ") == 1, stderr


def _partials(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(".partial")]


def _check_stopped(stderr: str, dataset: Path, reason: str) -> None:
    _no_traceback(stderr)
    assert reason in stderr
    assert "ingest stopped at log 'logs/b1' (2 of 3): nothing of it was written; 1 log(s) " \
           f"before it are in {dataset} and stay, 1 log(s) after it were not read" in stderr
    assert [r.meta.log for r in read_logs(dataset)] == ["logs/b0"]
    assert not _partials(dataset)


def test_ingest_over_the_file_size_limit_stops_and_keeps_what_landed(
        campaign: Path, sizes: list[int], tmp_path: Path) -> None:
    limit = (sizes[0] + sizes[1]) // 2
    assert sizes[0] < limit < sizes[1]
    dataset = tmp_path / "ds"

    def small_files() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    cmd = rigtwin_cmd("ingest", str(campaign), "--dataset", str(dataset), "--quiet")
    done = subprocess.run(cmd, cwd=REPOSITORY, env=child_env(), capture_output=True, text=True,
                          check=False, preexec_fn=small_files)
    assert done.returncode == 2, done.stderr
    _check_stopped(done.stderr, dataset, "File too large")
    assert "ulimit -f" in done.stderr

    again = subprocess.run(cmd, cwd=REPOSITORY, env=child_env(), capture_output=True, text=True,
                           check=False)
    assert again.returncode == 0, again.stderr
    assert sorted(r.meta.log for r in read_logs(dataset)) == ["logs/b0", "logs/b1", "logs/b2"]


@pytest.mark.skipif(not ROOT_TOOLS, reason="needs root and unshare(1) to mount a small tmpfs")
def test_ingest_on_a_full_disk_stops_and_lands_the_rest_once_there_is_room(
        campaign: Path, sizes: list[int], tmp_path: Path) -> None:
    mount = tmp_path / "disk"
    mount.mkdir()
    dataset = mount / "ds"
    ingest = " ".join(rigtwin_cmd("ingest", str(campaign), "--dataset", str(dataset),
                                  "--quiet"))
    room_kb = (sizes[0] + sizes[1] // 2) // 1024 + 64  # the first log fits, the second not
    script = (f"mount -t tmpfs -o size={room_kb}k tmpfs {mount} || exit 99\n"
              f"{ingest}; echo \"status $?\" >&2; echo ===== >&2\n"
              f"mount -o remount,size={10 * sum(sizes) // 1024 + 1024}k {mount}\n"
              f"{ingest}; echo \"status $?\" >&2\n"
              f"cp -r {dataset} {tmp_path / 'copy'}\n")
    done = subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c",
                           script], cwd=REPOSITORY, env=child_env(), capture_output=True,
                          text=True, check=False)
    if done.returncode == 99:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr}")
    first, second = done.stderr.split("=====")
    assert "status 2" in first, first
    assert "No space left on device" in first
    assert "free space on it" in first
    assert "ingest stopped at log 'logs/b1' (2 of 3)" in first
    _no_traceback(first.replace("status 2", ""))
    assert "status 0" in second, second
    copy = tmp_path / "copy"
    assert sorted(r.meta.log for r in read_logs(copy)) == ["logs/b0", "logs/b1", "logs/b2"]
    assert not _partials(copy)


@pytest.mark.skipif(not ROOT_TOOLS, reason="needs root and unshare(1) for a read-only mount")
def test_a_read_only_file_system_is_an_error_naming_the_folder(tmp_path: Path) -> None:
    dataset = write_dataset(tmp_path / "data" / "dataset")
    out = tmp_path / "data" / "report"
    report = " ".join(rigtwin_cmd("report", str(dataset), "--out", str(out), "--bootstrap",
                                  "10", "--no-figures", "--quiet"))
    script = (f"mount --bind {tmp_path / 'data'} {tmp_path / 'data'} && "
              f"mount -o remount,bind,ro {tmp_path / 'data'} || exit 99\n{report}")
    done = subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c",
                           script], cwd=REPOSITORY, env=child_env(), capture_output=True,
                          text=True, check=False)
    if done.returncode == 99:
        pytest.skip(f"cannot mount read-only here: {done.stderr}")
    assert done.returncode == 2, done.stderr
    _no_traceback(done.stderr)
    assert "Read-only file system" in done.stderr
    assert str(tmp_path / "data") in done.stderr
    assert "mounted read-only: choose a folder on a writable one" in done.stderr
    assert not out.exists()


@pytest.fixture
def shared_tmp() -> Iterator[Path]:
    """A folder another user can reach (pytest's own are private to this user)."""
    folder = Path(tempfile.mkdtemp(prefix="rigtwin-write-test-"))
    folder.chmod(0o755)
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("setpriv") is None,
                    reason="needs root and setpriv(1) to run as another user")
def test_permission_denied_is_an_error_naming_the_folder(shared_tmp: Path) -> None:
    dataset = write_dataset(shared_tmp / "dataset")
    for path in [shared_tmp, *shared_tmp.rglob("*")]:
        path.chmod(path.stat().st_mode | stat.S_IROTH | (stat.S_IXOTH if path.is_dir() else 0))
    (shared_tmp / "home").mkdir(mode=0o777)
    (shared_tmp / "home").chmod(0o777)  # the other user's home, for matplotlib's cache
    out = shared_tmp / "report"  # its parent is root's, 0755: nobody may not create it
    done = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups",
                           *rigtwin_cmd("report", str(dataset), "--out", str(out),
                                        "--bootstrap", "10", "--no-figures", "--quiet")],
                          cwd=REPOSITORY, env=child_env(HOME=str(shared_tmp / "home"),
                                                        MPLCONFIGDIR=str(shared_tmp / "home")),
                          capture_output=True, text=True, check=False)
    if "rigtwin: error:" not in done.stderr and done.returncode != 0 and (
            "Permission denied" in done.stderr and "Traceback" in done.stderr
            and "rigtwin" not in done.stderr.split("Traceback")[-1]):
        pytest.skip(f"the other user cannot run this checkout: {done.stderr[-400:]}")
    assert done.returncode == 2, done.stderr
    _no_traceback(done.stderr)
    assert "Permission denied" in done.stderr
    assert str(shared_tmp) in done.stderr
    assert "make it writable by this user" in done.stderr


def test_a_dataset_under_a_file_is_an_error(campaign: Path, tmp_path: Path) -> None:
    blocker = tmp_path / "results.txt"
    blocker.write_text("a file, not a folder")
    done = subprocess.run(rigtwin_cmd("ingest", str(campaign), "--dataset",
                                      str(blocker / "ds"), "--quiet"),
                          cwd=REPOSITORY, env=child_env(), capture_output=True, text=True,
                          check=False)
    assert done.returncode == 2, done.stderr
    _no_traceback(done.stderr)
    assert str(blocker) in done.stderr
    assert "a part of that path is a file" in done.stderr
    assert blocker.read_text() == "a file, not a folder"


def test_an_output_under_a_file_is_an_error(tmp_path: Path) -> None:
    dataset = write_dataset(tmp_path / "dataset")
    blocker = tmp_path / "results.txt"
    blocker.write_text("x")
    done = subprocess.run(rigtwin_cmd("report", str(dataset), "--out", str(blocker / "report"),
                                      "--bootstrap", "10", "--no-figures", "--quiet"),
                          cwd=REPOSITORY, env=child_env(), capture_output=True, text=True,
                          check=False)
    assert done.returncode == 2, done.stderr
    _no_traceback(done.stderr)
    assert str(blocker) in done.stderr
