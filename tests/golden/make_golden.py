"""Digests of what every command writes for the shipped campaign: ``tests/golden/outputs.json``.

Run from the repository (any checkout, any version of the code that has the ``rigtwin``
command)::

    python tests/golden/make_golden.py                  # rewrites tests/golden/outputs.json
    python tests/golden/make_golden.py --check          # compares with it instead (exit 1)
    python tests/golden/make_golden.py --rigtwin PATH   # a given rigtwin executable

It copies ``data/campaign`` into a scratch folder and runs, there, through the command line only:
``rigtwin ingest`` of the campaign, ``rigtwin report`` (tables; no figures) and ``rigtwin plan``
of that dataset, ``rigtwin replay`` of one log, a bounded ``rigtwin identify`` (one parameter, one
log, at most four evaluations, one worker), ``rigtwin simulate`` of the paper model and of the
PyBullet twin (two collisions per condition), and a four-design ``rigtwin sweep`` of the paper
model. Nothing here imports the package under test, so the same script measures the code before
and after a restructuring: the executable is ``--rigtwin``, else ``rigtwin`` on ``PATH``, else the
one beside this Python.

What is compared is the data, read back: every Parquet table's schema, schema metadata and each
column's values (bit for bit), every CSV's cells, every JSON's and TOML's values (floats exactly,
by ``repr``). Figures, HTML pages and printed summaries are only listed, not compared. Normalised,
because they vary legitimately: the software version (``software_version``), wall times
(``seconds``), timestamps (ISO 8601 text), the scratch folder's absolute path, the library
versions pandas stamps into its Parquet metadata, and the sweep's code fingerprint (a hash of the
source files, so any edit changes it) together with the chunk keys and file names derived from
it. Numbers are never normalised.

Flags that were renamed (old spellings kept as deprecated aliases) are spelled as the command's
``--help`` offers them, the new name first, so one script drives both versions.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

REPOSITORY = Path(__file__).resolve().parents[2]
CAMPAIGN = REPOSITORY / "data" / "campaign"
GOLDEN = Path(__file__).resolve().with_name("outputs.json")
FORMAT = 1
"""Version of this file's layout (bumped when the digests are computed differently)."""

# Keys whose values vary from run to run or from build to build, not with the behaviour.
VOLATILE_KEYS: Mapping[str, str] = {
    "software_version": "<software version>",
    "seconds": "<wall time>",
}
# Key paths (suffixes) whose values are hashes of the source code, not of the data.
VOLATILE_PATHS: Mapping[tuple[str, ...], str] = {
    ("fingerprint", "code"): "<code fingerprint>",
    ("chunk_keys",): "<chunk keys>",
}
# Metadata computed from other metadata that is compared itself (the checksum of rigtwin.log,
# which changes with the software version stored in it); read_log verifies it.
DERIVED_METADATA = frozenset({"rigtwin.log.sha256"})

# The versions pandas writes into its Parquet metadata (``creator``, ``pandas_version``).
VOLATILE_PANDAS_KEYS = frozenset({"creator", "pandas_version"})
TIMESTAMP = re.compile(
    r"\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}:\d{2}(?:\.\d+)?(?:Z|[+-]\d{2}:?\d{2})?")
