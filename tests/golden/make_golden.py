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

What is compared is the data, read back, as values: every Parquet table's schema, row count and
schema metadata, every column (integers, booleans and text exactly; floating-point columns by
their finite count, NaN count, minimum, maximum, mean and an evenly spaced sample of their
values), every CSV's cells, every JSON's and TOML's values. Floating-point values are compared
within a tolerance, never bit for bit: numpy's kernels (transcendental functions, sums) and BLAS
take other code paths on other SIMD levels and libraries, and those paths differ in the last
bits. Each command's tolerance (``TOLERANCES``) is relative to the quantity's own scale (a
column's largest magnitude; a JSON or TOML number's own magnitude) and is set well above what
last-bit differences grow to in that command, measured between two SIMD levels
(``NPY_DISABLE_CPU_FEATURES``), and far below what any change of behaviour moves (a change in a
model, a metric or the fit moves its outputs by 1e-4 relative or more). Figures, HTML pages and
printed summaries are only listed, not compared. Normalised, because they vary legitimately: the
software version (``software_version``), wall times (``seconds``), timestamps (ISO 8601 text),
the scratch folder's absolute path, the library versions pandas stamps into its Parquet metadata,
and the sweep's code fingerprint (a hash of the source files, so any edit changes it) together
with the chunk keys and file names derived from it. Numbers are never normalised.

Flags that were renamed (old spellings kept as deprecated aliases) are spelled as the command's
``--help`` offers them, the new name first, so one script drives both versions.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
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
FORMAT = 2
"""Version of this file's layout (bumped when the outputs are summarised differently)."""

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


SAMPLES = 48
"""Values of a floating-point column kept beside its statistics (evenly spaced rows)."""

TOLERANCES: Mapping[str, float] = {
    # conversions and resampling of the logs: exact arithmetic but for the damping profile's
    # transcendental functions (last-bit differences, 1e-16 relative)
    "ingest": 1e-10,
    # bootstrap statistics and their quantiles: sums in other orders (1e-15 relative)
    "report": 1e-9,
    "plan": 1e-9,
    # PyBullet replays of logged windows: the logs' last-bit differences through 1 ms steps
    "replay": 1e-7,
    # four evaluations of a bounded trust-region fit: a finite-difference Jacobian and the
    # solver's linear algebra amplify last bits by 1e4-1e6
    "identify": 1e-5,
    # fixed-step integrators (RK4, PyBullet) over a few seconds of damped motion
    "simulate-paper": 1e-8,
    "simulate-twin": 1e-8,
    "sweep-paper": 1e-8,
}
"""Relative tolerance of each command's floating-point outputs (see the module's docstring)."""
DEFAULT_TOLERANCE = 1e-9
ABSOLUTE_FLOOR = 1e-12
"""Below this magnitude two numbers count as equal (sums that cancel to a few ulps of zero)."""


def _float(value: float) -> float | str:
    """A float for the golden file: JSON has no NaN nor infinities, so those are spelled."""
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value + 0.0  # −0.0 and +0.0 are the same number


def column_summary(column: pa.ChunkedArray) -> object:
    """One column: integers, booleans and text exactly (a digest of the values, nulls apart);
    floating point as statistics and an evenly spaced sample, compared within a tolerance."""
    array = column.combine_chunks() if column.num_chunks != 1 else column.chunk(0)
    nulls = np.asarray(array.is_null().to_numpy(zero_copy_only=False), dtype=np.bool_)
    kind = str(array.type)
    if pa.types.is_floating(array.type):
        values = np.asarray(array.to_numpy(zero_copy_only=False), dtype=np.float64)
        finite = values[np.isfinite(values)]
        picks = np.unique(np.linspace(0, len(values) - 1, min(SAMPLES, len(values)))
                          .round().astype(int)) if len(values) else np.array([], dtype=int)
        return {
            "type": kind, "nulls": int(nulls.sum()),
            "nan": int(np.isnan(values).sum()), "finite": int(finite.size),
            "absmax": float(np.abs(finite).max()) if finite.size else 0.0,
            "min": float(finite.min()) if finite.size else None,
            "max": float(finite.max()) if finite.size else None,
            "mean": float(finite.mean()) if finite.size else None,
            "sample": [_float(float(v)) for v in values[picks]],
        }
    if pa.types.is_integer(array.type) or pa.types.is_boolean(array.type):
        values = np.ascontiguousarray(array.to_numpy(zero_copy_only=False))
        return _bytes_digest([kind.encode(), nulls.tobytes(), values.tobytes()])
    return _bytes_digest([kind.encode(), nulls.tobytes(),
                          json.dumps(array.to_pylist(), default=str).encode()])


