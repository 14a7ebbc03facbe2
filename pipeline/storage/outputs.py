"""Output folders rigtwin owns: what a command may write into, and its one swap of them.

Every command that writes a folder (``--out DIR`` of ``report``, ``identify``, ``replay``,
``sweep``, ``calibrate`` and ``demo``) writes only into a folder that is

- new (it does not exist yet),
- empty, or
- marked as that command's own output: a file :data:`MARKER_NAME` in it, JSON naming the
  command and the software version that wrote it (``{"command": "report", ...}``).

Anything else is refused before anything is written (:class:`~rigtwin.pipeline.errors.OutputError`,
naming the folder and the remedy): a file, a Parquet dataset, a folder holding one of the
command's inputs, a folder of other files, another command's output. So ``--out`` pointed at
the folder holding the datasets, at a dataset or at ``.`` deletes nothing.

Within its own folder a command replaces its outputs whole (:func:`owned_output`): everything is
written into a new folder beside the old one, which is then swapped in by one rename
(:func:`rigtwin.pipeline.storage.atomic.replaced_folder`); the old folder, and with it every
file of the previous run (figures of an earlier fit, result chunks of an earlier grid), is then
deleted. A reader, or a command killed at any point, sees the old outputs or the new ones, never
a mix of the two.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from rigtwin.pipeline import __version__
from rigtwin.pipeline.errors import OutputError
from rigtwin.pipeline.storage.atomic import make_folder, replaced_folder, write_json

__all__ = [
    "MARKER_NAME",
    "WORK_NAME",
    "check_output",
    "check_output_file",
    "claim_work_folder",
    "is_dataset",
    "owned_output",
    "read_marker",
]

MARKER_NAME = ".rigtwin-output"
"""The file marking a folder as a command's output (module docstring)."""

WORK_NAME = ".rigtwin-work"
"""A command's hidden folder, inside its own output folder, for work that must survive an
interruption before the outputs are swapped in (the sweep's and the calibration's result chunks
of a run not finished yet)."""

_DATASET_SIGNS = (".rigtwin.lock", ".rigtwin-tmp")


def is_dataset(folder: Path) -> bool:
    """Whether ``folder`` looks like a Parquet dataset of rigtwin (its lock or temporary folder,
    or a ``source=…`` partition)."""
    folder = Path(folder)
    if any((folder / sign).exists() for sign in _DATASET_SIGNS):
        return True
    return any(child.name.startswith("source=") and child.is_dir()
               for child in folder.iterdir())


def read_marker(folder: Path) -> dict[str, Any] | None:
    """The marker of ``folder`` (module docstring), or ``None`` where it has none or it is not
    rigtwin's (not a JSON object naming a command)."""
    path = Path(folder) / MARKER_NAME
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("command"), str):
        return None
    return doc


def _remedy(command: str) -> str:
    return (f"give --out a new or empty folder, or one an earlier rigtwin {command} wrote "
            "(rigtwin replaces its output folders whole, so it writes nowhere else)")


