"""Ingest in chunks gives the file ingest in one chunk gives, bit for bit.

One log of a dozen strikes, with a gap in every stream, a masked implausible velocity and an
environment velocity that has to be derived from θ, is ingested with one chunk and with chunk
sizes chosen so that a chunk boundary falls inside a collision, inside the gap and at the masked
reading (and with very small chunks, so boundaries fall everywhere). Table and metadata must
not differ, for a rosbag2 log (messages decoded in chunks, rows written in chunks) and for a
CSV trio (rows written in chunks).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from rigtwin.pipeline.emulation.logwriters import (
    JointStream,
    Recording,
    WrenchStream,
    recording_from_signals,
    write_csv_trio,
    write_rosbag2,
)
from rigtwin.pipeline.ingest.batch import ingest_log
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical
from rigtwin.twin.variation import StrikeVariation

RIG = RigParams()
GAP_S = (6.400, 6.430)
"""Every stream loses its samples here (30 periods)."""
MASKED_AT = 4321
"""The robot sample whose velocity is implausible (masked)."""


@pytest.fixture(scope="module")
def long_recording() -> Recording:
    signals = simulate_physical(RIG, Hyperbolic(eta=1.0),
                                duration_s=RIG.trajectory.duration_for(12),
                                variation=StrikeVariation(seed=5))
    rec = recording_from_signals(signals, t0_s=2000.0)
    assert rec.robot is not None
    assert rec.environment is not None
    assert rec.load_cell is not None
    omega_r = rec.robot.omega_rad_s.copy()
    omega_r[MASKED_AT] = 1e9  # beyond any motor: masked, counted
    omega_e = rec.environment.omega_rad_s.copy()
    omega_e[777] = np.nan  # Form 1: a gappy velocity is derived from θ

    t = rec.robot.t_s - 2000.0
    keep = ~((t >= GAP_S[0]) & (t < GAP_S[1]))

    def joint(s: JointStream, omega: np.ndarray) -> JointStream:
        return JointStream(t_s=s.t_s[keep], theta_rad=s.theta_rad[keep],
                           omega_rad_s=omega[keep],
                           effort_nm=None if s.effort_nm is None else s.effort_nm[keep])

    return Recording(robot=joint(rec.robot, omega_r),
                     environment=joint(rec.environment, omega_e),
                     load_cell=WrenchStream(t_s=rec.load_cell.t_s[keep],
                                            force_n=rec.load_cell.force_n[keep]))


def _ingest(manifest_path: Path, dataset: Path, **chunks: int) -> tuple[object, dict[str, object]]:
    manifest = load_manifest(manifest_path)
    result = ingest_log(manifest, manifest.logs[0], dataset, **chunks)
    assert result.status == "written", result.problems
    (record,) = read_logs(dataset)
    return record.table, dataclasses.asdict(record.meta)


def _boundaries(table: object, masked_row: int) -> dict[str, int]:
    """Chunk sizes (rows) whose first boundary falls inside a collision, inside the gap, at
    the masked reading's row, and a small odd size."""
    assert hasattr(table, "column")
    force = table.column("force_n").to_numpy(zero_copy_only=False)
    strikes = np.flatnonzero(np.nan_to_num(force) > 5.0)
    gap_row = round((GAP_S[0] + GAP_S[1]) / 2 * 1000)
    return {"collision": int(strikes[len(strikes) // 2]) + 3, "gap": gap_row,
            "masked": masked_row, "small": 997}


def test_bag_in_chunks_is_the_bag_in_one(tmp_path: Path, campaign: Callable[..., Path],
                                         long_recording: Recording) -> None:
    write_rosbag2(tmp_path / "logs" / "long", long_recording)
    manifest = campaign(["logs/long"])
    big = 10**9
    table, meta = _ingest(manifest, tmp_path / "one", chunk_messages=big, chunk_samples=big)
    quality = meta["quality"]
    assert isinstance(quality, dict)
    assert quality["gaps"]["robot"]["count"] == 2  # the gap, and the masked sample dropped
    assert quality["gaps"]["load_cell"]["count"] == 1
    assert quality["plausibility"]["masked"] == {"robot": {"omega": 1}}
    assert quality["channels"]["environment"]["velocity"] == "derived from position"
    assert len(quality["collisions"]) == 12
    rows = _boundaries(table, MASKED_AT)
    # messages: the masked message opens a chunk; the gap's first missing message is a
    # boundary; tiny chunks put boundaries everywhere
    gap_message = int(np.searchsorted(long_recording.robot.t_s - 2000.0, GAP_S[0]))
    cases = {name: {"chunk_samples": size, "chunk_messages": size}
             for name, size in rows.items()}
    cases["masked message"] = {"chunk_messages": MASKED_AT, "chunk_samples": big}
    cases["gap message"] = {"chunk_messages": gap_message, "chunk_samples": big}
    cases["tiny"] = {"chunk_messages": 61, "chunk_samples": 53}
    for name, chunks in cases.items():
        got, got_meta = _ingest(manifest, tmp_path / name.replace(" ", "_"), **chunks)
        assert got.equals(table), name  # type: ignore[attr-defined]
        assert got_meta == meta, name
    files = sorted((tmp_path / "small").rglob("*.parquet"))
    assert pq.ParquetFile(files[0]).num_row_groups == -(-len(table) // 997)  # type: ignore[arg-type]


def test_csv_in_chunks_is_the_csv_in_one(tmp_path: Path, campaign: Callable[..., Path],
                                         long_recording: Recording) -> None:
    write_csv_trio(tmp_path / "logs" / "long", long_recording, RIG, daq_offset_s=37.25)
    manifest = campaign(["logs/long"])
    table, meta = _ingest(manifest, tmp_path / "one", chunk_samples=10**9)
    assert meta["clock_offset_s"] is not None
    for name, size in _boundaries(table, MASKED_AT).items():
        got, got_meta = _ingest(manifest, tmp_path / name, chunk_samples=size)
        assert got.equals(table), name  # type: ignore[attr-defined]
        assert got_meta == meta, name


@pytest.mark.parametrize("block", [1, 2, 3, 7, 64])
def test_force_bins_in_blocks_are_the_bins_in_one(block: int) -> None:
    """The resampled force is the same whatever number of readings is binned at a time, also
    where a block's edge cuts a bin (2 kHz readings: two per 1 kHz bin), at a NaN reading and
    at a missing one."""
    from rigtwin.pipeline.ingest.process import _bin_max

    rng = np.random.default_rng(5)
    t = np.arange(200) / 2000.0 + 1e-4
    f = rng.normal(size=200)
    f[[9, 10]] = [7.0, 5.0]  # one bin's two readings, the larger first
    f[40] = np.nan
    missing = np.zeros(200, dtype=bool)
    missing[77] = True
    grid = np.arange(90) / 1000.0
    whole = _bin_max(grid, t, f, missing, 5e-4, 1000.0, block=10**9)
    cut = _bin_max(grid, t, f, missing, 5e-4, 1000.0, block=block)
    np.testing.assert_array_equal(cut[0], whole[0])
    np.testing.assert_array_equal(cut[1], whole[1])
    assert whole[0][5] == 7.0
