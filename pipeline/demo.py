"""``rigtwin demo``: the shipped (emulated) campaign end to end, in one command.

1. **ingest** ``data/campaign/campaign.toml`` (found beside the package in a checkout, or given
   with ``--campaign``) into ``OUT/dataset-hardware``;
2. **identify** the twin's ``kr``, ``cir``, ``cie`` (``--params``) with ``rigtwin identify``'s
   defaults, which fit the contact's stiffness and damping too, as nuisance parameters (the
   shipped campaign's contact differs from its nominal values; held there, it would bend the
   three gains) → ``OUT/identify``;
3. **twin runs** with the identified parameters for the same conditions
   (``rigtwin.pipeline.simulation.runs.run_conditions``; the controller's friction feed-forward
   stays the campaign's nominal ``cie``, as on the rig) → ``OUT/dataset-twin``;
4. **report** the hardware beside the twin (``rigtwin.pipeline.report.build.make_report``) →
``OUT/report``;

and prints where to open the pages. Every stage is safe to repeat (datasets are keyed by
content: a re-run re-uses what is there).
"""

from __future__ import annotations

import shlex
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from rigtwin.pipeline.analysis.align import pair_runs
from rigtwin.pipeline.errors import DemoError
from rigtwin.pipeline.fit.identify import identify
from rigtwin.pipeline.fit.identify_cli import structure_table
from rigtwin.pipeline.fit.outputs import identified_params
from rigtwin.pipeline.fit.parameters import DEFAULT_PARAMS
from rigtwin.pipeline.ingest.batch import ingest, summary
from rigtwin.pipeline.report.build import make_report
from rigtwin.pipeline.simulation.runs import run_conditions
from rigtwin.pipeline.storage.atomic import write_json
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.pipeline.storage.manifest import load_manifest
from rigtwin.pipeline.storage.outputs import claim_work_folder

__all__ = ["DemoResult", "demo", "find_campaign", "write_pairs"]

DEMO_PARAMS = ",".join(DEFAULT_PARAMS)
"""``rigtwin identify``'s default ``--params`` (its default ``--nuisance kc,dc`` comes with it)."""


def find_campaign() -> Path:
    """``data/campaign/campaign.toml`` of the checkout this package runs from."""
    here = Path(__file__).resolve().parent.parent
    path = here / "data" / "campaign" / "campaign.toml"
    if not path.is_file():
        raise DemoError(f"{path}: the shipped campaign is not there (an installed package does "
                        "not carry data/); run from a checkout, pass --campaign MANIFEST, or "
                        "regenerate it with `make data`")
    return path


class DemoResult:
    """Where the demo left its outputs."""

    def __init__(self, out: Path, identification: Path, report: Path, seconds: float) -> None:
        self.out = out
        self.identification = identification
        self.report = report
        self.seconds = seconds


def _say(step: int, text: str) -> None:
    print(f"demo [{step}/4] {text}", flush=True)


