"""Values inside physical bounds: every manifest number and every count of the command line has a
range checked when it is read (exit 2 naming the key or flag and the range, before any work);
a NaN force reading at a collision's peak takes the collision out of the statistics as an inf
does; a CSV trio whose files end at different times is flagged; a manifest that is not a regular
file is refused without blocking, one with a byte-order mark read; NUL bytes in a CSV are a
clear refusal."""

from __future__ import annotations

import math
import os
import resource
import subprocess
from pathlib import Path

import numpy as np
import pytest

from rigtwin.pipeline import cli
from rigtwin.pipeline.analysis.metrics import summary_table, trials_table
from rigtwin.pipeline.emulation.logwriters import Recording, write_csv_trio
from rigtwin.pipeline.errors import ManifestError
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import RANGES, load_manifest
from rigtwin.twin.params import RigParams
from tests.faults.campaigns import RIG, ingest, one_log_manifest, two_strikes
from tests.faults.conftest import REPOSITORY, WAIT_S, child_env, rigtwin_cmd


@pytest.fixture(scope="module")
def recording() -> Recording:
    return two_strikes()


# ------------------------------------------------------------------ manifest numbers

@pytest.mark.parametrize(("table", "key", "value", "shown"), [
    ("[segmentation]", "window_s", "1e300", "from 0.001 to 60 s"),
    ("[rig]", "kr_nm_per_rad", "1e308", "from 0 to 10000 N*m/rad"),
    ("[rig.robot_motor]", "gear_ratio", "0", "from 0.001 to 10000"),
    ("[rig.environment_motor]", "counts_per_turn", "0", "from 1 to 16777216 counts"),
    ("[rig.trajectory]", "frequency_hz", "1e6", "from 0.001 to 100 Hz"),
    ("[rig]", "load_cell_range_n", "0", "from 0.001 to 1e+06 N"),
    ("[segmentation]", "onset_force_n", "1e200", "from 1e-06 to 100000 N"),
])
def test_a_manifest_number_outside_its_range_is_refused_up_front(
    tmp_path: Path, table: str, key: str, value: str, shown: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    (tmp_path / "log").mkdir()
    manifest = one_log_manifest(tmp_path, "log", extra=f"{table}\n{key} = {value}\n")
    code, said = ingest(manifest, tmp_path / "ds", capsys)
    assert code == 2, said
    assert f"key '{key}' = " in said
    assert f"is outside its allowed range, {shown}" in said
    assert "campaign.toml:5:" in said  # the line of the key


def test_a_log_number_outside_its_range_is_refused(tmp_path: Path) -> None:
    (tmp_path / "log").mkdir()
    manifest = one_log_manifest(tmp_path, "log").read_text().replace("eta = 1.0", "eta = 1e9")
    (tmp_path / "campaign.toml").write_text(manifest)
    with pytest.raises(ManifestError, match=r"\[\[log\]\] #1 key 'eta' = 1000000000.0 is outside "
                                            r"its allowed range, from 0 to 100"):
        load_manifest(tmp_path / "campaign.toml")


def test_a_channel_scale_outside_its_range_is_refused(tmp_path: Path) -> None:
    (tmp_path / "log").mkdir()
    manifest = one_log_manifest(tmp_path, "log", extra="[channels.load_cell]\nscale = 1e300\n")
    with pytest.raises(ManifestError, match=r"\[channels.load_cell\] key 'scale' = 1e\+300 is "
                                            r"outside its allowed range, \|value\| from 1e-12"):
        load_manifest(manifest)


def test_every_range_holds_the_defaults_and_the_shipped_campaign() -> None:
    shipped = load_manifest(REPOSITORY / "data" / "campaign" / "campaign.toml")
    assert shipped.logs
    for name, (low, high, _) in RANGES.items():
        assert low < high, name
    checked = 0
    for rig in (shipped.rig, RigParams()):
        for key, value in rig.as_flat_dict().items():
            name = key.replace("robot_motor.", "motor.").replace("environment_motor.", "motor.")
            if name in RANGES and value is not None:
                low, high, _ = RANGES[name]
                assert low <= value <= high, (key, value)
                checked += 1
    assert checked > 20


# ------------------------------------------------------------------ command-line counts

@pytest.mark.parametrize(("argv", "flag", "shown"), [
    (["ingest", "M.toml", "--dataset", "D", "--rate-hz", "1e-3"], "--rate-hz",
     "1e-3 is outside the allowed range, 50 to 100000 Hz"),
    (["report", "D", "--out", "R", "--bootstrap", "1000000000"], "--bootstrap",
     "1000000000 is outside the allowed range, 0 to 100000"),
    (["sweep", "--grid", "bogus", "--out", "S", "--collisions", "1000000000"], "--collisions",
     "1000000000 is outside the allowed range, 2 to 10000"),
    (["sweep", "--grid", "bogus", "--out", "S", "--workers", "0"], "--workers",
     "0 is outside the allowed range, 1 to 1024"),
    (["simulate", "--campaign", "M.toml", "--dataset", "D", "--collisions", "1000000000"],
     "--collisions",
     "1000000000 is outside the allowed range, 1 to 10000"),
    (["calibrate", "--targets", "T.toml", "--out", "C", "--budget", "1000000000"], "--budget",
     "1000000000 is outside the allowed range, 1 to 100000"),
    (["identify", "D", "--out", "I", "--workers", "100000"], "--workers",
     "100000 is outside the allowed range, 1 to 1024"),
    (["identify", "D", "--out", "I", "--seed", "-1"], "--seed",
     "-1 is outside the allowed range, 0 to 4294967295"),
    (["replay", "D", "--log", "x", "--out", "R", "--collision", "0"], "--collision",
     "0 is outside the allowed range, 1 to 1000000"),
    (["demo", "--out", "O", "--workers", "0"], "--workers",
     "0 is outside the allowed range, 1 to 1024"),
])
def test_a_command_line_count_outside_its_range_is_refused_when_parsed(
    tmp_path: Path, argv: list[str], flag: str, shown: str,
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)  # whatever a command would write lands here, not in the tree
    with pytest.raises(SystemExit) as stopped:
        cli.main(argv)
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {flag}: {shown}" in err


def test_the_python_api_checks_the_grid_rate(tmp_path: Path) -> None:
    import rigtwin

    (tmp_path / "log").mkdir()
    manifest = one_log_manifest(tmp_path, "log")
    with pytest.raises(rigtwin.pipeline.errors.IngestError,
                       match=r"rate_hz = 0.001 \(--rate-hz\) is outside the allowed range"):
        rigtwin.ingest(manifest, tmp_path / "ds", rate_hz=1e-3)
    assert not (tmp_path / "ds").exists()


# ------------------------------------------------------------------ NaN at a peak

def _rows(path: Path) -> tuple[list[str], int]:
    lines = path.read_text().splitlines()
    return lines, next(k for k, line in enumerate(lines) if line.startswith("time_s"))


def _peak_row(recording: Recording) -> int:
    """The load cell's row (0-based data row) at the first strike's peak."""
    lc = recording.load_cell
    assert lc is not None
    first = np.flatnonzero(lc.force_n > 1.0)
    end = first[np.argmax(np.diff(first) > 1)] if (np.diff(first) > 1).any() else first[-1]
    return int(first[0] + np.argmax(lc.force_n[first[0]:end + 1]))


def _set_force(trio: Path, row: int, text: str) -> None:
    lines, header = _rows(trio / "load_cell.csv")
    time_s = lines[header + 1 + row].split(",")[0]
    lines[header + 1 + row] = f"{time_s},{text}"
    (trio / "load_cell.csv").write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("reading", ["nan", "inf"])
def test_a_non_finite_reading_at_a_peak_takes_the_collision_out(
    tmp_path: Path, recording: Recording, reading: str, capsys: pytest.CaptureFixture[str],
) -> None:
    trio = write_csv_trio(tmp_path / "trio", recording, RIG)
    _set_force(trio, _peak_row(recording), reading)
    code, said = ingest(one_log_manifest(tmp_path, "trio"), tmp_path / "ds", capsys)
    assert code == 0, said
    (record,) = read_logs(tmp_path / "ds")
    first = record.meta.quality["collisions"][0]
    assert first["nan_at_peak" if reading == "nan" else "implausible"]
    assert "nan_force" in record.meta.quality["flags"] or reading == "inf"
    trials = trials_table([record])
    assert len(trials) == 2
    assert not trials["complete"].iloc[0], "the collision whose peak is unknown stays out"
    assert trials["complete"].iloc[1]
    summary = summary_table(trials)
    assert int(summary["n"].iloc[0]) == 1
    assert math.isfinite(float(summary["peak_force_mean"].iloc[0]))


# ------------------------------------------------------------------ a trio cut at a line end

@pytest.mark.parametrize("cut", ["robot.csv", "load_cell.csv"])
def test_a_trio_file_cut_at_a_line_end_is_flagged(
    tmp_path: Path, recording: Recording, cut: str, capsys: pytest.CaptureFixture[str],
) -> None:
    trio = write_csv_trio(tmp_path / "trio", recording, RIG)
    lines, header = _rows(trio / cut)
    kept = header + 1 + int(0.8 * (len(lines) - header - 1))
    (trio / cut).write_text("\n".join(lines[:kept]) + "\n")  # ends with a whole line
    code, said = ingest(one_log_manifest(tmp_path, "trio"), tmp_path / "ds", capsys)
    assert code == 0, said
    assert "flags=truncated" in said
    (record,) = read_logs(tmp_path / "ds")
    uneven = record.meta.quality["uneven_ends"]
    signal = cut.removesuffix(".csv")
    assert uneven["files"] == {signal: cut}
    assert uneven["short_by_s"][signal] > 0.3  # a fifth of a 2.3 s recording


def test_a_whole_trio_is_not_flagged(
    tmp_path: Path, recording: Recording, capsys: pytest.CaptureFixture[str],
) -> None:
    write_csv_trio(tmp_path / "trio", recording, RIG, daq_offset_s=3.5)
    code, said = ingest(one_log_manifest(tmp_path, "trio"), tmp_path / "ds", capsys)
    assert code == 0, said
    (record,) = read_logs(tmp_path / "ds")
    assert "uneven_ends" not in record.meta.quality
    assert "truncated" not in record.meta.quality["flags"]


# ------------------------------------------------------------------ manifests that are not files

def _limited() -> None:
    """In the child: at most 2 GiB of address space, so a command that reads without end fails
    fast instead of taking the machine's memory."""
    resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))


