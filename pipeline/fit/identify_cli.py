"""``rigtwin identify``'s command line: its arguments, and the summary it prints.

The fit itself is :func:`rigtwin.pipeline.fit.identify.identify`, imported when the command runs
(so ``rigtwin --help`` does not load the numerical stack).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rigtwin.pipeline.errors import IdentifyError
from rigtwin.pipeline.fit.parameters import DEFAULT_NUISANCE, DEFAULT_PARAMS, PARAMETERS
from rigtwin.pipeline.flags import DEFAULT_WORKERS, SEED_MAX, WORKERS_MAX, add_quiet, count, number
from rigtwin.twin import REPLAYING

if TYPE_CHECKING:
    from rigtwin.pipeline.fit.result import FitResult

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", type=Path, metavar="DATASET",
                        help="Parquet dataset holding hardware logs")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="output folder (identification.json, identified.toml, the fit "
                             "page)")
    parser.add_argument("--params", default=",".join(DEFAULT_PARAMS), metavar="NAME,...",
                        help="parameters to fit, comma-separated: "
                             + ", ".join(PARAMETERS) + " (default: kr,cir,cie)")
    parser.add_argument("--nuisance", default=",".join(DEFAULT_NUISANCE),
                        metavar="NAME,...|none",
                        help="parameters fitted too but reported apart (identification.json's "
                             "\"nuisance\"), comma-separated, or none to hold them at the "
                             "nominal values (default: kc,dc, the contact law's stiffness and "
                             "damping)")
    parser.add_argument("--structure", default="auto", metavar="auto|all|NAME,...",
                        help="actuator structures to fit and compare: auto (viscous, "
                             "coulomb, stribeck, loop, full; the simplest within noise of the "
                             "best on the held-out collisions is selected, the best-scoring one "
                             "when those disagree on kr, cir or cie), all (those and "
                             "smooth, dahl, smooth_loop: the smooth and dynamic friction laws) or "
                             "NAME[,NAME...] (default: auto; docs/actuator.md)")
    parser.add_argument("--holdout", type=number(0.0, 0.9), default=0.2, metavar="F",
                        help="fraction of each log's collisions held out for validation "
                             "(default 0.2)")
    parser.add_argument("--holdout-conditions", metavar="SPEC", default=None,
                        help="leave whole conditions out of the fit and check the identified "
                             "twin's 95 %% prediction intervals on them: comma-separated "
                             "selectors key=value with key eta, profile or damping, parts of one "
                             "selector joined by + (e.g. eta=1.5; profile=peak_constant+eta=1); "
                             "identification.json's \"prediction_check\"")
    parser.add_argument("--logs", nargs="+", default=[], metavar="LOG",
                        help="only these logs (manifest path or content key)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=count(1, WORKERS_MAX), default=DEFAULT_WORKERS,
                       metavar="N",
                       help=f"local worker processes (default {DEFAULT_WORKERS}; 1 = in this "
                            "process). Work is split by collision windows, not by logs: each "
                            "evaluation's windows are cut into N shards of equal samples, so one "
                            "long log uses every worker (docs/rig.md, \"Where the work runs\")")
    where.add_argument("--cluster", metavar="ADDRESS",
                       help="Dask scheduler to run the shards on, e.g. tcp://10.0.0.5:8786, as "
                            "many as its workers have threads (every worker needs rigtwin "
                            "installed)")
    parser.add_argument("--seed", type=count(0, SEED_MAX), default=0, metavar="S",
                        help="seed of the held-out split (default 0)")
    parser.add_argument("--model", default="twin", choices=list(REPLAYING),
                        help="the model fitted on the robot side (default: the PyBullet twin)")
    parser.add_argument("--max-nfev", type=count(1, 1_000_000), default=None, metavar="N",
                        help="stop after this many evaluations (reported as not converged)")
    add_quiet(parser)


def structure_table(result: FitResult) -> list[str]:
    """The structure comparison as printed lines (none when one structure was fitted): per
    candidate its parameters, held-out errors, BIC, whether it is within noise of the best, and
    a loop's integers."""
    if len(result.structures) <= 1:
        return []
    lines = [f"  {'structure':10s} {'params':>6s} {'NRMSE(θr)':>10s} {'NRMSE(F)':>9s} "
             f"{'|peak| %':>9s} {'BIC':>12s}  within noise"]
    for name, e in result.structures.items():
        h = e["held_out"]
        vb = e.get("versus_best") or {}
        mark = "selected" if name == result.selected else (
            "yes" if vb.get("within_noise") else "no")
        loop = e.get("loop") or {}
        integers = (f"  (delay {loop['controller_delay_periods']}, average "
                    f"{loop['velocity_average_samples']})" if loop else "")
        lines.append(f"  {name:10s} {e['n_parameters']:>6d} "
                     f"{h.get('nrmse_theta_r', float('nan')):>10.4f} "
                     f"{h.get('nrmse_force', float('nan')):>9.4f} "
                     f"{h.get('peak_force_error_pct', float('nan')):>9.2f} "
                     f"{e['criterion']['bic']:>12.1f}  {mark}{integers}")
    return lines


