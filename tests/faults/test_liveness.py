"""Whether a writer is alive is told by the lock it holds on its temporary file, not by its pid:
a live writer whose pid means nothing here (another PID namespace: another container on the
same dataset volume; or a pid since reused) keeps its file, and the file goes once the writer
is gone. The folders of killed process pools (``pymp-*``) are removed by the next pool."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from rigtwin.pipeline.pool import remove_dead_pool_folders
from rigtwin.pipeline.storage.atomic import remove_stale_partials
from rigtwin.pipeline.storage.dataset import TEMP_DIR_NAME
from rigtwin.pipeline.storage.dataset import remove_stale_partials as remove_dataset_partials
from tests.faults.conftest import REPOSITORY, alive, child_env

HOLDER = """
import fcntl, os, sys
fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT, 0o644)
fcntl.flock(fd, fcntl.LOCK_EX)
print("holding", flush=True)
sys.stdin.read()
"""

WRITER = """
import sys
from pathlib import Path
from rigtwin.pipeline.storage.atomic import atomic_output
with atomic_output(Path(sys.argv[1])) as tmp:
    tmp.write_bytes(b"rows")
    print(tmp, flush=True)
    sys.stdin.read()
"""


def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid


def test_a_held_partial_with_a_dead_looking_pid_is_kept(tmp_path: Path) -> None:
    temp = tmp_path / TEMP_DIR_NAME
    temp.mkdir()
    live = temp / f".a.parquet.rigtwin-{_dead_pid()}-0123abcd.partial"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(live)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None
        assert holder.stdout.readline().strip() == "holding"
        assert remove_dataset_partials(tmp_path) == 0
        assert live.exists(), "a live writer's file was deleted because its pid looked dead"
    finally:
        holder.kill()
        holder.wait()
    assert remove_dataset_partials(tmp_path) == 1  # its writer gone, nobody holds it
    assert not live.exists()


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("unshare") is None,
                    reason="needs root and unshare(1) for a PID namespace")
def test_a_writer_in_another_pid_namespace_keeps_its_partial(tmp_path: Path) -> None:
    # processes first, so the writer's pid in its namespace is one not running here
    free = next(pid for pid in range(30, 30000)
                if not any(Path(f"/proc/{pid + k}").exists() for k in range(12)))
    script = (f'for i in $(seq {free}); do /bin/true; done; {sys.executable} -c "$0" "$1"')
    proc = subprocess.Popen(["unshare", "--pid", "--fork", "sh", "-c", script, WRITER,
                             str(tmp_path / "out.bin")], cwd=REPOSITORY, env=child_env(),
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline().strip()
        if not line:
            pytest.skip(f"no PID namespace here: {proc.communicate()[1]}")
        partial = Path(line)
        pid = int(partial.name.split(".rigtwin-")[1].split("-")[0])
        if alive(pid):
            pytest.skip(f"the writer's pid {pid} in its namespace runs here too")
        assert remove_stale_partials(tmp_path) == 0
        assert partial.exists(), "a live writer in another PID namespace lost its file"
        assert proc.stdin is not None
        proc.stdin.close()  # the writer finishes: its file is renamed into place
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert (tmp_path / "out.bin").read_bytes() == b"rows"
    assert not partial.exists()


def test_the_folders_of_killed_pools_are_removed(tmp_path: Path) -> None:
    dead = tmp_path / "pymp-dead0000"
    live = tmp_path / "pymp-live0000"
    other = tmp_path / "pymp-other000"
    for folder in (dead, live, other):
        folder.mkdir()
    gone = socket.socket(socket.AF_UNIX)
    gone.bind(str(dead / "listener-a"))
    gone.close()  # the file stays, no one has it bound: a killed forkserver's
    listening = socket.socket(socket.AF_UNIX)
    listening.bind(str(live / "listener-b"))
    listening.listen()
    (other / "notes.txt").write_text("not a pool's")
    try:
        assert remove_dead_pool_folders(tmp_path) == 1
        assert sorted(p.name for p in tmp_path.iterdir()) == [live.name, other.name]
    finally:
        listening.close()
