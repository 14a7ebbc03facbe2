"""``rigtwin plan``'s command line; the plan itself is :mod:`rigtwin.pipeline.report.plan`,
imported when the command runs."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", type=Path, metavar="DATASET",
                        help="dataset holding the hyperbolic collisions (rigtwin ingest/simulate)")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE",
                        help="TOML file to write ([[log]] entries of the constant runs)")
    parser.add_argument("--source", default=None,
                        help="source whose hyperbolic collisions to use (default: hardware, "
                             "or the only source)")
    parser.add_argument("--prefix", default="logs",
                        help="folder of the placeholder paths (default: logs)")


def run(args: argparse.Namespace) -> int:
    from rigtwin.pipeline.report.plan import format_value, plan_constants, render_plan, write_plan
    from rigtwin.pipeline.storage.outputs import check_output_file

    check_output_file(args.out, "plan")  # a folder is refused before the plan is computed
    constants, source, c0, campaigns = plan_constants(args.dataset, source=args.source)
    text = render_plan(constants, dataset=str(args.dataset), source=source, c0=c0,
                       campaigns=campaigns, prefix=args.prefix)
    path = write_plan(text, args.out)
    print(f"rigtwin plan: {2 * len(constants)} constant-damping run(s) from {source} "
          f"hyperbolic collisions -> {path}")
    for row in constants.itertuples(index=False):
        print(f"  eta {row.eta:g}: cp {row.cp_nms_per_rad:.3f} (paper "
              f"{format_value(row.paper_cp_nms_per_rad)}), cm {row.cm_nms_per_rad:.3f} "
              f"(paper {format_value(row.paper_cm_nms_per_rad)})")
    return 0
