"""``rigtwin sweep``: search damping-profile designs for the smallest ``Cvr`` (paper §V, eq. 9).

    rigtwin sweep --grid eta=0:2:21,cmax=2:8:7 --collisions 20 --out out/sweep
                  [--campaign MANIFEST] [--model twin|physical|paper] [--seed S]
                  [--workers N | --cluster tcp://HOST:8786] [--chunk-size N]
                  [--variation stiffness=0.05,drag=0.1,offset=0.02] [--independent]
                  [--max-force-n N] [--identified DIR [--pi-designs N] [--pi-draws M]] [--quiet]

Every candidate of the grid (``rigtwin.pipeline.sweep.grid``) is evaluated over ``--collisions``
strikes with seeded strike-to-strike variation, for the hyperbolic profile and its derived constants
(``rigtwin.pipeline.sweep.evaluate``), in content-keyed chunks written atomically as Parquet
(``rigtwin.pipeline.sweep.store``), on this machine's process pool or a Dask cluster
(``rigtwin.pipeline.sweep.executors``); a re-run computes only the missing chunks
(``rigtwin.pipeline.sweep.runner``). The page (``rigtwin.pipeline.sweep.page``) shows ``argmin
Cvr``, the Pareto front of peak force, ``Cvr`` and RMS power, and heat maps over the grid.
Designs whose peak force exceeds the load cell's range (or ``--max-force-n``) are infeasible;
``Cvr`` carries a bootstrap interval and the designs indistinguishable from the best are listed
(``rigtwin.pipeline.sweep.analysis``; ``optimum.json`` and ``designs.csv`` for scripts). With
``--identified`` the sweep runs on the rig ``rigtwin identify`` identified, and the designs that
could be the recommendation carry 95 % prediction intervals that decide their feasibility too
(``rigtwin.pipeline.sweep.identified``). The command prints what it found (:func:`summary`).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from rigtwin.pipeline.errors import ClusterError
from rigtwin.pipeline.flags import (
    SEED_MAX,
    add_deprecated_alias,
    add_quiet,
    add_workers_or_cluster,
    count,
    number,
)
from rigtwin.pipeline.sweep.settings import DEFAULT_CHUNK_SIZE, DEFAULT_MODEL
from rigtwin.twin import SIMULATORS

if TYPE_CHECKING:
    from rigtwin.pipeline.sweep.executors import Executor
    from rigtwin.pipeline.sweep.runner import SweepOutcome

__all__ = ["cluster_executor", "configure", "run", "summary"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--campaign", type=Path, metavar="MANIFEST",
                        help="campaign.toml whose [rig] and [segmentation] the sweep starts from "
                             "(default: docs/rig.md's parameters)")
    parser.add_argument("--grid", required=True, metavar="SPEC",
                        help="NAME=VALUE or NAME=start:stop:count, comma-separated; names: eta, "
                             "c0, cmax, amplitude, frequency (e.g. eta=0:2:21,cmax=2:8:7)")
    parser.add_argument("--collisions", type=count(2, 10_000), default=20, metavar="N",
                        help="collisions (strikes) per candidate and profile (default 20)")
    parser.add_argument("--model", choices=sorted(SIMULATORS), default=DEFAULT_MODEL,
                        help=f"simulator (default {DEFAULT_MODEL}: the PyBullet twin; paper = "
                             "Model 1 through its batched integrator, physical = Model 2 ODE)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="results folder (results/*.parquet, index.html, figures/)")
    add_workers_or_cluster(parser)
    parser.add_argument("--seed", type=count(0, SEED_MAX), default=0, metavar="S",
                        help="sweep seed; each candidate's strikes derive from it and the "
                             "candidate's parameters (default 0)")
    parser.add_argument("--independent", action="store_true",
                        help="draw each candidate's strikes from --seed and its own parameters; "
                             "default: every candidate sees the same strikes (common random "
                             "numbers: at 20 strikes the sampling noise of Cvr is larger than "
                             "the differences between designs)")
    parser.add_argument("--chunk-size", type=count(1, 1_000_000), default=None, metavar="N",
                        help="candidates per result file (default: "
                             + ", ".join(f"{m} {n}" for m, n in DEFAULT_CHUNK_SIZE.items()) + ")")
    parser.add_argument("--variation", default="", metavar="SPEC",
                        help="strike-to-strike standard deviations, e.g. "
                             "stiffness=0.05,drag=0.1,offset=0.02 (the defaults)")
    parser.add_argument("--paper-dt", type=number(1e-5, 1e-2, "s"), default=1e-3, metavar="DT",
                        help="fixed step of the paper model's batched integrator [s] "
                             "(default 1e-3: peak force within 0.005 %% of solve_ivp; larger "
                             "is faster and coarser)")
    parser.add_argument("--max-force-n", type=float, default=None, metavar="N",
                        help="largest peak force a design may reach [N] (any strike, any "
                             "profile), where lower than the campaign's load_cell_range_n "
                             "(default: that range); designs above it are infeasible")
    parser.add_argument("--identified", type=Path, default=None, metavar="DIR",
                        help="run on the rig rigtwin identify --out identified in DIR (its "
                             "identified.toml parameters and identification.json variation, "
                             "not the manifest's and --variation's), with --campaign giving the "
                             "test settings; the designs that could be the recommendation get "
                             "95 %% prediction intervals of Cvr and peak force for "
                             "--collisions new strikes, and one is feasible only when the upper "
                             "end of its peak-force interval is within the force limit")
    parser.add_argument("--pi-designs", type=count(0, 1_000_000), default=None, metavar="N",
                        help="with --identified: the most designs, besides the recommendation, "
                             "that get prediction intervals: those indistinguishable from it, "
                             "then those on the Pareto front, by Cvr (default 24; each costs "
                             "about --pi-draws times its simulated strikes)")
    parser.add_argument("--pi-draws", type=count(3, 100_000), default=None, metavar="M",
                        help="with --identified: twins drawn per design for its prediction "
                             "intervals (default 60, as rigtwin predict); fewer give wider and "
                             "less steady intervals")
    parser.add_argument("--replace", action="store_true",
                        help="replace the results of an earlier sweep with other settings "
                             "(grid, model, strikes, seed…) in --out; without it such a folder "
                             "is refused. A run with the same settings resumes an interrupted "
                             "one without it")
    add_quiet(parser)
    add_deprecated_alias(parser, "--strikes", "--collisions")
    add_deprecated_alias(parser, "--independent-strikes", "--independent")


def cluster_executor(address: str) -> Executor:
    """The Dask back-end (``--cluster``), imported only when asked for: ``dask.distributed``
    takes over a second to import."""
    try:
        from rigtwin.pipeline.sweep.cluster import DaskCluster
    except ImportError as err:
        raise ClusterError("--cluster needs dask.distributed: pip install 'dask[distributed]' "
                           f"(import failed: {err})") from err
    return DaskCluster(address)


def run(args: argparse.Namespace) -> int:
    from rigtwin.pipeline.errors import SweepError
    from rigtwin.pipeline.storage.manifest import load_manifest
    from rigtwin.pipeline.sweep.evaluate import SweepConfig
    from rigtwin.pipeline.sweep.executors import make_executor
    from rigtwin.pipeline.sweep.grid import parse_grid, parse_variation
    from rigtwin.pipeline.sweep.runner import run_sweep

    settings: dict[str, object] = {}
    for flag, value in (("--pi-designs", args.pi_designs), ("--pi-draws", args.pi_draws)):
        if args.identified is None and value is not None:
            raise SweepError(f"{flag}: only with --identified DIR (the prediction intervals "
                             "are of the identified rig); drop it or add --identified")
    if args.identified is not None and args.variation:
        raise SweepError(f"--variation {args.variation!r} with --identified: the sweep runs on "
                         "the variation identified in "
                         f"{args.identified / 'identification.json'}; drop --variation")
    if args.identified is not None and args.model == "paper":
        raise SweepError("--model paper with --identified: Model 1 has no identified "
                         "parameters (identify fits Model 2); use --model twin or physical")
    config = SweepConfig(model=args.model, strikes=args.collisions, seed=args.seed,
                         paper_dt_s=args.paper_dt, variation=parse_variation(args.variation),
                         common_strikes=not args.independent)
    if args.campaign is not None:
        manifest = load_manifest(args.campaign, require_paths=False)
        config = replace(config, rig=manifest.rig, thresholds=manifest.thresholds,
                         campaign=manifest.name)
        settings["campaign"] = str(args.campaign)
    identified = None
    if args.identified is not None:  # a bad folder is refused before any work
        from rigtwin.pipeline.sweep.identified import load_identified

        identified = load_identified(args.identified, manifest if args.campaign else None)
        if args.pi_draws is not None:
            identified = replace(identified, draws=args.pi_draws)
        config = replace(config, rig=identified.rig, variation=identified.variation)
        settings["identified"] = str(args.identified)
        settings["variation (identified)"] = ", ".join(
            f"{k} {getattr(identified.variation, k):.4g}" for k in
            ("contact_stiffness_rel_std", "friction_rel_std", "contact_offset_std_rad"))
    spec = parse_grid(args.grid, base=config.rig)
    executor = (cluster_executor(args.cluster) if args.cluster
                else make_executor(workers=args.workers))
    try:
        outcome = run_sweep(spec, config, args.out, executor=executor,
                            chunk_size=args.chunk_size, progress=not args.quiet,
                            settings=settings, max_force_n=args.max_force_n,
                            replace=args.replace, identified=identified,
                            pi_designs=args.pi_designs)
    finally:
        executor.close()
    rate = outcome.strikes_computed / outcome.elapsed_s if outcome.elapsed_s > 0 else 0.0
    print(
        f"sweep: {spec.size} candidates x {config.strikes} strikes x 3 profiles "
        f"({config.model}, {executor.name}, {executor.workers} worker(s)): "
        f"{len(outcome.computed)} of {len(outcome.chunks)} chunks computed in "
        f"{outcome.elapsed_s:.1f} s ({rate:.0f} strikes/s)"
    )
    for line in summary(outcome):
        print(line)
    return 0


def summary(outcome: SweepOutcome) -> list[str]:
    """What the sweep found, in a few lines for the terminal (the page's first screen)."""
    from rigtwin.pipeline.sweep.analysis import on_edge

    a = outcome.analysis
    lines = [f"feasible: {a.n_feasible} of {a.n_designs} designs, {a.n_infeasible} "
             "infeasible" + (f", {a.n_unmeasured} unmeasured" if a.n_unmeasured else "")
             + f" (peak force of any strike and profile above {a.limit.describe()}"
             + ("; or, checked on the identified rig, the upper end of a profile's peak-force "
                "prediction interval" if a.predicted is not None else "") + ")"]
    best = a.optimum
    if best is None:
        lines.append(f"argmin Cvr: none: {a.note}")
    else:
        params = ", ".join(f"{x.name}={float(best[x.column]):.4g}" for x in outcome.spec.axes)
        lines.append(
            f"argmin Cvr: {params}: Cvr = {float(best['cvr']):.4g} (95 % CI "
            f"{float(best['cvr_ci95_low']):.4g} to {float(best['cvr_ci95_high']):.4g}), "
            f"peak force {float(best['peak_force_mean']):.4g} N (max "
            f"{float(best['design_peak_force_max']):.4g} N), RMS power "
            f"{float(best['rms_power_mean']):.4g} W")
        if a.predicted is not None and bool(best.get("pi_checked")):
            lines.append(
                f"predicted for {int(best['strikes'])} new strikes on the identified rig: Cvr "
                f"{float(best['cvr_predicted']):.4g} (95 % PI {float(best['cvr_pi95_low']):.4g}"
                f" to {float(best['cvr_pi95_high']):.4g}), mean peak force "
                f"{float(best['peak_force_predicted']):.4g} N (95 % PI "
                f"{float(best['peak_force_pi95_low']):.4g} to "
                f"{float(best['peak_force_pi95_high']):.4g} N; upper end over its profiles "
                f"{float(best['design_peak_force_pi95_high']):.4g} N, within the limit)")
        lines.append(f"indistinguishable from it: {len(a.indistinguishable)} of "
                     f"{a.n_feasible} feasible designs, the best included (paired bootstrap "
                     f"of the Cvr difference, 95 %); {len(a.overlapping)} have a Cvr "
                     "interval overlapping its")
        if a.margin_note:
            lines.append(f"note: {a.margin_note}")
        edges = on_edge(outcome.spec, best)
        if edges:
            lines.append(f"note: the optimum is on the grid's edge ({', '.join(edges)}); "
                         "widen that range")
    if a.predicted is not None:
        checked = a.designs[a.designs["pi_checked"]]
        failed = int((~checked["pi_feasible"].astype(bool)).sum())
        lines.append(f"prediction intervals: {len(checked)} designs computed, {failed} "
                     "infeasible by the upper end of their peak-force interval")
        if a.predicted.attrs.get("adequacy_reasons"):
            lines.append("warning: rigtwin identify found that the twin does not explain the "
                         "logs (identification.json's \"adequacy\"): the intervals may miss "
                         "what the rig measures")
        from rigtwin.pipeline.sweep.identified import test_condition_notes
        from rigtwin.twin.params import RigParams

        base = outcome.base or RigParams()
        lines.extend(f"note: {n}" for n in test_condition_notes(a, outcome.spec, base))
    dropped = ", ".join(o.objective for o in a.dropped_objectives)
    over = ", ".join(a.kept_objectives) or "no objective"
    front = (f"Pareto front: {len(a.front)} designs over {over}"
             + (f" (dropped, spread below their noise: {dropped})" if dropped else "")
             if a.n_feasible else "Pareto front: none (no feasible design)")
    lines.append(front + (f"; page: {outcome.page}" if outcome.page is not None else ""))
    return lines
