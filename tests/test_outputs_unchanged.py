"""Every command's data outputs on the shipped campaign are what they were, on any machine.

``tests/golden/outputs.json`` holds what ``rigtwin ingest``, ``report``, ``plan``, ``replay``,
``identify``, ``simulate`` (paper model and twin) and ``sweep`` write for ``data/campaign``:
Parquet tables' schemas and columns, CSV cells, JSON and TOML values (see
``tests/golden/make_golden.py`` for the commands and for what is normalised: paths, the software
version, timestamps, wall times, the sweep's code fingerprint; never numbers). The slow test
reruns those commands through the installed ``rigtwin`` and requires the same values: integers,
text and structure exactly, floating-point numbers within each command's tolerance
(``make_golden.TOLERANCES``, relative to the quantity's scale). What it protects: a
restructuring of the code, a library upgrade or another machine cannot change a result
unnoticed, and a result that differs between machines only in the last bits of numpy's kernels
(other SIMD levels, other BLAS) is not a failure. ``.ci/run`` runs it a second time with numpy's
dispatch lowered a level (``NPY_DISABLE_CPU_FEATURES``).

A second slow test perturbs the ingested logs by 1e-12 relative — far more than last-bit
differences, far less than any sensor's noise — and requires report, plan, replay and identify
to give the same results within the same tolerances: no verdict may hinge on the last bit.

Regenerate the golden file only on purpose (the shipped campaign changed, or a command's output
changes by design, said in the commit), from the repository root with the package installed::

    .venv/bin/python tests/golden/make_golden.py            # rewrites tests/golden/outputs.json
    .venv/bin/python tests/golden/make_golden.py --check    # lists the differences, changes nothing
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from tests.golden import make_golden
from tests.golden.make_golden import Normaliser, differences, digest, parquet_summary


def _rigtwin() -> str:
    """The ``rigtwin`` of the environment running the tests (not whatever is first on PATH)."""
    beside = Path(sys.executable).with_name("rigtwin")
    return str(beside) if beside.exists() else make_golden.find_rigtwin()


@pytest.mark.determinism
@pytest.mark.slow
def test_every_commands_outputs_match_the_golden_values(tmp_path: Path) -> None:
    expected = json.loads(make_golden.GOLDEN.read_text(encoding="utf-8"))
    actual = make_golden.collect(_rigtwin(), tmp_path / "work")
    lines = differences(expected, actual)
    assert not lines, (
        "outputs differ from tests/golden/outputs.json beyond their tolerances (command/file/"
        "column or key: golden -> now):\n  " + "\n  ".join(lines[:60])
        + f"\n({len(lines)} in all) A deliberate change? Regenerate: "
        "python tests/golden/make_golden.py")


def _perturbed_copy(source: Path, target: Path, *, rel: float, seed: int) -> int:
    """``source``'s logs written to the dataset ``target`` with every measured float (not the
    time stamps) moved by up to ``rel`` of itself; the number of values moved."""
    from rigtwin.pipeline.storage.dataset import read_logs, write_log

    rng = np.random.default_rng(seed)
    moved = 0
    for record in read_logs(source):
        table = record.table
        for i, field in enumerate(table.schema):
            if pa.types.is_floating(field.type) and field.name != "t_s":
                values = table.column(i).to_numpy()
                factor = 1.0 + rel * rng.uniform(-1.0, 1.0, len(values))
                table = table.set_column(i, field, pa.array(values * factor, type=field.type))
                moved += len(values)
        write_log(target, record.meta, table)
    return moved


@pytest.mark.slow
def test_results_do_not_hinge_on_the_last_bit(tmp_path: Path) -> None:
    """Another machine's kernels move a log's values in the last bits; 1e-12 relative is ten
    thousand times more, and far below any sensor's noise. Report (bootstrap intervals and the
    significance marks), plan, replay and identify of the perturbed logs give the same results
    as of the logs themselves, within the golden tolerances: integers, verdicts and text exactly
    (which collisions, which constants, which structure), numbers within tolerance."""
    rigtwin, env = _rigtwin(), make_golden.environment()
    ingest, *rest = make_golden.steps(rigtwin, env)[0]
    assert ingest.name == "ingest"
    works = {name: tmp_path / name for name in ("as-logged", "perturbed")}
    for work in works.values():
        shutil.copytree(make_golden.CAMPAIGN, work / "campaign")
    make_golden.run_steps(rigtwin, works["as-logged"], [[ingest]], env)
    moved = _perturbed_copy(works["as-logged"] / ingest.output,
                            works["perturbed"] / ingest.output, rel=1e-12, seed=1)
    assert moved > 100_000
    results = {name: make_golden.run_steps(rigtwin, work, [rest], env)
               for name, work in works.items()}
    document = {name: {"format": make_golden.FORMAT, "outputs": outputs}
                for name, outputs in results.items()}
    lines = differences(document["as-logged"], document["perturbed"])
    assert not lines, ("results moved by a 1e-12 perturbation of the logs beyond their "
                       "tolerances:\n  " + "\n  ".join(lines[:60]))


def test_golden_file_covers_every_command() -> None:
    golden = json.loads(make_golden.GOLDEN.read_text(encoding="utf-8"))
    assert golden["format"] == make_golden.FORMAT
    assert sorted(golden["outputs"]) == sorted(
        ["ingest", "report", "plan", "replay", "identify", "simulate-paper", "simulate-twin",
         "sweep-paper"])
    assert sorted(make_golden.TOLERANCES) == sorted(golden["outputs"])
    for name, entry in golden["outputs"].items():
        data = [f for f, d in entry["files"].items() if d is not None]
        assert data, f"{name}: no data file summarised"


# --- the summaries see what they must and nothing else --------------------------------------


def _table(values: list[float | None]) -> pa.Table:
    return pa.table({"x": pa.array(values, type=pa.float64()),
                     "y": pa.array([1.0] * len(values), type=pa.float64()),
                     "n": pa.array(list(range(len(values))), type=pa.int64())})


def _golden(files: dict[str, object], command: str = "report") -> dict[str, object]:
    return {"format": make_golden.FORMAT, "outputs": {command: {"argv": [], "files": files}}}


def test_last_bits_pass_and_a_real_change_fails(tmp_path: Path) -> None:
    """One ulp in a cell (what another SIMD level does) is within tolerance; a change of 1e-6
    relative (far less than any change of a model or metric moves) is not, and is named."""
    normaliser = Normaliser(tmp_path)
    values = [0.1, 0.2, 0.3]
    for name, column in (("a", values), ("ulp", [0.1, float(np.nextafter(0.2, 1.0)), 0.3]),
                         ("real", [0.1, 0.2 * (1 + 1e-6), 0.3])):
        pq.write_table(_table(column), tmp_path / f"{name}.parquet")
    a, ulp, real = (parquet_summary(tmp_path / f"{n}.parquet", normaliser)
                    for n in ("a", "ulp", "real"))
    assert differences(_golden({"t.parquet": a}), _golden({"t.parquet": ulp})) == []
    lines = differences(_golden({"t.parquet": a}), _golden({"t.parquet": real}))
    assert lines
    assert all(line.startswith("outputs/report/t.parquet/columns/x/") for line in lines)


def test_integers_and_text_compare_exactly(tmp_path: Path) -> None:
    normaliser = Normaliser(tmp_path)
    pq.write_table(_table([0.1, 0.2]), tmp_path / "a.parquet")
    pq.write_table(_table([0.1, 0.2]).set_column(
        2, "n", pa.array([0, 2], type=pa.int64())), tmp_path / "b.parquet")
    a = parquet_summary(tmp_path / "a.parquet", normaliser)
    b = parquet_summary(tmp_path / "b.parquet", normaliser)
    assert differences(_golden({"t.parquet": a}), _golden({"t.parquet": b})) == [
        f"outputs/report/t.parquet/columns/n: {a['columns']['n']!r} -> {b['columns']['n']!r}"]
    assert differences(_golden({"d.json": {"selected": "coulomb"}}),
                       _golden({"d.json": {"selected": "full"}})) == [
        "outputs/report/d.json/selected: 'coulomb' -> 'full'"]


def test_each_commands_tolerance_is_relative_to_the_quantitys_scale() -> None:
    """A number is compared with its own magnitude, or with its column's largest: a value near
    zero beside large ones may move by the column's tolerance, not by its own."""
    rtol = make_golden.TOLERANCES["identify"]
    doc = {"kr": 8.8, "tiny": 1e-3}
    assert differences(_golden({"i.json": doc}, "identify"),
                       _golden({"i.json": {"kr": 8.8 * (1 + rtol / 2), "tiny": 1e-3}},
                               "identify")) == []
    assert differences(_golden({"i.json": doc}, "identify"),
                       _golden({"i.json": {"kr": 8.8 * (1 + 2 * rtol), "tiny": 1e-3}},
                               "identify")) != []
    column = {"c.csv": {"columns": {"alpha": [20.0, 1e-9]}}}
    moved = {"c.csv": {"columns": {"alpha": [20.0, 1e-9 + 20.0 * 1e-10]}}}
    assert differences(_golden(column), _golden(moved)) == []  # report: 1e-9 of 20


