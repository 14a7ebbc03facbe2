"""File channels of docs/logs.md Form 4: a signal read from an NI TDMS file or a free-form CSV.

TDMS (through npTDMS): ``group`` (optional when the file has one group) and ``channel`` name the
load cell's channel (``position_column``, ``velocity_column``, ``effort_column`` name a joint's
channels); sample times come from ``time_column`` (a channel of the same group, in
``time_unit``) or from the channel's waveform properties, ``wf_start_time + wf_start_offset +
k·wf_increment``. A ``wf_start_time`` at LabVIEW's epoch (1904-01-01 00:00:00 UTC, what DAQ
software writes when it has no start time) means "no start time": the times then count from the
file's first sample, which only an own clock (its offset estimated from the signals) can place.

CSV: ``delimiter`` (default ``,``), ``#`` comment lines, a header row whose names (spaces around
them ignored) include ``time_column`` (in ``time_unit``, default seconds) and the value columns.
Extra columns are ignored.

Every problem names the file, the key, what was found (groups, channels, columns) and the remedy.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
from nptdms import TdmsFile

from rigtwin.pipeline.ingest.base import LogRefusedError, RawLog, ReadContext
from rigtwin.pipeline.ingest.channels import SignalData, assemble
from rigtwin.pipeline.ingest.csvtrio import (
    locate_bad_row,
    nul_problem,
    shown_columns,
    without_comments,
)
from rigtwin.pipeline.storage.manifest import Channel

__all__ = ["NS_PER_TIME_UNIT", "FilesReader", "file_roles", "read_file_signal", "tdms_start_ns"]

NS_PER_TIME_UNIT: Mapping[str, float] = {"s": 1e9, "ms": 1e6, "us": 1e3, "ns": 1.0}
_LABVIEW_EPOCH = np.datetime64("1904-01-01T00:00:00", "ns")
_UNIX_EPOCH = np.datetime64("1970-01-01T00:00:00", "ns")


def file_roles(channel: Channel) -> dict[str, str]:
    """Role → column (CSV) or TDMS channel name, for the signal of ``channel``."""
    if channel.signal == "load_cell":
        name = channel.get("channel") or channel.get("column")
        return {"force": str(name)}
    return {role: str(channel.get(f"{role}_column")) for role in ("position", "velocity",
                                                                  "effort")
            if channel.get(f"{role}_column")}


def tdms_start_ns(value: Any) -> int | None:
    """A ``wf_start_time`` as Unix nanoseconds; ``None`` at LabVIEW's epoch (no start time)."""
    stamp = np.datetime64(value, "ns")
    if stamp <= _LABVIEW_EPOCH:
        return None
    return int(np.asarray(stamp - _UNIX_EPOCH).astype(np.int64))


def read_file_signal(folder: Path, channel: Channel, where: str) -> tuple[SignalData | None,
                                                                         list[str], Path]:
    """Read the signal of a file channel (path relative to ``folder``)."""
    path = folder / str(channel.get("file"))
    key = f"{channel.origin} file = {channel.get('file')!r}"
    if not path.is_file():
        return None, [f"{path}: no such file ({key}, relative to the log's folder "
                      f"{folder}); fix file"], path
    if path.suffix.lower() == ".tdms":
        data, problems = _read_tdms(path, channel)
    else:
        data, problems = _read_csv(path, channel)
    return data, problems, path