def check_output(out: Path, command: str, *, inputs: Sequence[Path] = ()
                 ) -> dict[str, Any] | None:
    """Check that ``command`` may write ``out`` (module docstring); return the folder's marker
    when it is an earlier output of ``command`` (``None`` for a new or empty folder).

    ``inputs`` are the files and folders the command reads: ``out`` may not hold any of them.
    Raises :class:`OutputError` naming the folder and the remedy.
    """
    out = Path(out)
    real = Path(os.path.realpath(out))
    for item in inputs:
        there = Path(os.path.realpath(item))
        if there == real or real in there.parents:
            raise OutputError(f"{out}: holds the input {item}, which replacing the folder would "
                              f"delete; {_remedy(command)}")
    if not real.exists():
        if out.is_symlink():
            raise OutputError(f"{out}: a link to nothing; {_remedy(command)}")
        return None
    if not real.is_dir():
        raise OutputError(f"{out}: is a file, not a folder; {_remedy(command)}")
    try:
        if is_dataset(real):
            raise OutputError(f"{out}: is a Parquet dataset (of rigtwin ingest or simulate), "
                              f"not an output folder; {_remedy(command)}")
        entries = [p.name for p in real.iterdir() if p.name not in (MARKER_NAME, WORK_NAME)]
    except PermissionError as err:
        raise OutputError(f"{out}: cannot be read (permission denied); make it readable and "
                          f"writable by this user, or {_remedy(command)}") from err
    marker = read_marker(real)
    if marker is not None:
        if marker["command"] != command:
            raise OutputError(f"{out}: holds the output of rigtwin {marker['command']}, not of "
                              f"rigtwin {command}; {_remedy(command)}")
        return marker
    if (real / MARKER_NAME).exists():
        raise OutputError(f"{out}: its {MARKER_NAME} is not rigtwin's (not a JSON object "
                          f"naming a command); {_remedy(command)}")
    if entries:
        shown = ", ".join(sorted(entries)[:5]) + (", …" if len(entries) > 5 else "")
        raise OutputError(f"{out}: not empty ({shown}) and not an output folder of rigtwin "
                          f"{command} (no {MARKER_NAME} file); {_remedy(command)}")
    return None


def check_output_file(out: Path, what: str) -> Path:
    """Check that ``out`` can be written as the file ``what`` (``rigtwin plan --out FILE``): not
    a folder. Raises :class:`OutputError` naming it and the remedy."""
    out = Path(out)
    if out.is_dir():
        raise OutputError(f"{out}: is a folder; --out names the {what} file to write, e.g. "
                          f"{out / 'plan.toml'}")
    return out


def marker_document(command: str, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The marker's JSON: the command, the version and time, and ``extra``."""
    created = _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()
    return {"command": command, "software_version": __version__, "created_utc": created,
            **(extra or {})}


def write_marker(folder: Path, command: str, extra: Mapping[str, Any] | None = None) -> None:
    """Mark ``folder`` as ``command``'s own output (module docstring)."""
    write_json(Path(folder) / MARKER_NAME, marker_document(command, extra), sort_keys=True)


def claim_work_folder(out: Path, command: str, *, plan: str | None = None,
                      replace: bool = False, describe: str = "",
                      inputs: Sequence[Path] = ()) -> None:
    """Check ``out`` for a command that works inside it before its outputs are swapped in (the
    sweep's and the calibration's chunks, :data:`WORK_NAME`), make it and mark it.

    ``plan`` names what the run computes (the sweep's chunk keys): a folder whose marker names
    another plan holds results this run would replace, refused unless ``replace``
    (``--replace``); the same plan is a resumed or repeated run.
    """
    out = Path(out)
    marker = check_output(out, command, inputs=inputs)
    earlier = None if marker is None else marker.get("plan")
    if plan is not None and earlier is not None and earlier != plan and not replace:
        settings = marker.get("settings") if marker is not None else None
        raise OutputError(
            f"{out}: holds the results of an earlier rigtwin {command} with other settings"
            + (f" ({settings})" if settings else "")
            + (f"; this run ({describe})" if describe else "; this run")
            + " would replace them: add --replace to replace them, or give another --out "
            "(a run with the earlier settings resumes or repeats it)")
    make_folder(out)
    if marker is None:  # marks a new or empty folder as ours while the run works in it
        write_marker(out, command)


@contextlib.contextmanager
def owned_output(out: Path, command: str, *, inputs: Sequence[Path] = (),
                 marker: Mapping[str, Any] | None = None, checked: bool = False
                 ) -> Iterator[Path]:
    """Yield a new folder to write ``command``'s outputs into; on success it replaces ``out``
    whole, marked as ``command``'s (module docstring). ``out`` is checked first
    (:func:`check_output`; ``checked`` when the caller did, before its work began); ``marker``
    adds to the marker's JSON. On failure nothing of ``out`` changes."""
    out = Path(out)
    if not checked:
        check_output(out, command, inputs=inputs)
    target = Path(os.path.realpath(out)) if out.is_symlink() else out
    with replaced_folder(target) as stage:
        write_marker(stage, command, marker)
        yield stage
