"""Round trip for every log form: write with rosbags (or as CSV) → ingest → compare."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rigtwin.pipeline.emulation.logwriters import (
    Recording,
    recording_from_signals,
    write_csv_trio,
    write_mcap,
    write_ros1,
    write_rosbag2,
)
from rigtwin.pipeline.ingest.batch import ingest
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest
from rigtwin.twin.params import RigParams
from rigtwin.twin.signals import Signals

RIG = RigParams()

WRITERS: dict[str, Callable[[Path, Recording], Path]] = {
    "sq": lambda p, r: write_rosbag2(p, r),
    "sqz": lambda p, r: write_rosbag2(p, r, compress=True),
    "mc": lambda p, r: write_rosbag2(p, r, storage="mcap"),
    "x.mcap": lambda p, r: write_mcap(p, r, compress=True),
    "x.bag": lambda p, r: write_ros1(p, r),
    "z.bag": lambda p, r: write_ros1(p, r, compress=True),
}
FORMS = {"sq": "rosbag2-sqlite3", "sqz": "rosbag2-sqlite3", "mc": "rosbag2-mcap",
         "x.mcap": "mcap", "x.bag": "ros1", "z.bag": "ros1"}


@pytest.mark.parametrize("name", sorted(WRITERS))
def test_bag_round_trip(name: str, tmp_path: Path, campaign: Callable[..., Path],
                        recording: Recording, signals: Signals) -> None:
    WRITERS[name](tmp_path / "logs" / name, recording)
    manifest = load_manifest(campaign([f"logs/{name}"]))
    (result,) = ingest(manifest, tmp_path / "ds", progress=False)
    assert result.status == "written", result.problems
    assert result.form == FORMS[name]
    assert result.collisions == 3
    (record,) = read_logs(tmp_path / "ds")
    got = record.signals()
    assert record.meta.source == "hardware"
    assert len(got) == len(signals)
    np.testing.assert_allclose(got.t_s, signals.t_s, atol=1e-12)
    for column in ("theta_r_rad", "omega_r_rad_s", "theta_e_rad", "omega_e_rad_s", "tau_r_nm"):
        # stamps are whole nanoseconds: sub-ns interpolation error only
        np.testing.assert_allclose(getattr(got, column), getattr(signals, column), atol=1e-9)
    np.testing.assert_array_equal(got.force_n, signals.force_n)  # bin max of the same samples
    assert set(record.meta.inputs) == {str(f.relative_to(tmp_path))
                                       for f in manifest.log_path(manifest.logs[0]).rglob("*")
                                       if f.is_file()} | ({f"logs/{name}"} if "." in name
                                                          else set())
    assert record.meta.quality["notes"]["bulk_decoded"] == {
        "/robot/joint_states": len(signals), "/environment/joint_states": len(signals),
        "/load_cell/wrench": len(signals)}


def test_csv_round_trip_with_wrap_and_clock_offset(tmp_path: Path, campaign: Callable[..., Path],
                                                   signals: Signals) -> None:
    rec = recording_from_signals(signals, t0_s=8123.25)
    write_csv_trio(tmp_path / "logs" / "trio", rec, RIG, robot_qc0=-(2**31) + 300,
                   daq_offset_s=8122.9137, quantise=False)
    lines = (tmp_path / "logs" / "trio" / "robot.csv").read_text().splitlines()
    assert lines[1].split(",")[1] == str(-(2**31) + 300)
    assert any(line.split(",")[1].startswith("21474") for line in lines[2:])  # wrapped back
    (result,) = ingest(load_manifest(campaign(["logs/trio"])), tmp_path / "ds", progress=False)
    assert result.status == "written", result.problems
    assert result.clock_offset_s == pytest.approx(8122.9137, abs=2e-3)
    (record,) = read_logs(tmp_path / "ds")
    got = record.signals()
    assert record.meta.quality["notes"]["counter_wraps"]["robot"] >= 1
    step_r = RIG.robot_motor.qc_to_rad(1.0)
    step_e = RIG.environment_motor.qc_to_rad(1.0)
    np.testing.assert_allclose(got.theta_r_rad, signals.theta_r_rad, atol=0.51 * step_r)
    np.testing.assert_allclose(got.theta_e_rad, signals.theta_e_rad, atol=0.51 * step_e)
    np.testing.assert_allclose(got.omega_r_rad_s, signals.omega_r_rad_s, atol=1e-3)
    np.testing.assert_allclose(got.tau_r_nm, signals.tau_r_nm, atol=1e-4)
    assert np.nanmax(got.force_n) == pytest.approx(signals.force_n.max(), abs=1e-4)


def test_reingest_adds_nothing_and_inputs_untouched(tmp_path: Path,
                                                    campaign: Callable[..., Path],
                                                    recording: Recording) -> None:
    bag = write_ros1(tmp_path / "logs" / "x.bag", recording)
    before = (bag.read_bytes(), bag.stat().st_mtime_ns)
    manifest = load_manifest(campaign(["logs/x.bag"]))
    first = ingest(manifest, tmp_path / "ds", progress=False)
    files = sorted((tmp_path / "ds").rglob("*"))
    second = ingest(manifest, tmp_path / "ds", progress=False)
    assert [r.status for r in first] == ["written"]
    assert [r.status for r in second] == ["present"]
    assert sorted((tmp_path / "ds").rglob("*")) == files
    assert (bag.read_bytes(), bag.stat().st_mtime_ns) == before


def test_csv_header_with_spaces_after_the_commas(tmp_path: Path, campaign: Callable[..., Path],
                                                 recording: Recording) -> None:
    """``time_s, position_qc, …`` (a common export style) reads like the plain header; it
    used to crash the whole ingest run with a ValueError instead."""
    spaced = {"robot": "time_s, position_qc, velocity_rpm, current_ma",
              "environment": "time_s , position_qc,velocity_rpm ,current_ma",
              "load_cell": "time_s, force_n"}
    write_csv_trio(tmp_path / "logs" / "plain", recording, RIG)
    write_csv_trio(tmp_path / "logs" / "spaced", recording, RIG, headers=spaced)
    results = ingest(load_manifest(campaign(["logs/plain", "logs/spaced"])), tmp_path / "ds",
                     progress=False)
    assert [r.status for r in results] == ["written", "written"], [r.problems for r in results]
    tables = {r.meta.log: r.table for r in read_logs(tmp_path / "ds")}
    assert tables["logs/spaced"].equals(tables["logs/plain"])