CHUNK_NAME = re.compile(r"chunk-[0-9a-f]+\.parquet$")
# One BLAS/OpenMP thread: sums do not depend on how many cores the machine has.
THREAD_LIMITS = dict.fromkeys(
    ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"), "1")


@dataclass(frozen=True, kw_only=True)
class Step:
    """One command run: its name (the key in the golden file), arguments and output path."""

    name: str
    argv: tuple[str, ...]
    output: str
    """File or folder the command writes, relative to the scratch folder."""


def digest(value: object) -> str:
    """SHA-256 (16 hex digits) of ``value`` as canonical JSON (floats exactly, by ``repr``)."""
    blob = json.dumps(value, sort_keys=True, ensure_ascii=True, allow_nan=True,
                      separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _bytes_digest(parts: Iterable[bytes]) -> str:
    hasher = hashlib.sha256()
    for part in parts:
        hasher.update(len(part).to_bytes(8, "little"))
        hasher.update(part)
    return hasher.hexdigest()[:16]


class Normaliser:
    """Replaces what varies legitimately (paths, versions, times) in parsed outputs."""

    def __init__(self, work: Path) -> None:
        self._paths = sorted({str(work), str(work.resolve())}, key=len, reverse=True)

    def text(self, value: str) -> str:
        for path in self._paths:
            value = value.replace(path, "<work>")
        return TIMESTAMP.sub("<time>", value)

    def value(self, value: object, path: tuple[str, ...] = ()) -> object:
        """``value`` (parsed JSON/TOML) normalised; ``path`` is the chain of keys above it."""
        for suffix, placeholder in VOLATILE_PATHS.items():
            if path[-len(suffix):] == suffix:
                return placeholder
        if path and path[-1] in VOLATILE_KEYS:
            return VOLATILE_KEYS[path[-1]]
        if isinstance(value, dict):
            return {self.text(str(k)): self.value(v, (*path, str(k))) for k, v in value.items()}
        if isinstance(value, list | tuple):
            return [self.value(v, path) for v in value]
        if isinstance(value, str):
            return self.text(value)
        return value


def _column_digest(column: pa.ChunkedArray) -> str:
    """The values of one column, bit for bit (numbers as their bytes, nulls apart from NaN; the
    two zeros of floating point count as one)."""
    array = column.combine_chunks() if column.num_chunks != 1 else column.chunk(0)
    nulls = np.asarray(array.is_null().to_numpy(zero_copy_only=False), dtype=np.bool_)
    kind = str(array.type)
    if pa.types.is_floating(array.type) or pa.types.is_integer(array.type) \
            or pa.types.is_boolean(array.type):
        values = np.ascontiguousarray(array.to_numpy(zero_copy_only=False))
        if pa.types.is_floating(array.type):
            values = values + 0.0  # −0.0 and +0.0 are the same number (x + 0.0 is +0.0 for both)
        return _bytes_digest([kind.encode(), nulls.tobytes(), values.tobytes()])
    return _bytes_digest([kind.encode(), nulls.tobytes(),
                          json.dumps(array.to_pylist(), default=str).encode()])


def parquet_digest(path: Path, normaliser: Normaliser) -> dict[str, Any]:
    """Schema, schema metadata (JSON values normalised) and per-column digests of a table."""
    table = pq.read_table(path)
    schema = [[f.name, str(f.type), f.nullable,
               {k.decode(): v.decode() for k, v in (f.metadata or {}).items()}]
              for f in table.schema]
    metadata: dict[str, object] = {}
    for raw_key, raw_value in (table.schema.metadata or {}).items():
        key, text = raw_key.decode(), raw_value.decode()
        if key in DERIVED_METADATA:
            continue
        try:
            parsed: object = json.loads(text)
        except ValueError:
            metadata[key] = normaliser.text(text)
            continue
        if key == "pandas" and isinstance(parsed, dict):
            parsed = {k: v for k, v in parsed.items() if k not in VOLATILE_PANDAS_KEYS}
        # the sweep's result files carry the sweep fingerprint itself as metadata
        root = ("fingerprint",) if key == "rigtwin.sweep" else ()
        metadata[key] = normaliser.value(parsed, root)
    return {
        "rows": table.num_rows,
        "schema": digest(schema),
        "metadata": {key: digest(value) for key, value in sorted(metadata.items())},
        "columns": {name: _column_digest(table.column(name)) for name in table.column_names},
    }


def csv_digest(path: Path, normaliser: Normaliser) -> dict[str, Any]:
    """Header, row count and per-column digests of a CSV's cells (text as written)."""
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    header, body = (rows[0], rows[1:]) if rows else ([], [])
    columns = {name: digest([normaliser.text(r[i]) if i < len(r) else None for r in body])
               for i, name in enumerate(header)}
    return {"rows": len(body), "header": digest(header), "columns": columns}


def document_digest(document: object, normaliser: Normaliser) -> dict[str, Any]:
    """Digest of a parsed JSON/TOML document, and of each top-level value for a readable diff."""
    value = normaliser.value(document)
    parts = ({str(k): digest(v) for k, v in value.items()} if isinstance(value, dict) else {})
    return {"all": digest(value), "keys": parts}


def file_digest(path: Path, normaliser: Normaliser) -> dict[str, Any] | None:
    """The digest of one data file, or None for a file that is only listed (figures, pages)."""
    suffix = path.suffix
    if suffix == ".parquet":
        return parquet_digest(path, normaliser)
    if suffix == ".csv":
        return csv_digest(path, normaliser)
    if suffix == ".json":
        return document_digest(json.loads(path.read_text(encoding="utf-8")), normaliser)
    if suffix == ".toml":
        return document_digest(tomllib.loads(path.read_text(encoding="utf-8")), normaliser)
    return None


def output_digests(output: Path, normaliser: Normaliser) -> dict[str, Any]:
    """Every file below ``output`` (or ``output`` itself): listed, and digested if data."""
    files = sorted(p for p in output.rglob("*") if p.is_file()) if output.is_dir() else [output]
    base = output if output.is_dir() else output.parent
    digests: dict[str, Any] = {}
    chunks: list[dict[str, Any]] = []
    for path in files:
        name = path.relative_to(base).as_posix()
        entry = file_digest(path, normaliser)
        if CHUNK_NAME.search(name):
            # a sweep chunk is named by a hash of the code fingerprint: name it by its content
            chunks.append(entry or {})
            continue
        digests[name] = entry
    for i, entry in enumerate(sorted(chunks, key=digest)):
        digests[f"results/chunk-<content {i + 1} of {len(chunks)}>.parquet"] = entry
    return digests


def _help(rigtwin: str, command: str, env: Mapping[str, str]) -> str:
    done = subprocess.run([rigtwin, command, "--help"], capture_output=True, text=True,
                          env=dict(env), check=True)
    return done.stdout


def _flag(help_text: str, *spellings: str) -> str:
    """The first of ``spellings`` the command's help offers (new names first)."""
    for spelling in spellings:
        if re.search(rf"(?<![\w-]){re.escape(spelling)}(?![\w-])", help_text):
            return spelling
    raise SystemExit(f"make_golden: none of {spellings} in the command's --help")


def steps(rigtwin: str, env: Mapping[str, str]) -> tuple[list[Step], list[Step]]:
    """The two independent sequences of commands: the campaign's, and the simulators'."""
    simulate_help = _help(rigtwin, "simulate", env)
    sweep_help = _help(rigtwin, "sweep", env)
    collisions = _flag(simulate_help, "--collisions", "--cycles")
    strikes = _flag(sweep_help, "--collisions", "--strikes")
    campaign = [
        Step(name="ingest", output="dataset", argv=(
            "ingest", "campaign/campaign.toml", "--dataset", "dataset")),
        Step(name="report", output="report", argv=(
            "report", "dataset", "--out", "report", "--no-figures", "--quiet")),
        Step(name="plan", output="plan.toml", argv=("plan", "dataset", "--out", "plan.toml")),
        Step(name="replay", output="replay", argv=(
            "replay", "dataset", "--log", "logs/h_eta0", "--out", "replay")),
        Step(name="identify", output="identify", argv=(
            "identify", "dataset", "--out", "identify", "--params", "kr", "--nuisance", "none",
            "--logs", "logs/h_eta0", "--max-nfev", "4", "--workers", "1", "--quiet")),
    ]
    models = [
        Step(name="simulate-paper", output="simulated/source=paper_model", argv=(
            "simulate", "--model", "paper", collisions, "2", "--dataset", "simulated")),
        Step(name="simulate-twin", output="simulated/source=twin", argv=(
            "simulate", "--model", "twin", "--campaign", "campaign/campaign.toml",
            collisions, "2", "--dataset", "simulated")),
        Step(name="sweep-paper", output="sweep", argv=(
            "sweep", "--model", "paper", "--campaign", "campaign/campaign.toml",
            "--grid", "eta=0:1:2,cmax=4:5:2", strikes, "3", "--workers", "1",
            "--out", "sweep", "--quiet")),
    ]
    return campaign, models


def _run(rigtwin: str, work: Path, step: Step, env: Mapping[str, str]) -> None:
    done = subprocess.run([rigtwin, *step.argv], cwd=work, capture_output=True, text=True,
                          env=dict(env), check=False)
    if done.returncode != 0:
        raise RuntimeError(f"rigtwin {' '.join(step.argv)} exited {done.returncode}:\n"
                           f"{done.stdout}\n{done.stderr}")


def find_rigtwin() -> str:
    """``rigtwin`` on PATH, else the one installed beside this Python."""
    found = shutil.which("rigtwin")
    if found:
        return found
    beside = Path(sys.executable).with_name("rigtwin")
    if beside.exists():
        return str(beside)
    raise SystemExit("make_golden: no rigtwin command on PATH; install the package (make setup) "
                     "or pass --rigtwin PATH")


def collect(rigtwin: str, work: Path, *, campaign: Path = CAMPAIGN,
            lanes: int = 2) -> dict[str, Any]:
    """Run every command in ``work`` (a fresh folder) and return the golden document."""
    work.mkdir(parents=True, exist_ok=True)
    shutil.copytree(campaign, work / "campaign")  # the raw logs are only read, even so
    env = {k: v for k, v in os.environ.items() if not k.startswith("RIGTWIN_")}
    env.update(THREAD_LIMITS, MPLBACKEND="Agg", PYTHONHASHSEED="0")
    sequences = steps(rigtwin, env)

    def run_all(sequence: Sequence[Step]) -> None:
        for step in sequence:
            _run(rigtwin, work, step, env)

    with ThreadPoolExecutor(max_workers=max(1, lanes)) as pool:
        for future in [pool.submit(run_all, sequence) for sequence in sequences]:
            future.result()
    normaliser = Normaliser(work)
    outputs = {}
    for step in (*sequences[0], *sequences[1]):
        outputs[step.name] = {"argv": list(step.argv),
                              "files": output_digests(work / step.output, normaliser)}
    return {"format": FORMAT, "outputs": outputs}


def comparable(document: Mapping[str, Any]) -> dict[str, Any]:
    """The part of a golden document that must match: the files and their digests.

    Command lines are left out: a renamed flag (``--cycles`` → ``--collisions``) is the same run.
    """
    return {"format": document.get("format"),
            "outputs": {name: entry["files"] for name, entry in document["outputs"].items()}}


def differences(expected: Mapping[str, Any], actual: Mapping[str, Any]) -> list[str]:
    """Each leaf (command / file / column or key) where two golden documents differ."""
    def flat(value: object, prefix: str) -> dict[str, object]:
        if isinstance(value, Mapping) and value:
            out: dict[str, object] = {}
            for key, item in value.items():
                out.update(flat(item, f"{prefix}/{key}" if prefix else str(key)))
            return out
        return {prefix: value}

    want, got = flat(comparable(expected), ""), flat(comparable(actual), "")
    lines = []
    for key in sorted(want.keys() | got.keys()):
        if key not in got:
            lines.append(f"{key}: missing now (was {want[key]!r})")
        elif key not in want:
            lines.append(f"{key}: new (now {got[key]!r})")
        elif want[key] != got[key]:
            lines.append(f"{key}: {want[key]!r} -> {got[key]!r}")
    return lines


def main(argv: Sequence[str] | None = None, *,
         out: Callable[[str], object] = print) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rigtwin", help="the rigtwin executable (default: rigtwin on PATH)")
    parser.add_argument("--campaign", type=Path, default=CAMPAIGN,
                        help="the campaign folder (default: data/campaign)")
    parser.add_argument("--golden", type=Path, default=GOLDEN,
                        help="the golden file (default: tests/golden/outputs.json)")
    parser.add_argument("--check", action="store_true",
                        help="compare with the golden file instead of writing it")
    parser.add_argument("--keep", type=Path, help="run in this folder and keep the outputs")
    parser.add_argument("--note", default="", help="where the digests come from (stored)")
    args = parser.parse_args(argv)
    rigtwin = args.rigtwin or find_rigtwin()
    if args.keep is not None:
        document = collect(rigtwin, args.keep, campaign=args.campaign)
    else:
        with tempfile.TemporaryDirectory(prefix="rigtwin-golden-") as scratch:
            document = collect(rigtwin, Path(scratch) / "work", campaign=args.campaign)
    if args.check:
        expected = json.loads(args.golden.read_text(encoding="utf-8"))
        lines = differences(expected, document)
        for line in lines:
            out(line)
        out(f"{len(lines)} difference(s) from {args.golden}")
        return 1 if lines else 0
    if args.note:
        document = {"note": args.note, **document}
    args.golden.write_text(json.dumps(document, indent=1, sort_keys=True) + "\n",
                           encoding="utf-8")
    out(f"wrote {args.golden} ({len(document['outputs'])} commands, run by {rigtwin})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
