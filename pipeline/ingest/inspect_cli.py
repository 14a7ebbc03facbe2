"""``rigtwin inspect PATH [--toml]``: what a bag, TDMS or CSV holds and a proposed ``[channels]``
block for the manifest (``rigtwin.pipeline.ingest.inspect``; docs/channels.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path", type=Path, metavar="PATH",
                        help="a rosbag2 folder, .mcap, .bag, .tdms or .csv")
    parser.add_argument("--toml", action="store_true",
                        help="print only the proposed [channels] tables (valid TOML)")
    parser.add_argument("--types", type=Path, nargs="*", default=[], metavar="FILE",
                        help=".msg files for a bag that carries no message definitions")


def run(args: argparse.Namespace) -> int:
    from rigtwin.pipeline.ingest.inspect import inspect_path  # the readers: numpy, rosbags, …

    report = inspect_path(args.path, definitions=tuple(args.types))
    if not args.toml:
        print("\n".join(report.lines))
        for warning in report.warnings:
            print(f"WARNING: {warning}")
        print()
    print(report.toml(), end="")
    return 0
