"""``rigtwin ingest``'s command line; the ingest itself is
:func:`rigtwin.pipeline.ingest.batch.ingest`, imported when the command runs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rigtwin.pipeline.errors import IngestError
from rigtwin.pipeline.flags import add_deprecated_alias, add_quiet

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("manifest", type=Path, help="the campaign.toml (docs/logs.md)")
    parser.add_argument("--dataset", type=Path, required=True, help="the Parquet dataset folder")
    parser.add_argument("--rate-hz", type=float, default=1000.0,
                        help="uniform output sample rate [Hz] (default 1000)")
    parser.add_argument("--decode", choices=("bulk", "rosbags"), default="bulk",
                        help="decode bag messages in bulk (default) or one by one with rosbags")
    add_quiet(parser)
    add_deprecated_alias(parser, "--no-progress", "--quiet")


def run(args: argparse.Namespace) -> int:
    from rigtwin.pipeline.ingest.batch import ingest, summary
    from rigtwin.pipeline.storage.manifest import load_manifest

    if not args.rate_hz > 0:
        raise IngestError(f"--rate-hz {args.rate_hz} must be > 0")
    manifest = load_manifest(args.manifest, require_paths=False)
    results = ingest(manifest, args.dataset, rate_hz=args.rate_hz, decode=args.decode,
                     progress=False if args.quiet else None)
    print(summary(results))
    refused = [r for r in results if r.status == "refused"]
    if refused:
        print(f"rigtwin: error: {len(refused)} log{'s' if len(refused) > 1 else ''} refused "
              "(nothing of them was written):", file=sys.stderr)
        for r in refused:
            for problem in r.problems:
                print(f"  {problem}", file=sys.stderr)
        return 1
    return 0
