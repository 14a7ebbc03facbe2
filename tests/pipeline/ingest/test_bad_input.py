"""Every bad input is refused by name (file + field/row/time + remedy) while good logs land."""

from __future__ import annotations

import re
import shutil
import sqlite3
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

import rigtwin.pipeline.ingest.batch as ingest_module
from rigtwin.pipeline.cli import main
from rigtwin.pipeline.emulation.logwriters import (
    Recording,
    WrenchStream,
    write_csv_trio,
    write_mcap,
    write_ros1,
    write_rosbag2,
)
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import Signals

RIG = RigParams()


def _ingest(tmp_path: Path, campaign: Callable[..., Path], bad: str,
            capsys: pytest.CaptureFixture[str], recording: Recording) -> tuple[int, str, str]:
    if not (tmp_path / "logs" / "good.bag").exists():
        write_ros1(tmp_path / "logs" / "good.bag", recording)
    manifest = campaign(["logs/good.bag", bad])
    code = main(["ingest", str(manifest), "--dataset", str(tmp_path / "ds"), "--no-progress"])
    out, err = capsys.readouterr()
    return code, out, err


def _only_good_landed(tmp_path: Path, *also: str) -> None:
    assert sorted(r.meta.log for r in read_logs(tmp_path / "ds")) == sorted(
        ["logs/good.bag", *also])
    assert not list((tmp_path / "ds").rglob("*.partial"))


def _truncate(path: Path, fraction: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])


def _scribble(path: Path) -> None:
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 4096] = b"\xa5" * 4096
    path.write_bytes(bytes(data))


def _sq(tmp: Path, rec: Recording) -> Path:
    bag = write_rosbag2(tmp / "logs" / "bad", rec)
    return next(bag.glob("*.db3"))


def _mc(tmp: Path, rec: Recording) -> Path:
    bag = write_rosbag2(tmp / "logs" / "bad", rec, storage="mcap")
    return next(bag.glob("*.mcap"))


CORRUPTIONS = {
    "sqlite3-truncated": ("bad", _sq, _truncate, r"logs/bad.*(cannot open the bag|reading "
                                                 r"messages failed|declares \d+ messages)"),
    "mcap-dir-truncated": ("bad", _mc, _truncate, r"logs/bad.*(cannot open the bag|reading "
                                                  "messages failed)"),
    "mcap-truncated": ("bad.mcap", lambda t, r: write_mcap(t / "logs" / "bad.mcap", r),
                       _truncate, r"logs/bad.mcap.*cannot open the bag.*ends before its footer.*"
                                 r"nothing to recover"),
    "mcap-scribbled": ("bad.mcap", lambda t, r: write_mcap(t / "logs" / "bad.mcap", r),
                       _scribble, r"logs/bad.mcap.*(is damaged.*corrupt.*mcap recover|cannot be "
                                 r"decoded)"),
    "ros1-truncated": ("bad.bag", lambda t, r: write_ros1(t / "logs" / "bad.bag", r),
                       _truncate, r"logs/bad.bag.*cannot open the bag.*rosbag reindex"),
    "ros1-scribbled": ("bad.bag", lambda t, r: write_ros1(t / "logs" / "bad.bag", r),
                       _scribble, r"logs/bad.bag.*(truncated or corrupt|cannot be decoded|"
                                  r"backwards|declares)"),
}


@pytest.mark.parametrize("case", sorted(CORRUPTIONS))
def test_corrupt_bags_refused(case: str, tmp_path: Path, campaign: Callable[..., Path],
                              capsys: pytest.CaptureFixture[str], recording: Recording) -> None:
    name, write, damage, match = CORRUPTIONS[case]
    damage(write(tmp_path, recording))
    code, _out, err = _ingest(tmp_path, campaign, f"logs/{name}", capsys, recording)
    assert code == 1
    assert "1 log refused" in err
    assert re.search(match, err, re.S), err
    _only_good_landed(tmp_path)


def test_damaged_csv_row_names_the_line(tmp_path: Path, campaign: Callable[..., Path],
                                        capsys: pytest.CaptureFixture[str], recording: Recording,
                                        signals: Signals) -> None:
    trio = write_csv_trio(tmp_path / "logs" / "trio", recording, RIG)
    lines = (trio / "robot.csv").read_text().splitlines(keepends=True)
    n_line = len(lines) // 2
    lines[n_line - 1] = lines[n_line - 1].rsplit(",", 1)[0] + "\n"  # a field lost mid-file
    (trio / "robot.csv").write_text("".join(lines))
    code, _, err = _ingest(tmp_path, campaign, "logs/trio", capsys, recording)
    assert code == 1
    assert f"robot.csv: line {n_line} has 3 fields, the header 4" in err
    _only_good_landed(tmp_path)


