"""``rigtwin calibrate``: fit rig parameters to the statistics a targets file lists.

::

    rigtwin calibrate --targets TARGETS.toml [--model twin|physical|paper] [--params SPEC]
                      [--budget N] [--restarts K] [--polish K] [--workers N | --cluster ADDRESS]
                      [--seed S] [--collisions N] [--bootstrap B] [--campaign MANIFEST]
                      [--quiet] --out DIR

The targets file (``rigtwin.pipeline.calibrate.targets``; the paper's: ``data/paper/targets.toml``)
says what to meet; the free parameters and bounds come from ``--params`` or the file's
``[parameters]`` (``rigtwin.pipeline.calibrate.space``); CMA-ES searches them
(``rigtwin.pipeline.calibrate.search``) with every candidate simulated by the sweep's machinery on
this machine's pool or a Dask cluster, stored in ``DIR/results`` (a re-run continues); the
analysis and the page follow (``DIR/index.html``, ``calibration.json``, ``calibrated.toml``).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from rigtwin.pipeline.calibrate.defaults import (
    DEFAULT_BOOTSTRAP,
    DEFAULT_BUDGET,
    DEFAULT_MODEL,
    DEFAULT_POLISH,
    DEFAULT_RESTARTS,
    DEFAULT_STRIKES,
)
from rigtwin.pipeline.errors import CalibrationError
from rigtwin.pipeline.flags import SEED_MAX, add_quiet, add_workers_or_cluster, count, number
from rigtwin.pipeline.sweep.cli import cluster_executor
from rigtwin.twin import SIMULATORS

__all__ = ["configure", "run"]

_LISTED = 8
"""Groups of at most this many targets are printed target by target; larger ones as a count."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--targets", type=Path, required=True, metavar="TARGETS.toml",
                        help="the statistics to meet (e.g. data/paper/targets.toml)")
    parser.add_argument("--model", choices=sorted(SIMULATORS), default=DEFAULT_MODEL,
                        help=f"simulator (default {DEFAULT_MODEL}: the PyBullet twin; physical = "
                             "Model 2 ODE; paper = Model 1, batched)")
    parser.add_argument("--params", metavar="SPEC",
                        help="free parameters, comma-separated NAME, NAME=LOW:HIGH, "
                             "NAME=LOW:START:HIGH or NAME=VALUE (fixed); names: gain_scale, kc, "
                             "dc, l0, amplitude, frequency, variation or a [rig] field (default: "
                             "the targets file's [parameters], else gain_scale,kc,dc,l0,"
                             "amplitude,variation)")
    parser.add_argument("--budget", type=count(1, 100_000), default=DEFAULT_BUDGET, metavar="N",
                        help=f"CMA-ES evaluations over all restarts (default {DEFAULT_BUDGET}); "
                             "the polish and the analysis add at most restarts·polish·(P + 2) + "
                             "1 + P + 2·groups + bootstrap (P: free parameters)")
    parser.add_argument("--restarts", type=count(1, 1000), default=DEFAULT_RESTARTS, metavar="K",
                        help=f"CMA-ES runs sharing the budget (default {DEFAULT_RESTARTS}); the "
                             "first starts at the start, the others at seeded random points")
    parser.add_argument("--polish", type=count(0, 1000), default=DEFAULT_POLISH, metavar="K",
                        help="Levenberg–Marquardt iterations after each CMA-ES run (default "
                             f"{DEFAULT_POLISH}; each at most 2 + (free parameters) evaluations)")
    add_workers_or_cluster(parser)
    parser.add_argument("--seed", type=count(0, SEED_MAX), default=0, metavar="S",
                        help="seed of the strikes every candidate meets and of CMA-ES (default 0)")
    parser.add_argument("--collisions", type=count(2, 10_000), default=DEFAULT_STRIKES, metavar="N",
                        help=f"collisions (strikes) per condition (default {DEFAULT_STRIKES}, the "
                             "paper's trials per condition)")
    parser.add_argument("--bootstrap", type=count(0, 100_000), default=DEFAULT_BOOTSTRAP,
                        metavar="N",
                        help="fresh sets of strikes at the optimum for the intervals (default "
                             f"{DEFAULT_BOOTSTRAP})")
    parser.add_argument("--campaign", type=Path, metavar="MANIFEST",
                        help="campaign.toml whose [rig] and [segmentation] the calibration starts "
                             "from (default: docs/rig.md's parameters)")
    parser.add_argument("--paper-dt", type=number(1e-5, 1e-2, "s"), default=1e-3, metavar="DT",
                        help="fixed step of the paper model's batched integrator [s] "
                             "(default 1e-3)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="results folder (index.html, calibration.json, calibrated.toml, "
                             "results/)")
    add_quiet(parser, also="the targets are still printed")


def run(args: argparse.Namespace) -> int:
    from rigtwin.pipeline.calibrate.caveats import band_text
    from rigtwin.pipeline.calibrate.objective import Settings
    from rigtwin.pipeline.calibrate.page import outcome_document
    from rigtwin.pipeline.calibrate.runner import run_calibration
    from rigtwin.pipeline.calibrate.space import parse_params, space_from_table
    from rigtwin.pipeline.calibrate.targets import load_targets
    from rigtwin.pipeline.storage.manifest import load_manifest
    from rigtwin.pipeline.storage.thresholds import SegmentThresholds
    from rigtwin.pipeline.sweep.executors import make_executor
    from rigtwin.twin.params import RigParams

    for flag, value, least in (("--budget", args.budget, 1), ("--collisions", args.collisions, 2),
                               ("--workers", args.workers, 1), ("--bootstrap", args.bootstrap, 0),
                               ("--polish", args.polish, 0)):
        if value < least:
            raise CalibrationError(f"{flag} {value}: need at least {least}")
    targets = load_targets(args.targets)
    rig, thresholds, campaign = RigParams(), SegmentThresholds(), "calibrate"
    if args.campaign is not None:
        manifest = load_manifest(args.campaign, require_paths=False)
        rig, thresholds, campaign = manifest.rig, manifest.thresholds, manifest.name
    if args.params is not None:
        space = parse_params(args.params, rig=rig)
    else:
        space = space_from_table(targets.parameters, where=str(targets.path),
                                 lines=targets.parameter_lines, rig=rig)
    settings = Settings(model=args.model, strikes=args.collisions, seed=args.seed,
                        thresholds=thresholds, paper_dt_s=args.paper_dt, campaign=campaign)
    info = {"command": "rigtwin calibrate " + shlex.join(sys.argv[2:] if len(sys.argv) > 2
                                                          else []),
            "targets": str(args.targets)}
    if args.campaign is not None:
        info["campaign"] = str(args.campaign)
    executor = (cluster_executor(args.cluster) if args.cluster
                else make_executor(workers=args.workers))
    try:
        outcome = run_calibration(targets, space, settings, args.out, executor=executor,
                                  budget=args.budget, restarts=args.restarts, polish=args.polish,
                                  bootstrap_replicates=args.bootstrap, progress=not args.quiet,
                                  info=info)
    finally:
        executor.close()
    best = outcome.best
    met = [t.met(float(v)) for t, v in zip(targets.targets, best.statistics, strict=True)]
    print(f"calibrate: {len(outcome.history)} evaluations ({outcome.computed} computed, "
          f"{outcome.cached} from the store) in {outcome.elapsed_s:.1f} s; objective "
          f"{outcome.start.objective:.4g} at the start -> {best.objective:.4g}")
    for k, p in enumerate(space.free):
        flag = "" if outcome.identifiability.identifiable[k] else " (not identifiable)"
        print(f"  {p.name} = {best.values[p.name]:.5g} {p.unit}{flag}")
    for group in targets.groups:
        mine = [(t, v, ok) for t, v, ok in zip(targets.targets, best.statistics, met,
                                               strict=True) if t.group == group]
        bands = band_text([{"band": t.band, "unit": t.unit} for t, _, _ in mine])
        print(f"{group}: {sum(ok for *_, ok in mine)} of {len(mine)} met (bands {bands})"
              + (" (each on the page)" if len(mine) > _LISTED else ""))
        for t, v, ok in mine if len(mine) <= _LISTED else ():
            print(f"  {t.name}: paper {t.value:g} ± {t.band:g}, twin {v:.4g} "
                  f"{t.unit}{'' if ok else '  (not met)'}")
    for caveat in outcome_document(outcome)["caveats"]:
        print(f"caution: {caveat}.")
    print(f"page: {outcome.page}")
    return 0