def adequacy_lines(adequacy: dict[str, Any]) -> list[str]:
    """The verdict in plain words when the twin does not explain the logs (none when it
    does)."""
    if not adequacy or adequacy.get("adequate", True):
        return []
    affected = ", ".join(adequacy.get("affected", [])) or "the fitted parameters"
    lines = [f"identify: WARNING: the twin does not explain these logs; {affected} may be "
             "biased, and their 95 % intervals are widened by the spread the evidence shows "
             "(identification.json \"adequacy\"):"]
    lines += [f"identify:   - {reason}" for reason in adequacy.get("reasons", [])]
    return lines


def _print_summary(result: FitResult, out: Path) -> None:
    if result.selected:
        print(f"identify: structure {result.selected} selected")
    print(f"identify: {result.problem.n_train} collisions from {len(result.problem.logs)} logs, "
          f"{'converged' if result.converged else 'NOT converged'} after {result.nfev} "
          f"evaluations ({result.seconds:.1f} s): cost {result.initial_cost:.4g} → "
          f"{result.cost:.4g}")
    for key, e in result.entries().items():
        ci = e["ci95"]
        text = f"[{ci[0]:.4g}, {ci[1]:.4g}]" if ci else f"not identifiable: {e.get('reason')}"
        role = " (nuisance)" if key in result.nuisance else ""
        print(f"  {key + role:40s} {e['initial']:>10.4g} → {e['value']:<10.4g} 95 % CI {text}")
    v = result.validation
    if v.get("n_collisions"):
        f = v["nrmse"]["force"]
        pk = v["peak_force_error_pct"]
        print(f"  held out: {v['n_collisions']} collisions, NRMSE(F) {f['before']['mean']:.3f} → "
              f"{f['after']['mean']:.3f}, |peak-force error| {pk['before']['mean_abs']:.1f} % → "
              f"{pk['after']['mean_abs']:.1f} %")
    for line in structure_table(result):
        print(line)
    held = result.confirmation.get("held_out")
    if held:
        print(f"  confirmed by the PyBullet twin ({result.confirmation['twin_runs']} replays): "
              f"held-out NRMSE(θr) {held['theta_r']['mean']:.3f}, NRMSE(F) "
              f"{held['force']['mean']:.3f}, |peak-force error| "
              f"{held['peak_force_error_pct']['mean_abs']:.1f} %")
    for warning in result.warnings:
        print(f"identify: note: {warning}", file=sys.stderr)
    note = result.selection.get("undecided_note")
    if note:
        print(f"identify: note: {note}", file=sys.stderr)
    for line in adequacy_lines(result.adequacy):
        print(line, file=sys.stderr)
    print(f"identify: wrote {out / 'identification.json'}, {out / 'identified.toml'}, "
          f"{out / 'index.html'}")


def predictive_summary(result: FitResult) -> list[str]:
    """The identified variation and the held-out conditions' check, for the terminal."""
    lines = []
    terms = result.predictive.get("variation", {})
    if terms:
        lines.append("  strike-to-strike variation (95 % CI):")
        for name, t in terms.items():
            ci = t.get("ci95")
            if ci is None or t["value"] is None:
                lines.append(f"    {name:28s} not identified (too few strikes per log)")
                continue
            lines.append(f"    {name:28s} {t['value']:.3g} {t['unit']} "
                         f"[{ci[0]:.3g}, {ci[1]:.3g}]")
    terms = result.predictive.get("discrepancy", {}).get("statistics", {})
    for stat in ("peak_force_mean_n", "cvr"):
        t = terms.get(stat)
        if t and t.get("n_conditions"):
            lines.append(f"  the twin's misfit on {t['n_conditions']} training conditions, "
                         f"{stat}: common {t['bias']:+.3g} (± {t['bias_se']:.2g}), scatter "
                         f"{t['rel_std']:.3g} ({t['scale']}; in the prediction intervals)")
    check = result.predictive.get("prediction_check")
    if check:
        for c in check["conditions"]:
            for stat in ("peak_force_mean_n", "cvr"):
                s = c["statistics"][stat]
                lines.append(f"  held out {c['profile']} η={c['eta']:g}: {stat} measured "
                             f"{s['measured']:.4g}, predicted {s['predicted']:.4g} "
                             f"[{s['pi95'][0]:.4g}, {s['pi95'][1]:.4g}] "
                             f"{'inside' if s['inside'] else 'OUTSIDE'}")
    return lines


def run(args: argparse.Namespace) -> int:
    from rigtwin.pipeline.fit.identify import identify

    if args.workers < 1:
        raise IdentifyError(f"--workers {args.workers}: must be >= 1")
    result = identify(args.dataset, args.out, params=args.params, nuisance=args.nuisance,
                      structure=args.structure, holdout=args.holdout, logs=args.logs,
                      workers=args.workers, cluster=args.cluster, seed=args.seed,
                      model=args.model, max_nfev=args.max_nfev, progress=not args.quiet,
                      holdout_conditions=args.holdout_conditions)
    _print_summary(result, args.out)
    for line in predictive_summary(result):
        print(line)
    return 0