@pytest.mark.parametrize("kind", ["device", "fifo", "folder"])
def test_a_manifest_that_is_not_a_regular_file_is_refused_without_blocking(
    tmp_path: Path, kind: str,
) -> None:
    path = {"device": Path("/dev/zero"), "fifo": tmp_path / "campaign.toml",
            "folder": tmp_path / "folder.toml"}[kind]
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "folder":
        path.mkdir()
    done = subprocess.run(rigtwin_cmd("ingest", str(path), "--dataset", str(tmp_path / "ds")),
                          cwd=REPOSITORY, env=child_env(), capture_output=True, text=True,
                          timeout=WAIT_S, preexec_fn=_limited, check=False)
    assert done.returncode == 2, done.stderr
    what = {"device": "a device", "fifo": "a FIFO (named pipe)", "folder": "a folder"}[kind]
    assert f"rigtwin: error: {path}: {what}, not a manifest file" in done.stderr


def test_a_manifest_with_a_byte_order_mark_is_read(tmp_path: Path) -> None:
    (tmp_path / "log").mkdir()
    manifest = one_log_manifest(tmp_path, "log")
    manifest.write_bytes(b"\xef\xbb\xbf" + manifest.read_bytes())
    assert load_manifest(manifest).name == "faults"


# ------------------------------------------------------------------ NUL bytes in a CSV