def _plain(value: object) -> object:
    """A parsed document with its non-finite floats spelled (JSON has none)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, float):
        return _float(value)
    return value


def parquet_summary(path: Path, normaliser: Normaliser) -> dict[str, Any]:
    """Schema (exact), schema metadata (JSON values normalised) and each column's summary."""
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
        metadata[key] = _plain(normaliser.value(parsed, root))
    return {
        "rows": table.num_rows,
        "schema": digest(schema),
        "metadata": dict(sorted(metadata.items())),
        "columns": {name: column_summary(table.column(name)) for name in table.column_names},
    }


def _cell(text: str) -> object:
    """A CSV cell: a number where it reads as one with a fraction or exponent, else its text."""
    if re.fullmatch(r"[-+]?(\d+\.\d*|\.\d+|\d+(\.\d*)?[eE][-+]?\d+)|[-+]?(nan|inf)", text):
        return _float(float(text))
    return text


def csv_summary(path: Path, normaliser: Normaliser) -> dict[str, Any]:
    """Header, row count and each column's cells (numbers as numbers)."""
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    header, body = (rows[0], rows[1:]) if rows else ([], [])
    columns = {name: [_cell(normaliser.text(r[i])) if i < len(r) else None for r in body]
               for i, name in enumerate(header)}
    return {"rows": len(body), "header": header, "columns": columns}


def file_summary(path: Path, normaliser: Normaliser) -> object:
    """The summary of one data file, or None for a file that is only listed (figures, pages)."""
    suffix = path.suffix
    if suffix == ".parquet":
        return parquet_summary(path, normaliser)
    if suffix == ".csv":
        return csv_summary(path, normaliser)
    if suffix == ".json":
        return _plain(normaliser.value(json.loads(path.read_text(encoding="utf-8"))))
    if suffix == ".toml":
        return _plain(normaliser.value(tomllib.loads(path.read_text(encoding="utf-8"))))
    return None


def output_summaries(output: Path, normaliser: Normaliser) -> dict[str, Any]:
    """Every file below ``output`` (or ``output`` itself): listed, and summarised if data."""
    files = (sorted(p for p in output.rglob("*") if p.is_file() and p.name != ".rigtwin.lock")
             if output.is_dir() else [output])  # a dataset's lock file is no output
    base = output if output.is_dir() else output.parent
    summaries: dict[str, Any] = {}
    chunks: list[object] = []
    for path in files:
        name = path.relative_to(base).as_posix()
        entry = file_summary(path, normaliser)
        if CHUNK_NAME.search(name):
            # a sweep chunk is named by a hash of the code fingerprint: name it by its content
            # (its designs' parameters, which are inputs and exact)
            chunks.append(entry or {})
            continue
        summaries[name] = entry
    for i, entry in enumerate(sorted(chunks, key=_chunk_order)):
        summaries[f"results/chunk-<content {i + 1} of {len(chunks)}>.parquet"] = entry
    return summaries


def _chunk_order(entry: object) -> str:
    """Sweep chunks in an order that does not depend on their floating-point results."""
    if isinstance(entry, dict):
        columns = entry.get("columns", {})
        exact = {k: v for k, v in columns.items() if isinstance(v, str)}
        return digest([entry.get("rows"), entry.get("schema"), exact])
    return digest(entry)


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