def test_missing_topic_and_missing_column(tmp_path: Path, campaign: Callable[..., Path],
                                          capsys: pytest.CaptureFixture[str],
                                          recording: Recording) -> None:
    write_rosbag2(tmp_path / "logs" / "bad", replace(recording, load_cell=None))
    code, _, err = _ingest(tmp_path, campaign, "logs/bad", capsys, recording)
    assert code == 1
    assert "topic '/load_cell/wrench' (load_cell) missing; the bag has: " \
           "/environment/joint_states (sensor_msgs/msg/JointState)" in err
    assert "[topics] load_cell" in err
    trio = write_csv_trio(tmp_path / "logs" / "trio", recording, RIG,
                          headers={"environment": "time_s,position_qc,velocity_rpm"})
    text = (trio / "environment.csv").read_text().splitlines()
    (trio / "environment.csv").write_text(
        "\n".join([text[0]] + [r.rsplit(",", 1)[0] for r in text[1:]]) + "\n")
    shutil.rmtree(tmp_path / "ds")
    code, _, err = _ingest(tmp_path, campaign, "logs/trio", capsys, recording)
    assert code == 1
    assert "environment.csv: column 'current_ma' missing" in err
    _only_good_landed(tmp_path)


def test_csv_header_units_and_all_problems_at_once(tmp_path: Path,
                                                   campaign: Callable[..., Path],
                                                   capsys: pytest.CaptureFixture[str],
                                                   recording: Recording) -> None:
    write_csv_trio(tmp_path / "logs" / "trio", recording, RIG,
                   headers={"robot": "time_s,position_qc,velocity_rad_s,current_ma",
                            "load_cell": "time_ms,force_n"})
    code, _, err = _ingest(tmp_path, campaign, "logs/trio", capsys, recording)
    assert code == 1
    assert "robot.csv: column 'velocity_rad_s' does not have the units of docs/logs.md: expected " \
           "'velocity_rpm' (rpm)" in err
    assert "load_cell.csv: column 'time_ms' does not have the units of docs/logs.md: expected " \
           "'time_s' (seconds)" in err
    _only_good_landed(tmp_path)


def test_unknown_message_type(tmp_path: Path, campaign: Callable[..., Path],
                              capsys: pytest.CaptureFixture[str], recording: Recording) -> None:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    ts.register(get_types_from_msg("int32 counts\n", "rig_msgs/msg/EncoderCounts"))
    write_rosbag2(tmp_path / "logs" / "base", replace(recording, robot=None))
    with Writer(tmp_path / "logs" / "bad", version=9) as writer:
        conn = writer.add_connection("/robot/joint_states", "rig_msgs/msg/EncoderCounts",
                                     typestore=ts)
        cls = ts.types["rig_msgs/msg/EncoderCounts"]
        for i in range(10):
            writer.write(conn, 1000 + i, ts.serialize_cdr(cls(counts=i),
                                                          "rig_msgs/msg/EncoderCounts"))
    code, _, err = _ingest(tmp_path, campaign, "logs/bad", capsys, recording)
    assert code == 1
    assert "topic '/robot/joint_states' (robot) has message type rig_msgs/msg/EncoderCounts; " \
           "expected sensor_msgs/msg/JointState" in err
    _only_good_landed(tmp_path)


def test_times_backwards_and_repeating(tmp_path: Path, campaign: Callable[..., Path],
                                       capsys: pytest.CaptureFixture[str],
                                       recording: Recording) -> None:
    robot = recording.robot
    assert robot is not None
    t = robot.t_s.copy()
    t[1500] = t[1400]  # backwards at message 1500, beyond the stamp-order tolerance …
    t[2000] = t[1999]  # … and a repeat at 2000
    bad = replace(recording, robot=replace(robot, t_s=t, receive_s=robot.t_s))
    write_rosbag2(tmp_path / "logs" / "bad", bad, storage="mcap")
    code, _, err = _ingest(tmp_path, campaign, "logs/bad", capsys, recording)
    assert code == 1
    assert "/robot/joint_states (robot): sample times go backwards at 1 place: message 1500; " \
           "first at message 1500: t = 1.400000 s after t = 1.499000 s" in err
    assert "sample times repeat at 1 place: message 2000" in err
    trio = write_csv_trio(tmp_path / "logs" / "trio", bad, RIG, comment="logger v2\nrig A")
    shutil.rmtree(tmp_path / "ds")
    code, _, err = _ingest(tmp_path, campaign, "logs/trio", capsys, recording)
    assert code == 1
    # two comment lines, the header, then sample 1500 is data row 1501: line 1504
    assert f"{trio / 'robot.csv'} (robot): sample times go backwards at 1 place: line 1504" in err
    _only_good_landed(tmp_path)


