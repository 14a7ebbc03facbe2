"""Hostile input: implausible values, cut-off rows, byte-order marks, late messages, clock jumps.

Each case writes real logs (CSV trios, rosbag2 MCAP) beside a good ROS 1 bag and asserts what is
said (the log, the field or row, the remedy) and what survives (the good log lands).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rigtwin.pipeline.analysis.metrics import summary_table, trials_table
from rigtwin.pipeline.emulation.logwriters import (
    Recording,
    WrenchStream,
    write_csv_trio,
    write_rosbag2,
)
from rigtwin.pipeline.ingest.bags import STAMP_TOLERANCE_NS, stamp_order
from rigtwin.pipeline.ingest.base import WrenchSamples
from rigtwin.pipeline.ingest.plausible import PlausibilityBounds, check_load_cell
from rigtwin.pipeline.storage.dataset import LogRecord, read_logs
from rigtwin.twin.params import RigParams
from tests.pipeline.ingest.test_bad_input import _ingest, _only_good_landed

RIG = RigParams()


def _set_field(path: Path, row: int, column: str, text: str) -> int:
    """Write ``text`` into data row ``row`` (0-based) of a comment-free CSV; its file line."""
    lines = path.read_text().splitlines(keepends=True)
    header = lines[0].strip().split(",")
    fields = lines[row + 1].rstrip("\n").split(",")
    fields[header.index(column)] = text
    lines[row + 1] = ",".join(fields) + "\n"
    path.write_text("".join(lines))
    return row + 2


def _record(tmp_path: Path, log: str) -> LogRecord:
    return next(r for r in read_logs(tmp_path / "ds") if r.meta.log == log)


def _strike_rows(recording: Recording) -> tuple[int, int]:
    """A load-cell row inside the first strike and an encoder row at the same time."""
    lc = recording.load_cell
    robot = recording.robot
    assert lc is not None
    assert robot is not None
    k = int(np.argmax(lc.force_n > 5.0))
    return k, int(np.searchsorted(robot.t_s, lc.t_s[k]))


def test_isolated_implausible_csv_values_are_masked_flagged_and_left_out(
        tmp_path: Path, campaign: Callable[..., Path], capsys: pytest.CaptureFixture[str],
        recording: Recording) -> None:
    trio = write_csv_trio(tmp_path / "logs" / "trio", recording, RIG)
    k_force, k_robot = _strike_rows(recording)
    _set_field(trio / "load_cell.csv", k_force, "force_n", "inf")
    _set_field(trio / "robot.csv", k_robot, "velocity_rpm", "1e308")
    _set_field(trio / "robot.csv", k_robot + 40, "current_ma", "nan")
    _set_field(trio / "environment.csv", 100, "velocity_rpm", "-inf")
    code, out, err = _ingest(tmp_path, campaign, "logs/trio", capsys, recording)
    assert code == 0, err
    for stream in ("robot", "environment", "load_cell"):
        assert f"implausible:{stream}" in out
    record = _record(tmp_path, "logs/trio")
    q = record.meta.quality
    assert q["plausibility"]["masked"] == {"robot": {"omega": 1, "torque": 1},
                                           "environment": {"omega": 1},
                                           "load_cell": {"force": 1}}
    first = q["collisions"][0]
    assert first["implausible"]
    assert first["implausible_readings"]["load_cell"] == 1
    assert first["implausible_readings"]["robot"] == 2
    assert not any(c["implausible"] for c in q["collisions"][1:])
    for column in ("force_n", "omega_r_rad_s", "omega_e_rad_s", "tau_r_nm", "theta_r_rad"):
        values = record.table.column(column).to_numpy(zero_copy_only=False)
        assert not np.isinf(values).any(), column
    trials = trials_table([record])
    assert not trials["complete"].iloc[0]
    assert trials["complete"].iloc[1:].all()
    summary = summary_table(trials)
    assert int(summary["n"].iloc[0]) == len(trials) - 1
    assert math.isfinite(float(summary["peak_force_mean"].iloc[0]))
    assert math.isfinite(float(summary["cvr"].iloc[0]))


def test_runs_of_implausible_values_refuse_the_log_naming_the_row(
        tmp_path: Path, campaign: Callable[..., Path], capsys: pytest.CaptureFixture[str],
        recording: Recording) -> None:
    trio = write_csv_trio(tmp_path / "logs" / "trio", recording, RIG)
    lines = [_set_field(trio / "robot.csv", 500 + i, "velocity_rpm", "1e308") for i in range(8)]
    code, _, err = _ingest(tmp_path, campaign, "logs/trio", capsys, recording)
    assert code == 1
    assert f"{trio / 'robot.csv'} (robot): 8 implausible reading(s) (longest run 8" in err
    assert f"first at line {lines[0]}: omega = " in err
    assert "cut it before that sample or re-export it" in err
    _only_good_landed(tmp_path)


def test_non_finite_time_is_refused_naming_the_line(
        tmp_path: Path, campaign: Callable[..., Path], capsys: pytest.CaptureFixture[str],
        recording: Recording) -> None:
    trio = write_csv_trio(tmp_path / "logs" / "trio", recording, RIG)
    line = _set_field(trio / "environment.csv", 1200, "time_s", "nan")
    code, _, err = _ingest(tmp_path, campaign, "logs/trio", capsys, recording)
    assert code == 1
    assert (f"{trio / 'environment.csv'} (environment): 1 sample time(s) are not finite; "
            f"first at line {line}: t = nan") in err
    assert "fix or remove that sample" in err
    _only_good_landed(tmp_path)


def test_bom_is_accepted_and_a_cut_off_last_row_is_flagged(
        tmp_path: Path, campaign: Callable[..., Path], capsys: pytest.CaptureFixture[str],
        recording: Recording) -> None:
    trio = write_csv_trio(tmp_path / "logs" / "trio", recording, RIG)
    robot = trio / "robot.csv"
    robot.write_bytes(b"\xef\xbb\xbf" + robot.read_bytes())
    env = trio / "environment.csv"
    text = env.read_text()
    n_lines = len(text.splitlines())
    env.write_text(text[:-4])  # the export stopped mid-row: no line break, last field cut
    code, out, err = _ingest(tmp_path, campaign, "logs/trio", capsys, recording)
    assert code == 0, err
    assert "truncated" in out
    record = _record(tmp_path, "logs/trio")
    assert record.meta.quality["notes"]["truncated_last_row"] == {"environment.csv": n_lines}
    assert "truncated" in record.meta.quality["flags"]
    _only_good_landed(tmp_path, "logs/trio")


def test_a_late_message_is_put_in_stamp_order(
        tmp_path: Path, campaign: Callable[..., Path], capsys: pytest.CaptureFixture[str],
        recording: Recording) -> None:
    robot = recording.robot
    assert robot is not None
    receive = robot.t_s.copy()
    receive[1500] += 0.003  # delivered 3 ms late, behind two messages stamped after it
    late = replace(recording, robot=replace(robot, receive_s=receive))
    write_rosbag2(tmp_path / "logs" / "late", late, storage="mcap")
    code, _, err = _ingest(tmp_path, campaign, "logs/late", capsys, recording)
    assert code == 0, err
    record = _record(tmp_path, "logs/late")
    assert record.meta.quality["notes"]["reordered_by_stamp"] == {"/robot/joint_states": 3}
    theta = record.table.column("theta_r_rad").to_numpy()
    assert np.allclose(theta[:3000], robot.theta_rad[:3000] - robot.theta_rad[0], atol=1e-9)


def test_stamp_order_tolerance() -> None:
    assert stamp_order(np.array([0, 2, 3, 1, 4])) is not None
    assert stamp_order(np.array([0, 1, 2])) is None
    assert stamp_order(np.array([0, STAMP_TOLERANCE_NS + 10, 5])) is None


def test_a_huge_theta_in_a_bag_is_masked(
        tmp_path: Path, campaign: Callable[..., Path], capsys: pytest.CaptureFixture[str],
        recording: Recording) -> None:
    robot = recording.robot
    assert robot is not None
    theta = robot.theta_rad.copy()
    theta[700] = 1e306  # a flipped exponent bit
    bad = replace(recording, robot=replace(robot, theta_rad=theta))
    write_rosbag2(tmp_path / "logs" / "flip", bad, storage="mcap")
    code, out, err = _ingest(tmp_path, campaign, "logs/flip", capsys, recording)
    assert code == 0, err
    assert "implausible:robot" in out
    record = _record(tmp_path, "logs/flip")
    assert record.meta.quality["plausibility"]["masked"] == {"robot": {"theta": 1}}
    values = record.table.column("theta_r_rad").to_numpy()
    assert np.abs(values).max() < 10.0


def test_a_clock_jump_is_refused_not_resampled(
        tmp_path: Path, campaign: Callable[..., Path], capsys: pytest.CaptureFixture[str],
        recording: Recording) -> None:
    robot, env, lc = recording.robot, recording.environment, recording.load_cell
    assert robot is not None
    assert env is not None
    assert lc is not None

    def jump(t: np.ndarray) -> np.ndarray:
        return np.where(np.arange(len(t)) >= 2000, t + 3e4, t)

    bad = replace(recording, robot=replace(robot, t_s=jump(robot.t_s)),
                  environment=replace(env, t_s=jump(env.t_s)),
                  load_cell=WrenchStream(t_s=jump(lc.t_s), force_n=lc.force_n))
    write_rosbag2(tmp_path / "logs" / "jump", bad, storage="mcap")
    code, _, err = _ingest(tmp_path, campaign, "logs/jump", capsys, recording)
    assert code == 1
    assert "/robot/joint_states (robot): the sample times jump by 30000 s at message 2000" in err
    assert "cut the log there" in err
    _only_good_landed(tmp_path)


def test_force_bound_is_ten_times_the_cell_range() -> None:
    force = np.zeros(200)
    force[50], force[120] = 499.0, 501.0  # the shipped cell: 50 N range, bound 500 N
    lc = WrenchSamples(source="lc.csv", t_s=np.arange(200) * 1e-3, force_n=force,
                       missing=np.zeros(200, bool), index=np.arange(200, dtype=np.int64))
    kept, masked, refusal = check_load_cell(lc, RIG.load_cell_range_n, PlausibilityBounds())
    assert refusal is None
    assert masked.reasons == {"force": 1}
    assert masked.t_s.tolist() == [0.12]
    assert kept.missing[120]
    assert not kept.missing[50]
    assert kept.force_n[50] == 499.0
    _, _, refusal = check_load_cell(lc, RIG.load_cell_range_n,
                                    PlausibilityBounds(force_range_factor=5.0,
                                                       max_isolated_fraction=0.005))
    assert refusal is not None
    assert "lc.csv (load_cell): 2 implausible reading(s)" in refusal