def environment() -> dict[str, str]:
    """The commands' environment: this one's, less rigtwin's own settings, one thread."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("RIGTWIN_")}
    env.update(THREAD_LIMITS, MPLBACKEND="Agg", PYTHONHASHSEED="0")
    return env


def run_steps(rigtwin: str, work: Path, sequences: Sequence[Sequence[Step]],
              env: Mapping[str, str], *, lanes: int = 2) -> dict[str, Any]:
    """Run each sequence of steps in ``work`` (sequences side by side, each in its order) and
    return the summaries of their outputs by step name."""
    def run_all(sequence: Sequence[Step]) -> None:
        for step in sequence:
            _run(rigtwin, work, step, env)

    with ThreadPoolExecutor(max_workers=max(1, lanes)) as pool:
        for future in [pool.submit(run_all, sequence) for sequence in sequences]:
            future.result()
    normaliser = Normaliser(work)
    return {step.name: {"argv": list(step.argv),
                        "files": output_summaries(work / step.output, normaliser)}
            for sequence in sequences for step in sequence}


def collect(rigtwin: str, work: Path, *, campaign: Path = CAMPAIGN,
            lanes: int = 2) -> dict[str, Any]:
    """Run every command in ``work`` (a fresh folder) and return the golden document."""
    work.mkdir(parents=True, exist_ok=True)
    shutil.copytree(campaign, work / "campaign")  # the raw logs are only read, even so
    env = environment()
    outputs = run_steps(rigtwin, work, steps(rigtwin, env), env, lanes=lanes)
    return {"format": FORMAT, "outputs": outputs}


def _number(value: object) -> float | None:
    """``value`` as a float if it is one (spelled non-finite values included), else None."""
    if isinstance(value, bool) or not isinstance(value, float | str):
        return None
    if isinstance(value, str):
        return float(value) if value in ("nan", "inf", "-inf") else None
    return value


def _close(want: float, got: float, rtol: float, scale: float) -> bool:
    """Equal within ``rtol`` of ``scale`` (the quantity's own magnitude, or its column's)."""
    if math.isnan(want) or math.isnan(got):
        return math.isnan(want) and math.isnan(got)
    if math.isinf(want) or math.isinf(got):
        return want == got
    return abs(want - got) <= rtol * max(scale, abs(want), abs(got)) + ABSOLUTE_FLOOR


def compare(want: object, got: object, path: str, rtol: float, scale: float = 0.0,
            ) -> list[str]:
    """The leaves where ``got`` differs from ``want``: floats beyond ``rtol`` of their scale
    (a float column's largest magnitude, a list of numbers' largest one, else each number's
    own), everything else exactly (integers, text, booleans, digests, structure)."""
    w, g = _number(want), _number(got)
    if w is not None and g is not None:
        return [] if _close(w, g, rtol, scale) else [f"{path}: {want!r} -> {got!r}"]
    if isinstance(want, Mapping) and isinstance(got, Mapping):
        if isinstance(want.get("absmax"), float):  # a float column's summary
            scale = max(scale, want["absmax"])
        lines = []
        for key in sorted(want.keys() | got.keys(), key=str):
            sub = f"{path}/{key}" if path else str(key)
            if key not in got:
                lines.append(f"{sub}: missing now (was {_short(want[key])})")
            elif key not in want:
                lines.append(f"{sub}: new (now {_short(got[key])})")
            else:
                lines.extend(compare(want[key], got[key], sub, rtol, scale))
        return lines
    if isinstance(want, list) and isinstance(got, list):
        if len(want) != len(got):
            return [f"{path}: {len(want)} values -> {len(got)}"]
        numbers = [abs(v) for v in map(_number, want) if v is not None and math.isfinite(v)]
        inner = max([scale, *numbers])
        lines = []
        for i, (a, b) in enumerate(zip(want, got, strict=True)):
            lines.extend(compare(a, b, f"{path}[{i}]", rtol, inner))
        return lines
    return [] if want == got else [f"{path}: {_short(want)} -> {_short(got)}"]


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def differences(expected: Mapping[str, Any], actual: Mapping[str, Any]) -> list[str]:
    """Each leaf (command / file / column or key) where two golden documents differ beyond the
    command's tolerance (``TOLERANCES``); command lines are not compared (a renamed flag,
    ``--cycles`` → ``--collisions``, is the same run)."""
    lines = []
    if expected.get("format") != actual.get("format"):
        lines.append(f"format: {expected.get('format')!r} -> {actual.get('format')!r}")
    want, got = expected["outputs"], actual["outputs"]
    for name in sorted(want.keys() | got.keys()):
        if name not in got or name not in want:
            lines.append(f"outputs/{name}: {'missing now' if name not in got else 'new'}")
            continue
        lines.extend(compare(want[name]["files"], got[name]["files"], f"outputs/{name}",
                             TOLERANCES.get(name, DEFAULT_TOLERANCE)))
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