def test_csv_load_cell_times_name_their_own_clock(tmp_path: Path,
                                                 campaign: Callable[..., Path],
                                                 capsys: pytest.CaptureFixture[str],
                                                 recording: Recording) -> None:
    """The DAQ's times are not on the robot's clock: the message says which reference."""
    load_cell = recording.load_cell
    assert load_cell is not None
    t = load_cell.t_s.copy()
    t[700] = t[699]
    write_csv_trio(tmp_path / "logs" / "trio", replace(recording, load_cell=replace(
        load_cell, t_s=t)), RIG, daq_offset_s=990.0)
    code, _, err = _ingest(tmp_path, campaign, "logs/trio", capsys, recording)
    assert code == 1
    assert "load_cell.csv (load_cell): sample times repeat at 1 place: line 702" in err
    assert "t = 0.699000 s after t = 0.699000 s (times from the load cell's first sample, on " \
           "its own clock)" in err
    _only_good_landed(tmp_path)


def test_metadata_count_disagrees(tmp_path: Path, campaign: Callable[..., Path],
                                  capsys: pytest.CaptureFixture[str],
                                  recording: Recording) -> None:
    bag = write_rosbag2(tmp_path / "logs" / "bad", recording)
    meta = bag / "metadata.yaml"
    n = len(recording.robot.t_s)  # type: ignore[union-attr]
    meta.write_text(meta.read_text().replace(f"message_count: {n}\n", f"message_count: {n + 7}\n",
                                             1))
    code, _, err = _ingest(tmp_path, campaign, "logs/bad", capsys, recording)
    assert code == 1
    assert f"topic '/robot/joint_states': the bag's metadata declares {n + 7} messages but " \
           f"{n} are present" in err
    _only_good_landed(tmp_path)


def test_sqlite_wal_is_replayed_not_lost(tmp_path: Path, campaign: Callable[..., Path],
                                         capsys: pytest.CaptureFixture[str],
                                         recording: Recording, signals: Signals) -> None:
    """A recorder killed before its checkpoint leaves messages in ``-wal``: all are read."""
    src = write_rosbag2(tmp_path / "src", recording)
    db = next(src.glob("*.db3"))
    bag = tmp_path / "logs" / "bad"
    bag.mkdir()
    shutil.copy(src / "metadata.yaml", bag / "metadata.yaml")
    conn = sqlite3.connect(db)
    conn.execute("PRAGMA journal_mode=WAL")
    rows = conn.execute("SELECT id, topic_id, timestamp, data FROM messages WHERE id > 6000"
                        ).fetchall()
    conn.execute("DELETE FROM messages WHERE id > 6000")
    conn.commit()
    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    conn.executemany("INSERT INTO messages VALUES (?, ?, ?, ?)", rows)
    conn.commit()  # now in the WAL only; copy before close (close would checkpoint)
    shutil.copy(db, bag / db.name)
    shutil.copy(f"{db}-wal", bag / f"{db.name}-wal")
    conn.close()
    wal = bag / f"{db.name}-wal"
    assert wal.stat().st_size > 0
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    code, _out, err = _ingest(tmp_path, campaign, "logs/bad", capsys, recording)
    assert code == 0, err
    _only_good_landed(tmp_path, "logs/bad")
    record = next(r for r in read_logs(tmp_path / "ds") if r.meta.log == "logs/bad")
    assert record.meta.quality["notes"]["sqlite_journal_replayed"] == [wal.name]
    np.testing.assert_array_equal(record.signals().force_n, signals.force_n)
    assert f"{db.name}-wal" in record.meta.inputs or f"logs/bad/{db.name}-wal" in \
        record.meta.inputs
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before  # input untouched