@pytest.mark.parametrize("where", ["robot.csv", "load_cell.csv"])
def test_nul_bytes_in_a_csv_are_a_clear_refusal(
    tmp_path: Path, recording: Recording, where: str, capsys: pytest.CaptureFixture[str],
) -> None:
    trio = write_csv_trio(tmp_path / "trio", recording, RIG)
    data = bytearray((trio / where).read_bytes())
    lines, header = _rows(trio / where)
    line = header + 1 + 300  # 0-based index of the line damaged
    start = sum(len(x) + 1 for x in lines[:line])
    data[start + 2:start + 2 + 64] = b"\0" * 64  # a block of zeros from a damaged copy
    (trio / where).write_bytes(bytes(data))
    code, said = ingest(one_log_manifest(tmp_path, "trio"), tmp_path / "ds", capsys)
    assert code == 1, said
    assert f"{trio / where}: line {line + 1} holds a NUL byte: binary data, not CSV text" in said


def test_a_manifest_over_the_size_limit_is_refused_unread(tmp_path: Path) -> None:
    manifest = tmp_path / "campaign.toml"
    manifest.write_text('[campaign]\nname = "big"\n' + "# padding\n" * 500_000)
    with pytest.raises(ManifestError, match=r"\d+ bytes, over the limit of 4194304"):
        load_manifest(manifest)


def test_windows_line_ends_read_as_line_ends(tmp_path: Path) -> None:
    (tmp_path / "log").mkdir()
    manifest = one_log_manifest(tmp_path, "log")
    manifest.write_bytes(b"\xef\xbb\xbf" + manifest.read_bytes().replace(b"\n", b"\r\n"))
    loaded = load_manifest(manifest)
    assert loaded.logs[0].line == 5


@pytest.mark.parametrize(("grid", "said"), [
    ("eta=0:2:1000000000", "count 1000000000 is over the limit of 10000 values per parameter"),
    ("eta=0:2:1000,cmax=5:8:1000,c0=0:0.1:10", "10000000 designs, over the limit of 1000000"),
])
def test_a_sweep_grid_too_large_is_refused_before_any_work(
    tmp_path: Path, grid: str, said: str, capsys: pytest.CaptureFixture[str],
) -> None:
    code = cli.main(["sweep", "--grid", grid, "--model", "paper", "--collisions", "2",
                     "--out", str(tmp_path / "sweep"), "--quiet"])
    assert code == 2
    assert said in capsys.readouterr().err
    assert not (tmp_path / "sweep").exists()
