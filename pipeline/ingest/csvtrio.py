"""Reader of the CSV trio of docs/logs.md Form 3 (``robot.csv``, ``environment.csv``,
``load_cell.csv``), written by the PC logger polling the EPOS and by the DAQ.

Conversions to the pinion (docs/logs.md): ``θ = qc·2π/(4·counts_per_turn·gear_ratio)`` after the
int32 counter is unwrapped exactly; ``θ̇ = rpm·(2π/60)/gear_ratio``; torque ``=
mA/1000·kt·gear_ratio``. The robot's zero is its first sample; the environment's zero is
``environment_contact_qc``. The load cell keeps its own (DAQ) clock here: its offset to the PC clock
is estimated later from the signals (``rigtwin.pipeline.ingest.clock``). An empty force field is
*missing*; ``nan`` is a NaN reading. A UTF-8 byte-order mark is accepted; a last row the file
does not end (cut off mid-row) is dropped and recorded in the notes (``truncated_last_row``, file
→ line), which the ingest flags ``truncated``.
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.csv as pacsv

from rigtwin.pipeline.ingest.base import (
    JointSamples,
    LogRefusedError,
    RawLog,
    ReadContext,
    WrenchSamples,
)
from rigtwin.pipeline.ingest.convert import INT32_MAX, INT32_MIN, unwrap_int32, wrap_difference
from rigtwin.twin.params import MotorParams

__all__ = ["CsvTrioReader", "locate_bad_row", "nul_problem", "shown_value", "without_comments"]

FILES = ("robot.csv", "environment.csv", "load_cell.csv")
_JOINT_COLUMNS = {"time_s": pa.float64(), "position_qc": pa.int64(),
                  "velocity_rpm": pa.float64(), "current_ma": pa.float64()}
_FORCE_COLUMNS = {"time_s": pa.float64(), "force_n": pa.float64()}
_UNITS = {"time_s": "seconds", "position_qc": "quadrature counts", "velocity_rpm": "rpm",
          "current_ma": "mA", "force_n": "newtons"}


_WHITESPACE = np.frombuffer(b" \t\n\r\x0b\x0c", dtype=np.uint8)


_BLOCK_BYTES = 1 << 22
"""The CSV reader looks for comment lines this many bytes at a time (cache-sized arrays)."""


def without_comments(path: Path, block_bytes: int = _BLOCK_BYTES) -> tuple[bytes, list[int]]:
    """:func:`kept_text` with the line numbers as a list."""
    data, numbers = kept_text(path, block_bytes)
    return data, numbers.tolist()


def kept_text(path: Path, block_bytes: int = _BLOCK_BYTES,
              ) -> tuple[bytes, npt.NDArray[np.int64]]:
    """The file without ``#`` comment lines and blank lines, and the 1-based file line of each
    kept line (lines end as ``bytes.splitlines`` ends them: ``\\n``, ``\\r\\n``, ``\\r``).

    A UTF-8 byte-order mark (spreadsheet exports write one) is not part of the first name. The
    file is read ``block_bytes`` at a time (a line cut by a block's end is carried into the
    next), each block's lines found with array operations and the kept ones copied as runs: time
    linear in the file's size (a Python object per line made hour-long logs slow beyond
    proportion; so does a list of their numbers, which is why they are an array here)."""
    kept: list[bytes] = []
    numbers: list[npt.NDArray[np.int64]] = []
    lines = 0
    carry = b""
    with open(path, "rb") as handle:
        block = handle.read(max(block_bytes, 3))
        last = not block
        block = block.removeprefix(b"\xef\xbb\xbf")
        while True:
            data = carry + block
            if last:
                cut = len(data)
            else:  # up to the last line end; a final \r may be half of a \r\n
                body = data[:-1] if data.endswith(b"\r") else data
                cut = max(body.rfind(b"\n"), body.rfind(b"\r")) + 1
            if cut > 0:
                part, found, count = _kept_lines(data[:cut])
                kept.append(part)
                numbers.append(found + lines)
                lines += count
            carry = data[cut:]
            if last:
                return b"".join(kept), np.concatenate([np.zeros(0, np.int64), *numbers])
            block = handle.read(max(block_bytes, 3))
            last = not block


def _kept_lines(data: bytes) -> tuple[bytes, npt.NDArray[np.int64], int]:
    """The kept lines of whole lines ``data`` (see :func:`without_comments`), their 1-based
    numbers within it, and how many lines it holds."""
    raw = np.frombuffer(data, dtype=np.uint8)
    newline, cr = raw == 0x0A, raw == 0x0D
    lone_cr = cr & ~np.r_[newline[1:], False]
    ends = np.flatnonzero(newline | lone_cr) + 1
    if not len(ends) or ends[-1] != len(raw):
        ends = np.r_[ends, len(raw)]
    starts = np.r_[0, ends[:-1]]
    lead = raw[starts]
    indented = np.isin(lead, _WHITESPACE)
    keep = ~indented & (lead != ord("#"))
    for k in np.flatnonzero(indented):
        line = data[starts[k]:ends[k]]
        keep[k] = bool(line.strip()) and not line.lstrip().startswith(b"#")
    edges = np.flatnonzero(np.diff(np.r_[False, keep, False]))
    runs = zip(starts[edges[0::2]].tolist(), ends[edges[1::2] - 1].tolist(), strict=True)
    part = data if keep.all() else b"".join(data[a:b] for a, b in runs)
    return part, (np.flatnonzero(keep) + 1).astype(np.int64), len(starts)


def without_truncated_tail(data: bytes, numbers: npt.NDArray[np.int64],
                           ) -> tuple[bytes, npt.NDArray[np.int64], int | None]:
    """Drop a last data row the file does not end (no line break after it: the export was cut
    off mid-row, so its last field may be cut short too); returns its file line, or ``None``."""
    if len(numbers) < 2 or data.endswith((b"\n", b"\r")):
        return data, numbers, None
    return data[:data.rfind(b"\n") + 1], numbers[:-1], int(numbers[-1])


def locate_bad_row(data: bytes, numbers: Sequence[int] | npt.NDArray[np.int64],
                   columns: dict[str, Any], name: str, delimiter: str = ",") -> str:
    """Find the first row that pyarrow refused, for a message naming its line."""
    reader = csv.reader(io.StringIO(data.decode("utf-8", "replace")), delimiter=delimiter)
    header = [h.strip() for h in next(reader)]
    wanted = {c: header.index(c) for c in columns}
    for k, row in enumerate(reader, start=1):
        line = int(numbers[k]) if k < len(numbers) else int(numbers[-1]) + 1
        if len(row) != len(header):
            return (f"{name}: line {line} has {len(row)} fields, the header {len(header)}; the "
                    "file is truncated or damaged there: re-export it from the logger")
        for column, j in wanted.items():
            text = row[j].strip()
            if column == "force_n" and text == "":
                continue
            try:
                if columns[column] == pa.int64():
                    int(text)
                else:
                    float(text)
            except ValueError:
                return (f"{name}: line {line}, column {column!r}: {shown_value(text)} is not "
                        f"{'an integer' if columns[column] == pa.int64() else 'a number'}; "
                        "fix or remove that row")
    return f"{name}: unreadable CSV; re-export it from the logger"


_COLUMN_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_ .()\[\]/-]{0,63}")
_NUMBER_LIKE = re.compile(r"[0-9A-Za-z+\-.,_ ]{0,24}")


def shown_value(text: str) -> str:
    """A field for an error message: itself when it looks like a mistyped number (``1,5``,
    ``12a``), else only its length (an error must not echo a file's content)."""
    if _NUMBER_LIKE.fullmatch(text):
        return repr(text)
    return f"a field of {len(text)} characters"


def nul_problem(data: bytes, numbers: Sequence[int] | npt.NDArray[np.int64],
                name: str) -> str | None:
    """The refusal of a CSV holding NUL bytes (binary data: a damaged copy, or not a CSV log),
    naming the first line that holds one; ``None`` when there is none."""
    at = data.find(b"\0")
    if at < 0:
        return None
    k = data.count(b"\n", 0, at)
    line = int(numbers[k]) if k < len(numbers) else int(numbers[-1]) if len(numbers) else 1
    return (f"{name}: line {line} holds a NUL byte: binary data, not CSV text (a damaged copy, "
            "or not a CSV log); re-copy the file from the logger PC or re-export it")


def shown_columns(header: list[str]) -> str:
    """The header's column names for an error message, or a description of them when they do
    not look like column names: an error must not echo a file's content (the "CSV" may be a
    link to some other file)."""
    if header and all(_COLUMN_NAME.fullmatch(h) for h in header):
        return ", ".join(map(repr, header))
    return f"{len(header)} field(s) that do not look like column names (is this a CSV log?)"


def _read_table(path: Path, columns: dict[str, Any], problems: list[str],
                truncated: dict[str, int]) -> tuple[pa.Table, np.ndarray] | None:
    name = str(path)
    if not path.is_file():
        problems.append(f"{name}: file missing; a CSV trio needs {', '.join(FILES)}")
        return None
    data, numbers = kept_text(path)
    if not len(numbers):
        problems.append(f"{name}: empty file (no header row); re-export it from the logger")
        return None
    nul = nul_problem(data, numbers, name)
    if nul is not None:
        problems.append(nul)
        return None
    data, numbers, cut = without_truncated_tail(data, numbers)
    if cut is not None:
        truncated[path.name] = cut
    first_line = data.split(b"\n", 1)[0].decode("utf-8", "replace")
    # Form 3 is comma-separated; a logger set to ';' or tabs (and no commas) is read as it is
    delimiter = next((d for d in (";", "\t") if d in first_line and "," not in first_line),
                     ",")
    # quoted names (R's write.csv, pandas QUOTE_ALL) are the same names
    header = [h.strip() for h in next(csv.reader([first_line], delimiter=delimiter))]
    bad = False
    for column in columns:
        if column in header:
            continue
        base = column.rsplit("_", 1)[0]
        other = [h for h in header if h.startswith(base + "_") or h == base]
        if other:
            problems.append(f"{name}: column {other[0]!r} does not have the units of docs/logs.md: "
                            f"expected {column!r} ({_UNITS[column]}); convert the column and "
                            f"name it {column!r}")
        else:
            problems.append(f"{name}: column {column!r} missing; the header has "
                            f"{shown_columns(header)}; "
                            "docs/logs.md Form 3 lists the columns")
        bad = True
    if bad:
        return None
    try:
        table = pacsv.read_csv(
            io.BytesIO(data),
            # the stripped names the check above accepted, not the raw header text
            read_options=pacsv.ReadOptions(column_names=header, skip_rows=1),
            parse_options=pacsv.ParseOptions(delimiter=delimiter),
            convert_options=pacsv.ConvertOptions(column_types=columns,
                                                 include_columns=list(columns),
                                                 null_values=[""], strings_can_be_null=False))
    except (pa.ArrowInvalid, pa.ArrowException):
        problems.append(locate_bad_row(data, numbers, columns, name, delimiter))
        return None
    if table.num_rows == 0:
        problems.append(f"{name}: no data rows; re-export it from the logger")
        return None
    for column in columns:
        if column != "force_n" and table.column(column).null_count:
            k = int(np.flatnonzero(table.column(column).is_null().to_numpy(
                zero_copy_only=False))[0])
            problems.append(f"{name}: line {int(numbers[k + 1])}, column {column!r} is empty; "
                            "fix or remove that row")
            return None
    return table, numbers[1:]


def _joint(path: Path, motor: MotorParams, environment: bool, problems: list[str],
           truncated: dict[str, int]) -> tuple[JointSamples, float] | None:
    got = _read_table(path, _JOINT_COLUMNS, problems, truncated)
    if got is None:
        return None
    table, lines = got
    t = table.column("time_s").to_numpy()
    qc = table.column("position_qc").to_numpy().astype(np.int64)
    outside = (qc < INT32_MIN) | (qc > INT32_MAX)
    if outside.any():
        k = int(np.argmax(outside))
        problems.append(f"{path}: line {lines[k]}, position_qc = {qc[k]} is outside the int32 "
                        "range of the EPOS counter; the column is not a raw counter")
        return None
    unwrapped = unwrap_int32(qc)
    if environment:
        zero = int(wrap_difference(qc[0] - motor.environment_contact_qc))
        counts = zero + (unwrapped - unwrapped[0])
    else:
        counts = unwrapped - unwrapped[0]
    theta = np.asarray(motor.qc_to_rad(counts.astype(np.float64)), dtype=np.float64)
    omega = np.asarray(motor.rpm_to_rad_s(table.column("velocity_rpm").to_numpy()), np.float64)
    effort = np.asarray(motor.ma_to_nm(table.column("current_ma").to_numpy()), np.float64)
    wraps = int(np.count_nonzero(np.abs(np.diff(qc)) > 2**31))
    return (JointSamples(source=str(path), t_s=t, theta_rad=theta, omega_rad_s=omega,
                         effort_nm=effort, index=lines, where="line"), float(wraps))


class CsvTrioReader:
    """A folder holding ``robot.csv``, ``environment.csv`` and ``load_cell.csv``."""

    form = "csv"

    def detect(self, path: Path) -> bool:
        return path.is_dir() and any((path / f).is_file() for f in FILES)

    def files(self, path: Path) -> tuple[Path, ...]:
        return tuple(path / f for f in FILES if (path / f).is_file())

    def read(self, path: Path, ctx: ReadContext) -> RawLog:
        problems: list[str] = []
        truncated: dict[str, int] = {}
        robot = _joint(path / "robot.csv", ctx.rig.robot_motor, False, problems, truncated)
        env = _joint(path / "environment.csv", ctx.rig.environment_motor, True, problems,
                     truncated)
        force = _read_table(path / "load_cell.csv", _FORCE_COLUMNS, problems, truncated)
        if problems or robot is None or env is None or force is None:
            raise LogRefusedError(str(path), problems)
        ref = float(robot[0].t_s[0])
        table, lines = force
        t_daq = table.column("time_s").to_numpy()
        daq_ref = float(t_daq[0])
        column = table.column("force_n")
        missing = column.is_null().to_numpy(zero_copy_only=False)
        values = column.fill_null(np.nan).to_numpy()
        samples = {}
        for name, (joint, _wraps) in (("robot", robot), ("environment", env)):
            samples[name] = JointSamples(source=joint.source, t_s=joint.t_s - ref,
                                         theta_rad=joint.theta_rad, omega_rad_s=joint.omega_rad_s,
                                         effort_nm=joint.effort_nm, index=joint.index,
                                         where="line")
        load_cell = WrenchSamples(source=str(path / "load_cell.csv"), t_s=t_daq - daq_ref,
                                  force_n=np.asarray(values, dtype=np.float64),
                                  missing=np.asarray(missing, dtype=bool), index=lines,
                                  where="line")
        notes = {"pc_clock_reference_s": ref, "daq_clock_reference_s": daq_ref,
                 "counter_wraps": {"robot": int(robot[1]), "environment": int(env[1])}}
        if truncated:
            notes["truncated_last_row"] = truncated
        return RawLog(form="csv", robot=samples["robot"], environment=samples["environment"],
                      load_cell=load_cell, files=self.files(path), force_clock="own",
                      notes=notes)