def test_gaps_nan_saturation_and_missing_are_flagged(tmp_path: Path,
                                                     campaign: Callable[..., Path],
                                                     capsys: pytest.CaptureFixture[str],
                                                     recording: Recording,
                                                     signals: Signals) -> None:
    lc = recording.load_cell
    assert lc is not None
    force = lc.force_n.copy()
    on = np.flatnonzero(force > 1.0)
    first, second = on[0], on[np.argmax(np.diff(on) > 100) + 1]
    force[first + 3] = np.nan                   # collision 1: a NaN reading
    force[second + 5: second + 8] = 49.5        # collision 2: saturated (>= 98 % of 50 N)
    missing = np.zeros(len(force), bool)
    missing[first + 10] = True                  # collision 1: an empty field
    keep = np.ones(len(force), bool)
    keep[300:340] = False                       # a 41 ms gap before the first strike
    rec = replace(recording, load_cell=WrenchStream(t_s=lc.t_s[keep], force_n=force[keep],
                                                    missing=missing[keep]))
    write_csv_trio(tmp_path / "logs" / "trio", rec, RIG, daq_offset_s=0.25, quantise=False)
    code, out, err = _ingest(tmp_path, campaign, "logs/trio", capsys, recording)
    assert code == 0, err
    assert "flags=gaps:load_cell,saturated,nan_force,missing_force" in out
    record = next(r for r in read_logs(tmp_path / "ds") if r.meta.log == "logs/trio")
    q = record.meta.quality
    assert q["gaps"]["load_cell"]["count"] == 1
    assert q["gaps"]["load_cell"]["longest_s"] == pytest.approx(0.041, abs=1e-6)
    c1, c2 = q["collisions"][0], q["collisions"][1]
    assert (c1["nan_readings"], c1["missing_readings"], c1["saturated"]) == (1, 1, False)
    assert (c2["nan_readings"], c2["saturated_readings"], c2["saturated"]) == (0, 3, True)
    force_col = record.table.column("force_n")
    values = force_col.to_numpy(zero_copy_only=False)
    nulls = force_col.is_null().to_numpy(zero_copy_only=False)
    assert np.isnan(values[~nulls]).sum() == 1    # the NaN reading stays NaN …
    assert nulls.sum() >= 1                        # … the empty field and the gap are null
    assert record.meta.clock_offset_s == pytest.approx(0.25, abs=2e-3)


def test_a_collision_at_a_late_gap_is_flagged(tmp_path: Path, campaign: Callable[..., Path],
                                             capsys: pytest.CaptureFixture[str],
                                             recording: Recording) -> None:
    """Every gap counts for the per-collision ``gap`` flag, not only the spans the metadata
    lists: 60 dropped readings before the first strike, then one inside the last strike."""
    lc = recording.load_cell
    assert lc is not None
    on = np.flatnonzero(lc.force_n > 1.0)
    last = on[np.flatnonzero(np.diff(on) > 100)[-1] + 1]
    keep = np.ones(len(lc.t_s), bool)
    keep[50:650:10] = False                     # 60 gaps of 2 ms in the quiet start
    keep[last + 5] = False                      # the 61st, in the last collision
    rec = replace(recording, load_cell=WrenchStream(t_s=lc.t_s[keep], force_n=lc.force_n[keep]))
    write_rosbag2(tmp_path / "logs" / "gappy", rec)
    manifest = campaign(["logs/gappy"])
    code = main(["ingest", str(manifest), "--dataset", str(tmp_path / "ds"), "--quiet"])
    _, err = capsys.readouterr()
    assert code == 0, err
    q = read_logs(tmp_path / "ds")[0].meta.quality
    gaps = q["gaps"]["load_cell"]
    assert gaps["count"] == 61
    assert len(gaps["spans_s"]) == 50           # the metadata lists the first 50
    assert [c["gap"] for c in q["collisions"]] == [False, False, True]


def test_an_unexpected_reader_error_refuses_that_log_only(
        tmp_path: Path, campaign: Callable[..., Path], capsys: pytest.CaptureFixture[str],
        recording: Recording, monkeypatch: pytest.MonkeyPatch) -> None:
    """A defect we did not foresee (here injected into processing of one log) refuses that log,
    names it and the error, and the batch's good logs still land."""
    real = ingest_module.process

    def faulty(raw: object, **kwargs: object) -> object:
        if "odd.bag" in str(kwargs["where"]):
            raise ZeroDivisionError("float division by zero")
        return real(raw, **kwargs)  # type: ignore[arg-type]

    write_ros1(tmp_path / "logs" / "odd.bag", recording)
    monkeypatch.setattr(ingest_module, "process", faulty)
    code, _, err = _ingest(tmp_path, campaign, "logs/odd.bag", capsys, recording)
    assert code == 1
    assert re.search(r"odd\.bag \(manifest line \d+\): unexpected ZeroDivisionError while "
                     r"reading it \(float division by zero\) at test_bad_input\.py:\d+", err)
    _only_good_landed(tmp_path)
