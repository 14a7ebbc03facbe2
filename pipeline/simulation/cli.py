"""``rigtwin simulate``: run the twin, the physical ODE or the paper's model into a dataset.

::

    rigtwin simulate [--model twin|physical|paper] [--campaign MANIFEST] [--collisions N]
                     [--seed S] [--independent] [--workers N] [--constants published|derived]
                     [--quiet] --dataset DIR

Without ``--campaign`` it runs the paper's protocol (§VI;
:func:`rigtwin.pipeline.simulation.runs.run_protocol`): the hyperbolic profile at η ∈ {0, 0.5, 1,
1.5}, then the peak and medium constants derived from those runs by the Table I procedure, printed
beside the paper's Table I; ``--constants published`` (the default for ``--model paper``) runs
Table I's measured constants instead, as the paper computed Table II and Fig. 4 with them. With
``--campaign`` it runs that manifest's conditions with its rig
parameters, trajectory and segmentation thresholds
(:func:`rigtwin.pipeline.simulation.runs.run_conditions`). Every run has ``N`` strikes
(``--collisions``) with seeded strike-to-strike variation. By default every profile at one η
meets the same strikes (common random numbers: the hyperbolic-against-constant differences are
then the profiles', not the draws'; with 10 strikes the draws' spread is larger than the twin's
profile effect); ``--independent`` draws each condition on its own, as separate hardware runs
would be. A run already in the dataset is not simulated again, so re-running adds nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rigtwin.pipeline.flags import (
    DEFAULT_WORKERS,
    SEED_MAX,
    WORKERS_MAX,
    add_deprecated_alias,
    add_quiet,
    count,
)
from rigtwin.twin import SIMULATORS

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", choices=list(SIMULATORS), default="twin",
                        help="twin (PyBullet, default), physical (Model 2 ODE) or paper (Model 1)")
    parser.add_argument("--campaign", type=Path, metavar="MANIFEST",
                        help="run this campaign.toml's conditions (default: the paper's protocol)")
    parser.add_argument("--collisions", type=count(1, 10_000), default=10, metavar="N",
                        help="collisions per condition (default 10)")
    parser.add_argument("--seed", type=count(0, SEED_MAX), default=0, metavar="S",
                        help="seed of the strike-to-strike variation (default 0)")
    parser.add_argument("--independent", action="store_true",
                        help="draw each condition's strike-to-strike variation on its own "
                             "(default: every profile at one η meets the same strikes, common "
                             "random numbers, so the profiles' differences are not the draws')")
    parser.add_argument("--workers", type=count(1, WORKERS_MAX), default=DEFAULT_WORKERS,
                        metavar="N", help="conditions simulated in parallel processes (default "
                                          f"{DEFAULT_WORKERS}; 1 = in this process)")
    parser.add_argument("--constants", choices=("published", "derived"), default=None,
                        help="the protocol's constant dampings: Table I's (published; default "
                             "for --model paper, as the paper's Table II) or derived from this "
                             "model's hyperbolic runs (derived; default otherwise)")
    parser.add_argument("--dataset", type=Path, required=True, metavar="DIR",
                        help="the Parquet dataset to add the runs to")
    add_quiet(parser)
    add_deprecated_alias(parser, "--cycles", "--collisions")
    add_deprecated_alias(parser, "--jobs", "--workers")


def run(args: argparse.Namespace) -> int:
    from rigtwin.pipeline.simulation.runs import (
        format_constants,
        format_summary,
        run_conditions,
        run_protocol,
    )
    from rigtwin.pipeline.storage.manifest import load_manifest

    common = {
        "model": args.model, "n_collisions": args.collisions, "seed": args.seed,
        "dataset": args.dataset, "workers": args.workers, "progress": not args.quiet,
        "common_strikes": not args.independent,
    }
    if args.campaign is None:
        published = (args.constants or ("published" if args.model == "paper" else "derived")
                     ) == "published"
        run_with = "Table I's (published)" if published else "the derived ones"
        result = run_protocol(
            **common, published_constants=published,
            on_constants=lambda k: print(
                f"Table I, {args.model} model ({args.collisions} collisions per η); the constant "
                f"profiles run {run_with}:\n{format_constants(k)}", flush=True),
        )
        results = result.runs
        where = "the paper's protocol"
    else:
        manifest = load_manifest(args.campaign)
        results = run_conditions(
            manifest.conditions(), manifest.rig, campaign=manifest.name,
            thresholds=manifest.thresholds, **common,
        )
        where = f"campaign {manifest.name!r} ({args.campaign})"
    written = sum(r.written for r in results)
    print(format_summary(results))
    print(f"{where}, {args.model} model: {len(results)} runs, {written} written to "
          f"{args.dataset}, {len(results) - written} already there")
    return 0