def test_null_and_nan_are_told_apart(tmp_path: Path) -> None:
    normaliser = Normaliser(tmp_path)
    pq.write_table(_table([1.0, None]), tmp_path / "null.parquet")
    pq.write_table(_table([1.0, float("nan")]), tmp_path / "nan.parquet")
    null = parquet_summary(tmp_path / "null.parquet", normaliser)
    nan = parquet_summary(tmp_path / "nan.parquet", normaliser)
    assert differences(_golden({"t.parquet": null}), _golden({"t.parquet": nan}))


def test_normalised_are_versions_times_and_paths_never_numbers(tmp_path: Path) -> None:
    normaliser = Normaliser(tmp_path)
    document = {
        "software_version": "0.1.0",
        "seconds": 3.25,
        "made": "2026-12-15T20:58:47+00:00",
        "dataset": f"{tmp_path}/dataset",
        "fingerprint": {"code": "437613de775f5f0b", "seed": 0},
        "peak_force_n": 26.6393,
    }
    assert normaliser.value(document) == {
        "software_version": "<software version>",
        "seconds": "<wall time>",
        "made": "<time>",
        "dataset": "<work>/dataset",
        "fingerprint": {"code": "<code fingerprint>", "seed": 0},
        "peak_force_n": 26.6393,
    }
    bumped = {**document, "software_version": "0.2.0", "seconds": 9.0}
    assert digest(normaliser.value(bumped)) == digest(normaliser.value(document))
    nudged = {**document, "peak_force_n": float(np.nextafter(26.6393, 0.0))}
    assert digest(normaliser.value(nudged)) != digest(normaliser.value(document))


def test_differences_name_the_command_file_and_column() -> None:
    def document(x: str) -> dict[str, object]:
        files = {"t.parquet": {"rows": 3, "columns": {"x": x, "y": "b"}}, "f.png": None}
        return {"format": 1, "outputs": {"report": {"argv": ["report"], "files": files}}}

    assert differences(document("a"), document("a")) == []
    assert differences(document("a"), document("c")) == [
        "outputs/report/t.parquet/columns/x: 'a' -> 'c'"]
    renamed = document("a")
    renamed["outputs"]["report"]["argv"] = ["report", "--collisions"]  # type: ignore[index]
    assert differences(document("a"), renamed) == []