def _read_tdms(path: Path, channel: Channel) -> tuple[SignalData | None, list[str]]:
    origin = channel.origin
    try:
        tdms = TdmsFile.open(path)
    except Exception as err:  # npTDMS raises plain ValueErrors and the like on damage
        # npTDMS's message quotes the file's first bytes: its kind only is shown
        return None, [f"{path}: not a readable TDMS file ({type(err).__name__}); re-export it "
                      "from the DAQ software"]
    with tdms:
        groups = [g.name for g in tdms.groups()]
        group_name = channel.get("group")
        if group_name is None:
            if len(groups) != 1:
                return None, [f"{path}: {origin} gives no group and the file has {len(groups)}"
                              f": {', '.join(map(repr, groups)) or 'none'}; add group = "
                              "\"...\""]
            group_name = groups[0]
        if group_name not in groups:
            return None, [f"{path}: {origin} group = {group_name!r} is not in the file; its "
                          f"groups: {', '.join(map(repr, groups)) or 'none'}; fix group"]
        group = tdms[group_name]
        names = [c.name for c in group.channels()]
        roles = file_roles(channel)
        wanted = dict(roles)
        time_name = channel.get("time_column")
        if time_name:
            wanted["time"] = str(time_name)
        problems = [f"{path}: {origin} {_key_of(channel, role)} = {name!r} is not a channel of "
                    f"group {group_name!r}; its channels: {', '.join(map(repr, names))}; fix "
                    f"{_key_of(channel, role)}"
                    for role, name in wanted.items() if name not in names]
        if problems:
            return None, problems
        values = {role: np.asarray(group[name][:], dtype=np.float64)
                  for role, name in roles.items()}
        first = group[roles[next(iter(roles))]]
        n = len(next(iter(values.values())))
        if any(len(v) != n for v in values.values()):
            return None, [f"{path}: the channels {sorted(roles.values())} of group "
                          f"{group_name!r} differ in length; export them together"]
        absolute = True
        stamps = np.asarray(group[str(time_name)][:]) if time_name else None
        if stamps is not None and np.issubdtype(stamps.dtype, np.datetime64):
            # a channel of time stamps (TDMS TimeStamp): absolute times, whatever time_unit
            t_ns = (stamps.astype("datetime64[ns]") - _UNIX_EPOCH).astype(np.int64)
            timing = f"time channel {time_name!r} (TDMS time stamps)"
        elif time_name:
            scale = NS_PER_TIME_UNIT[str(channel.get("time_unit", "s"))]
            t_ns = np.round(np.asarray(stamps, dtype=np.float64) * scale).astype(np.int64)
            timing = f"time channel {time_name!r} [{channel.get('time_unit', 's')}]"
        else:
            props = first.properties
            if "wf_increment" not in props:
                return None, [f"{path}: channel {first.name!r} has no wf_increment (not a "
                              "waveform) and no time_column is given; add time_column = "
                              "\"...\" (its time channel)"]
            increment = float(props["wf_increment"])
            start = tdms_start_ns(props["wf_start_time"]) if "wf_start_time" in props else None
            absolute = start is not None
            offset_s = float(props.get("wf_start_offset", 0.0))
            t_ns = (start or 0) + np.round((offset_s + np.arange(n) * increment) * 1e9
                                           ).astype(np.int64)
            timing = (f"waveform: wf_increment {increment:g} s, wf_start_time "
                      + ("1904 epoch (no start time)" if start is None else str(
                          props["wf_start_time"])))
    if len(t_ns) != n:
        return None, [f"{path}: time channel {time_name!r} has {len(t_ns)} samples, the data "
                      f"{n}; export them together"]
    mapping = {"source": str(path.name), "type": "TDMS", "group": group_name,
               "fields": dict(roles), "timing": timing, "field": roles.get("force")}
    data = SignalData(signal=channel.signal, source=f"{path} [{group_name}]", t_ns=t_ns,
                      values=values, index=None, where="sample",
                      clock=_clock(channel), absolute=absolute, mapping=mapping)
    return data, []


def _key_of(channel: Channel, role: str) -> str:
    if role == "time":
        return "time_column"
    if channel.signal == "load_cell":
        return "channel" if channel.get("channel") else "column"
    return f"{role}_column"


def _clock(channel: Channel) -> str:
    default = "own" if channel.signal == "load_cell" else "shared"
    return str(channel.get("clock", default))


