"""``rigtwin ingest``'s command line; the ingest itself is
:func:`rigtwin.pipeline.ingest.batch.ingest`, imported when the command runs."""

from __future__ import annotations

import argparse
import ctypes
import sys
from pathlib import Path

from rigtwin.pipeline.flags import add_deprecated_alias, add_quiet, number
from rigtwin.pipeline.ingest.limits import RATE_MAX_HZ, RATE_MIN_HZ

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("manifest", type=Path, metavar="MANIFEST",
                        help="the campaign.toml (docs/logs.md)")
    parser.add_argument("--dataset", type=Path, required=True, metavar="DIR",
                        help="the Parquet dataset folder")
    parser.add_argument("--rate-hz", type=number(RATE_MIN_HZ, RATE_MAX_HZ, "Hz"), default=1000.0,
                        metavar="HZ",
                        help="uniform output sample rate [Hz] (default 1000)")
    parser.add_argument("--decode", choices=("bulk", "rosbags"), default="bulk",
                        help="decode bag messages in bulk (default) or one by one with rosbags")
    add_quiet(parser)
    add_deprecated_alias(parser, "--no-progress", "--quiet")


_M_MMAP_THRESHOLD = -3
"""glibc's ``mallopt`` parameter: allocations of at least this many bytes get a mapping of their
own, returned to the system when freed."""


def _arrays_mapped(threshold: int = 1 << 20) -> None:
    """Serve every allocation of ``threshold`` bytes or more (a log's arrays) from its own
    mapping. glibc's default threshold grows to the largest block freed so far (up to 32 MiB),
    so once one array of a long log is freed, the next ones come from the heap, whose freed
    middle the process keeps: its memory then ratchets up stage by stage instead of falling
    when a stage's arrays are freed. Elsewhere than glibc this does nothing."""
    if not sys.platform.startswith("linux"):
        return
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return
    mallopt(_M_MMAP_THRESHOLD, threshold)


def _arrow_from_malloc() -> None:
    """Have pyarrow allocate its buffers (the table's rows as they are written) with the
    system's allocator, so that what it frees goes back to the system by the rule above; its
    own pool (mimalloc) keeps what a log's row groups used, ~50 MB for an hour's log."""
    import pyarrow as pa

    pa.set_memory_pool(pa.system_memory_pool())


def run(args: argparse.Namespace) -> int:
    from rigtwin.pipeline.ingest.batch import ingest, summary
    from rigtwin.pipeline.storage.manifest import load_manifest

    manifest = load_manifest(args.manifest, require_paths=False)
    _arrays_mapped()
    _arrow_from_malloc()
    results = ingest(manifest, args.dataset, rate_hz=args.rate_hz, decode=args.decode,
                     progress=False if args.quiet else None)
    print(summary(results))
    for r in results:
        if r.replaced:
            print(f"rigtwin ingest: note: log {r.entry.path!r}: the earlier version "
                  f"{', '.join(r.replaced)} replaced by {r.key} (its inputs or settings "
                  "changed; one version of each log is kept, docs/logs.md)", file=sys.stderr)
    refused = [r for r in results if r.status == "refused"]
    if refused:
        print(f"rigtwin: error: {len(refused)} log{'s' if len(refused) > 1 else ''} refused "
              "(nothing of them was written):", file=sys.stderr)
        for r in refused:
            for problem in r.problems:
                print(f"  {problem}", file=sys.stderr)
        return 1
    return 0
