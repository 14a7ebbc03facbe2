"""``rigtwin demo``'s command line; the demo itself is :func:`rigtwin.pipeline.demo.demo`,
imported when the command runs."""

from __future__ import annotations

import argparse
from pathlib import Path

from rigtwin.pipeline.errors import DemoError
from rigtwin.pipeline.fit.parameters import DEFAULT_PARAMS
from rigtwin.pipeline.flags import DEFAULT_WORKERS, WORKERS_MAX, add_quiet, count

__all__ = ["configure", "run"]

def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="output folder (dataset-hardware/, identify/, dataset-twin/, "
                             "report/)")
    parser.add_argument("--campaign", type=Path, default=None, metavar="MANIFEST",
                        help="another campaign.toml (default: the shipped data/campaign)")
    parser.add_argument("--params", default=",".join(DEFAULT_PARAMS), metavar="NAME,...",
                        help=f"parameters to identify (default {','.join(DEFAULT_PARAMS)}; the "
                             "contact's kc, dc are fitted too, as rigtwin identify's nuisance "
                             "parameters)")
    parser.add_argument("--workers", type=count(1, WORKERS_MAX), default=DEFAULT_WORKERS,
                        metavar="N", help="processes for identification and twin runs (default "
                                          f"{DEFAULT_WORKERS}; 1 = in this process)")
    add_quiet(parser)


def run(args: argparse.Namespace) -> int:
    from rigtwin.pipeline.demo import demo

    if args.workers < 1:
        raise DemoError(f"--workers {args.workers}: must be >= 1")
    demo(args.out, campaign=args.campaign, params=args.params, workers=args.workers,
         progress=not args.quiet)
    return 0

