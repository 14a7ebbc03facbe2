"""One version of each log: a log is its campaign and manifest path, and a re-ingest with
changed inputs or settings replaces its earlier version (with a note naming both keys), so
identify, replay and report never see one log twice; a kill in the middle of a replacement
leaves nothing a reader counts twice."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pyarrow as pa
import pytest

from rigtwin.pipeline.cli import main
from rigtwin.pipeline.errors import DatasetConflictError
from rigtwin.pipeline.fit.parameters import parse_params
from rigtwin.pipeline.fit.problem import build_problem
from rigtwin.pipeline.storage import dataset as ds
from rigtwin.pipeline.storage.dataset import read_logs, write_log
from rigtwin.pipeline.storage.schema import LogMeta, content_key, table_from_signals
from rigtwin.twin.params import RigParams
from tests.faults.conftest import REPOSITORY, child_env, rigtwin_cmd
from tests.pipeline.report.report_data import CONDITIONS, condition_signals

CAMPAIGN = REPOSITORY / "data" / "campaign"


def _version(eta: float, kr: float) -> tuple[LogMeta, pa.Table]:
    """One log (``logs/a``) as written with the rig's ``kr`` and the manifest's ``eta``."""
    params = RigParams(kr_nm_per_rad=kr)
    condition = CONDITIONS[0]
    meta = LogMeta(source="hardware", campaign="c", log="logs/a", profile="hyperbolic",
                   eta=eta, damping_nms_per_rad=None, params=params.as_flat_dict(),
                   key=content_key("c", "logs/a", eta, kr))
    return meta, table_from_signals(condition_signals(condition, params=params), meta)


def test_a_changed_version_replaces_the_old_one(tmp_path: Path) -> None:
    old_meta, old_table = _version(1.0, 8.0)
    write_log(tmp_path, old_meta, old_table)
    new_meta, new_table = _version(1.5, 9.0)  # a corrected eta: another partition folder
    replaced: list[str] = []
    path, written = ds.write_log_chunks(
        tmp_path, new_meta, new_table.to_batches(), replaced=replaced)
    assert written
    assert replaced == [old_meta.key]
    assert [r.meta.key for r in read_logs(tmp_path)] == [new_meta.key]
    assert sorted(p.name for p in tmp_path.rglob("*.parquet")) == [path.name]
    # the old version again (the manifest reverted): it replaces the other in turn
    replaced.clear()
    _, written = ds.write_log_chunks(
        tmp_path, old_meta, old_table.to_batches(), replaced=replaced)
    assert written
    assert replaced == [new_meta.key]
    assert [r.meta.key for r in read_logs(tmp_path)] == [old_meta.key]


def test_a_replacement_killed_half_way_counts_the_log_once(tmp_path: Path) -> None:
    old_meta, old_table = _version(1.0, 8.0)
    new_meta, new_table = _version(1.0, 9.0)
    old_path, _ = write_log(tmp_path, old_meta, old_table)
    new_path, _ = write_log(tmp_path / "elsewhere", new_meta, new_table)
    # what a writer killed after its rename and before its deletions leaves: both files and
    # the journal naming the old one
    target = ds.log_path(tmp_path, new_meta)
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(new_path, target)
    ds._journal(tmp_path, new_meta.key, target, [old_path])
    assert [r.meta.key for r in read_logs(tmp_path)] == [new_meta.key]
    assert old_path.exists()
    with ds.dataset_lock(tmp_path):
        assert ds.finish_replacements(tmp_path) == 1
    assert not old_path.exists()
    assert [r.meta.key for r in read_logs(tmp_path)] == [new_meta.key]


def test_two_versions_in_a_dataset_are_refused_by_every_reader(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A dataset that holds two versions (made before this rule, or copied together by hand):
    identify, replay and plan read it as report does, and refuse it naming both files."""
    for kr in (8.0, 9.0):
        meta, table = _version(1.0, kr)
        write_log(tmp_path / f"part{kr:g}", meta, table)
    for part in ("part8", "part9"):
        shutil.copytree(tmp_path / part, tmp_path / "both", dirs_exist_ok=True)
    with pytest.raises(DatasetConflictError, match=r"(?s)log 'logs/a' of campaign 'c'.*different "
                                                   r"content.*re-run rigtwin ingest"):
        read_logs(tmp_path / "both")
    both = str(tmp_path / "both")
    for argv in (["identify", both, "--out", str(tmp_path / "fit"), "--workers", "1"],
                 ["replay", both, "--log", "logs/a", "--out", str(tmp_path / "replay")],
                 ["plan", both, "--out", str(tmp_path / "plan.toml")]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "the datasets disagree about a log" in err, (argv, err)
        assert "different content in" in err


@pytest.mark.slow
def test_the_campaign_re_ingested_after_a_rig_change_holds_each_log_once(
        tmp_path: Path) -> None:
    shutil.copytree(CAMPAIGN / "logs", tmp_path / "logs")
    manifest = tmp_path / "campaign.toml"
    text = (CAMPAIGN / "campaign.toml").read_text()
    manifest.write_text(text)
    dataset = tmp_path / "ds"
    first = subprocess.run(rigtwin_cmd("ingest", str(manifest), "--dataset", str(dataset),
                                       "--quiet"), cwd=REPOSITORY, env=child_env(),
                           capture_output=True, text=True, check=False)
    assert first.returncode == 0, first.stderr
    old_keys = {r.meta.log: r.meta.key for r in read_logs(dataset)}
    assert len(old_keys) == 12

    # the README's advice: paste identified.toml's [rig] values into the manifest
    changed = re.sub(r"(?m)^kr_nm_per_rad = .*$", "kr_nm_per_rad = 8.77", text)
    assert changed != text
    manifest.write_text(changed)
    again = subprocess.run(rigtwin_cmd("ingest", str(manifest), "--dataset", str(dataset),
                                       "--quiet"), cwd=REPOSITORY, env=child_env(),
                           capture_output=True, text=True, check=False)
    assert again.returncode == 0, again.stderr
    records = read_logs(dataset)
    new_keys = {r.meta.log: r.meta.key for r in records}
    assert len(records) == 12
    assert len(list(dataset.rglob("*.parquet"))) == 12
    for log, key in new_keys.items():
        assert key != old_keys[log]
        assert f"log {log!r}: the earlier version {old_keys[log]} replaced by {key}" in (
            again.stderr)
    problem = build_problem(records, specs=parse_params("kr"), nuisance=())
    # what identify prints: "108 collisions from 12 logs"
    assert (problem.n_train, len(problem.logs)) == (108, 12)