def _read_csv(path: Path, channel: Channel) -> tuple[SignalData | None, list[str]]:
    origin = channel.origin
    delimiter = str(channel.get("delimiter", ","))
    data, numbers = without_comments(path)
    if not numbers:
        return None, [f"{path}: empty file (no header row); re-export it from the logger"]
    nul = nul_problem(data, numbers, str(path))
    if nul is not None:
        return None, [nul]
    first_line = data.split(b"\n", 1)[0].decode("utf-8", "replace").rstrip("\r")
    header = [h.strip() for h in next(csv.reader([first_line], delimiter=delimiter))]
    roles = file_roles(channel)
    wanted = {**roles, "time": str(channel.get("time_column"))}
    problems = [f"{path}: {origin} {_key_of(channel, role)} = {name!r} is not a column of the "
                f"file (delimiter {delimiter!r}); its columns: {shown_columns(header)}; "
                f"fix {_key_of(channel, role)}" + (" or delimiter" if len(header) == 1 else "")
                for role, name in wanted.items() if name not in header]
    if problems:
        return None, problems
    types = {name: pa.float64() for name in wanted.values()}
    try:
        table = pacsv.read_csv(
            io.BytesIO(data),
            read_options=pacsv.ReadOptions(column_names=header, skip_rows=1),
            parse_options=pacsv.ParseOptions(delimiter=delimiter),
            convert_options=pacsv.ConvertOptions(column_types=types,
                                                 include_columns=list(types)))
    except (pa.ArrowInvalid, pa.ArrowException):
        return None, [locate_bad_row(data, numbers, dict(types), str(path), delimiter)]
    if table.num_rows == 0:
        return None, [f"{path}: no data rows; re-export it from the logger"]
    lines = np.asarray(numbers[1:], dtype=np.int64)
    for name in types:
        column = table.column(name)
        if column.null_count:
            k = int(np.flatnonzero(column.is_null().to_numpy(zero_copy_only=False))[0])
            return None, [f"{path}: line {lines[k]}, column {name!r} is empty; fix or remove "
                          "that row"]
    values = {role: table.column(name).to_numpy() for role, name in roles.items()}
    integer = "position" in roles and bool(np.all(np.mod(values["position"], 1.0) == 0.0))
    unit = str(channel.get("time_unit", "s"))
    t_ns = np.round(table.column(wanted["time"]).to_numpy() * NS_PER_TIME_UNIT[unit]
                    ).astype(np.int64)
    mapping = {"source": str(path.name), "type": "CSV", "fields": dict(roles),
               "timing": f"column {wanted['time']!r} [{unit}]", "delimiter": delimiter,
               "field": roles.get("force")}
    return SignalData(signal=channel.signal, source=str(path), t_ns=t_ns, values=values,
                      index=lines, where="line", clock=_clock(channel), absolute=True,
                      integer_counter=integer, mapping=mapping), []


_TRIO_PRESETS: Mapping[str, Mapping[str, Any]] = {
    "robot": {"file": "robot.csv", "time_column": "time_s", "position_column": "position_qc",
              "velocity_column": "velocity_rpm", "effort_column": "current_ma",
              "position_unit": "qc", "velocity_unit": "rpm", "effort_unit": "mA"},
    "load_cell": {"file": "load_cell.csv", "time_column": "time_s", "column": "force_n",
                  "clock": "own"},
}


def _trio_channel(signal: str) -> Channel:
    """Form 3's file of ``signal`` as a file channel (a folder log that maps only some signals
    reads the others from their Form 3 files)."""
    preset = dict(_TRIO_PRESETS["load_cell" if signal == "load_cell" else "robot"])
    if signal == "environment":
        preset["file"] = "environment.csv"
    return Channel(signal=signal, settings=preset, origin=f"default ({preset['file']}, "
                   "docs/logs.md Form 3)")


class FilesReader:
    """A folder log whose signals are files named by their channels (TDMS, free-form CSV),
    each signal without a file channel read from its Form 3 file."""

    form = "files"

    def detect(self, path: Path) -> bool:
        return path.is_dir() and not (path / "metadata.yaml").exists()

    def files(self, path: Path) -> tuple[Path, ...]:
        return tuple(sorted(p for p in path.iterdir() if p.is_file()))

    def read(self, path: Path, ctx: ReadContext) -> RawLog:
        problems: list[str] = []
        signals: dict[str, SignalData] = {}
        channels: dict[str, Channel] = {}
        for signal in ("robot", "environment", "load_cell"):
            channel = ctx.channels.get(signal)
            if channel is None or not channel.is_file:
                channel = _trio_channel(signal)
            channels[signal] = channel
            data, found, _ = read_file_signal(path, channel, str(path))
            problems += found
            if data is not None:
                data.mapping["origin"] = channel.origin
                signals[signal] = data
        if problems:
            raise LogRefusedError(str(path), problems)
        return assemble(signals, channels, ctx.rig, form=self.form, files=self.files(path),
                        notes={}, where=str(path), onset_force_n=ctx.onset_force_n)