def demo(
    out: Path,
    *,
    campaign: Path | None = None,
    params: str = DEMO_PARAMS,
    workers: int = 2,
    progress: bool = True,
) -> DemoResult:
    """Run the four stages into ``out`` (see the module docstring)."""
    started = time.perf_counter()
    out = Path(out)
    manifest_path = Path(campaign) if campaign is not None else find_campaign()
    manifest = load_manifest(manifest_path)
    # a folder not the demo's is refused before anything is written; its stages' folders are
    # their commands' own (each replaced whole), its datasets grow as ingest's do
    claim_work_folder(out, "demo", inputs=[manifest_path.parent])
    hardware = out / "dataset-hardware"
    _say(1, f"ingest {manifest_path} ({len(manifest.logs)} logs) → {hardware}")
    results = ingest(manifest, hardware, progress=None if progress else False)  # None: on a tty
    refused = [r for r in results if r.status == "refused"]
    print(summary(results), flush=True)
    if len(refused) == len(results):
        raise DemoError(f"{manifest_path}: every log was refused; see the problems above")

    _say(2, f"identify {params} on {hardware} ({workers} workers) → {out / 'identify'}")
    fit = identify(hardware, out / "identify", params=params, workers=workers,
                   progress=progress)
    status = "converged" if fit.converged else "NOT converged"
    print(f"demo: identification {status} in {fit.seconds:.1f} s; structure {fit.selected} "
          "selected of", flush=True)
    for line in structure_table(fit):
        print(line, flush=True)
    for key, entry in fit.entries().items():
        ci = entry["ci95"]
        interval = f"[{ci[0]:.4g}, {ci[1]:.4g}]" if ci else "not identifiable"
        role = " (nuisance)" if key in fit.nuisance else ""
        print(f"  {key + role:40s} {entry['initial']:>9.4g} → {entry['value']:<9.4g} 95 % CI "
              f"{interval}", flush=True)

    identified = replace(identified_params(fit),
                         cie_feedforward_nms_per_rad=manifest.rig.cie_nms_per_rad)
    twin_dataset = out / "dataset-twin"
    n_collisions = max(log.windows[-1].collision for log in fit.problem.logs)
    _say(3, f"twin runs with the identified parameters, {len(manifest.conditions())} conditions "
            f"× {n_collisions} strikes → {twin_dataset}")
    runs = run_conditions(manifest.conditions(), identified, model="twin",
                          campaign=manifest.name, n_collisions=n_collisions,
                          thresholds=manifest.thresholds, dataset=twin_dataset,
                          workers=workers, progress=progress, desc="twin runs")
    pairs = write_pairs(out / "alignment.json",
                        [(r.meta, r.signals()) for r in read_logs(hardware)],
                        [(r.meta, r.signals) for r in runs], manifest.thresholds)
    print(f"demo: {pairs} hardware collisions paired with the twin run of their condition, "
          f"residual delays in {out / 'alignment.json'}", flush=True)

    report = out / "report"
    _say(4, f"report, hardware beside twin → {report}")
    command = "rigtwin demo --out " + shlex.quote(str(out))
    made = make_report([hardware, twin_dataset], report, command=command, progress=progress,
                       identified=out / "identify" / "identification.json")
    page = made.index_html or report
    seconds = time.perf_counter() - started
    print(f"demo: done in {seconds:.0f} s. Open\n  {page}\n  {out / 'identify' / 'index.html'}"
          " (the fit)", flush=True)
    return DemoResult(out=out, identification=out / "identify", report=page, seconds=seconds)


def write_pairs(path: Path, hardware: Sequence[tuple[Any, Any]], runs: Sequence[tuple[Any, Any]],
                thresholds: Any) -> int:
    """Pair every hardware collision with the twin run of its condition
    (``rigtwin.pipeline.analysis.align.pair_runs``; ``(meta, signals)`` pairs) and write each pair's
    residual delay and peak forces to ``path``; return the number of pairs."""
    pairs = pair_runs(hardware, runs, thresholds)
    rows: list[dict[str, Any]] = [
        {"log": p.hardware.log, "collision": p.hardware.collision, "twin_run": p.twin.log,
         "twin_collision": p.twin.collision, "residual_delay_ms": 1e3 * p.delay_s,
         "peak_force_hardware_n": float(np.nanmax(p.hardware.force_n)),
         "peak_force_twin_n": float(np.nanmax(p.twin.force_n))} for p in pairs]
    delays = [abs(1e3 * p.delay_s) for p in pairs] or [0.0]
    doc = {"about": "each hardware collision beside the free twin run of its condition "
                    "(identified parameters, commanded trajectory), aligned at the onsets; the "
                    "residual delay is the cross-correlation lag of the forces after that",
           "n_pairs": len(rows), "residual_delay_ms_median_abs": float(np.median(delays)),
           "pairs": rows}
    write_json(path, doc)
    return len(rows)
