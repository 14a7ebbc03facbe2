"""Working copies of bags (a sqlite journal replayed on a copy) go to the dataset's temporary
folder under rigtwin's name and this process's pid, are removed after use, and what a killed
run left there is removed by the next, never a live run's or a foreign folder."""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
from pathlib import Path

from rigtwin.pipeline.ingest.bags import _replayed
from rigtwin.pipeline.storage.atomic import remove_stale_scratch, scratch_in
from rigtwin.pipeline.storage.dataset import dataset_temp_dir, remove_stale_partials


def _bag_with_wal(folder: Path) -> Path:
    """A rosbag2-like folder whose ``.db3`` has rows only in its ``-wal`` journal."""
    work = folder / "work"
    work.mkdir(parents=True)
    db = work / "bag_0.db3"
    conn = sqlite3.connect(db)
    conn.execute("PRAGMA journal_mode=WAL")
    conn.execute("CREATE TABLE t (x INTEGER)")
    conn.commit()
    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    conn.executemany("INSERT INTO t VALUES (?)", [(i,) for i in range(100)])
    conn.commit()  # in the journal only; copy before close (close would checkpoint)
    bag = folder / "bag"
    bag.mkdir()
    shutil.copy(db, bag / db.name)
    shutil.copy(f"{db}-wal", bag / f"{db.name}-wal")
    conn.close()
    return bag


def test_bag_copies_go_to_the_dataset_temp_folder_and_are_removed(tmp_path: Path) -> None:
    bag = _bag_with_wal(tmp_path)
    temp = dataset_temp_dir(tmp_path / "ds")
    with scratch_in(temp), _replayed(bag) as (copy, journals):
        assert journals == ["bag_0.db3-wal"]
        assert copy.parent.parent == temp
        assert copy.parent.name.startswith(f"rigtwin-{os.getpid()}-wal-")
        rows = sqlite3.connect(copy / "bag_0.db3").execute("SELECT COUNT(*) FROM t").fetchone()
        assert rows == (100,)
    assert list(temp.iterdir()) == []


def test_clean_up_removes_only_dead_runs_working_folders(tmp_path: Path) -> None:
    proc = subprocess.Popen(["true"])
    proc.wait()
    temp = dataset_temp_dir(tmp_path)
    dead = temp / f"rigtwin-{proc.pid}-wal-abc"
    live = temp / f"rigtwin-{os.getppid()}-wal-def"
    foreign = temp / "someone-elses"
    for folder in (dead, live, foreign):
        (folder / "bag").mkdir(parents=True)
    assert remove_stale_scratch(temp) == 1
    assert sorted(p.name for p in temp.iterdir()) == sorted([live.name, foreign.name])
    assert remove_stale_partials(tmp_path) == 0  # the dataset's clean-up spares them too
