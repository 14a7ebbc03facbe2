"""``rigtwin predict --identified DIR --campaign MANIFEST --collisions N --out OUT``: the command
line of :mod:`rigtwin.pipeline.predict.run` (imported when the command runs)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rigtwin.pipeline.errors import PredictError
from rigtwin.pipeline.flags import SEED_MAX, add_quiet, add_workers_or_cluster, count

__all__ = ["configure", "run"]


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--identified", type=Path, required=True, metavar="DIR",
                        help="the folder rigtwin identify --out wrote (identified.toml, "
                             "identification.json with the variation and the covariance)")
    parser.add_argument("--campaign", type=Path, required=True, metavar="MANIFEST",
                        help="campaign.toml whose [[log]] conditions (profile, eta, "
                             "damping_nms_per_rad) are predicted; its [rig] gives the test's "
                             "trajectory, c0, cmax and the nominal kr, cir of the metrics")
    parser.add_argument("--collisions", type=count(2, 10_000), default=20, metavar="N",
                        help="new strikes per condition the intervals are for (default 20)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="folder for predictions.csv, index.html, predict.json: new, empty, "
                             "or an earlier prediction (replaced whole); any other folder is "
                             "refused")
    parser.add_argument("--grid", metavar="SPEC", default=None,
                        help="predict the designs of a sweep grid instead (rigtwin sweep's "
                             "grammar, e.g. eta=0:2:5,cmax=5): each design's hyperbolic "
                             "profile and its two derived constants")
    parser.add_argument("--dataset", type=Path, default=None, metavar="DIR",
                        help="the dataset whose measured values are shown beside the "
                             "predictions (default: the one identify fitted, if it is there)")
    parser.add_argument("--seed", type=count(0, SEED_MAX), default=0, metavar="S",
                        help="seed of the drawn twins and strikes (default 0)")
    parser.add_argument("--draws", type=count(3, 100_000), default=None, metavar="M",
                        help="twins drawn per condition (default 60); the interval's own "
                             "estimate scatters by about 1/sqrt(2(M-1)), so fewer draws give "
                             "wider and less steady intervals")
    add_workers_or_cluster(parser)
    add_quiet(parser)


def run(args: argparse.Namespace) -> int:
    from rigtwin.pipeline.predict.run import predict, summary_lines

    if args.workers is not None and args.workers < 1:
        raise PredictError(f"--workers {args.workers}: must be >= 1")
    options = {"collisions": args.collisions, "out": args.out, "grid": args.grid,
               "seed": args.seed, "dataset": args.dataset, "progress": not args.quiet}
    if args.draws is not None:
        options["draws"] = args.draws
    if args.cluster is None:
        outcome = predict(args.identified, args.campaign, workers=args.workers,
                          **options)
    else:
        from rigtwin.pipeline.cluster import dask_executor

        with dask_executor(args.cluster) as (executor, threads):
            outcome = predict(args.identified, args.campaign, workers=threads,
                              executor=executor, **options)
    n_cond = len(outcome.prediction.conditions)
    print(f"predict: {n_cond} conditions x {args.collisions} strikes x "
          f"{outcome.prediction.n_draws} drawn twins in {outcome.seconds:.1f} s")
    for line in summary_lines(outcome):
        print(line)
    print(f"predict: wrote {outcome.csv}, {outcome.index_html}")
    return 0
