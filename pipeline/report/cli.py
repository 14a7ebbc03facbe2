"""``rigtwin report``'s command line; the report itself is
:func:`rigtwin.pipeline.report.build.make_report`, imported when the command runs."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from rigtwin.pipeline.flags import SEED_MAX, add_quiet, count
from rigtwin.pipeline.report.settings import DEFAULT_BOOTSTRAP, DEFAULT_SEED

__all__ = ["configure", "run"]


BOOTSTRAP_MAX = 100_000
"""The most bootstrap resamples ``--bootstrap`` may ask for (the CIs' Monte Carlo error is far
below their width long before)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("datasets", nargs="+", type=Path, metavar="DATASET",
                        help="dataset folder(s) written by rigtwin ingest / simulate; all of "
                             "them go into the same tables, side by side")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="report folder: new, empty, or an earlier report (replaced "
                             "whole); any other folder is refused")
    parser.add_argument("--bootstrap", type=count(0, BOOTSTRAP_MAX), default=DEFAULT_BOOTSTRAP,
                        metavar="N",
                        help=f"bootstrap resamples per condition for the 95%% CIs of α and β "
                             f"(default {DEFAULT_BOOTSTRAP}; 0: no CIs)")
    parser.add_argument("--seed", type=count(0, SEED_MAX), default=DEFAULT_SEED, metavar="S",
                        help=f"seed of the bootstrap (default {DEFAULT_SEED})")
    parser.add_argument("--no-figures", action="store_true",
                        help="tables and page only, no figures (faster)")
    parser.add_argument("--no-html", action="store_true", help="do not write index.html")
    parser.add_argument("--identified", type=Path, default=None, metavar="DIR",
                        help="the folder rigtwin identify --out wrote (or its "
                             "identification.json), shown first (default: "
                             "one inside a dataset, beside it or in any sibling folder of it; of "
                             "several, the one fitted to the dataset, and a note names the "
                             "others)")
    add_quiet(parser, also="no summary line")



def _command_line(args: argparse.Namespace) -> str:
    """The call in canonical form (every option spelled out), to repeat the report exactly."""
    words = ["rigtwin", "report", *(str(d) for d in args.datasets), "--out", str(args.out),
             "--bootstrap", str(args.bootstrap), "--seed", str(args.seed)]
    words += [flag for flag, on in (("--no-figures", args.no_figures),
                                    ("--no-html", args.no_html)) if on]
    if args.identified is not None:
        words += ["--identified", str(args.identified)]
    return " ".join(shlex.quote(w) for w in words)


def run(args: argparse.Namespace) -> int:
    from rigtwin.pipeline.report.build import make_report, pooling_notes
    from rigtwin.pipeline.report.figures import sorted_sources
    from rigtwin.pipeline.report.verdict import verdict

    command = _command_line(args)
    result = make_report(
        args.datasets, args.out, n_boot=args.bootstrap, seed=args.seed,
        figures=not args.no_figures, html=not args.no_html, command=command,
        progress=not args.quiet, identified=args.identified,
    )
    for note in (*result.notes, *pooling_notes(result.tables.trials)):
        print(f"rigtwin report: note: {note}", file=sys.stderr)
    if not args.quiet:
        trials = result.tables.trials
        n_figures = len(result.figures.main) + len(result.figures.overlays)
        sources = ", ".join(sorted_sources(trials["source"]))
        print(f"rigtwin report: {int(trials['complete'].sum())} complete collision(s) of "
              f"{len(trials)} from {len(args.datasets)} dataset(s) [{sources}] -> {result.out}"
              f" ({len(result.table_paths)} table files, {n_figures} figures"
              f"{', index.html' if result.index_html else ''})")
        found = verdict(result.tables.comparison, sorted_sources(trials["source"]))
        print(f"rigtwin report: {found.lead}")
    return 0
