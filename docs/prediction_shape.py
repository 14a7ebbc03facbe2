"""Whether the prediction intervals have the right shape: the scale each statistic's interval is
on, checked against the drawn twins' own predictive distribution.

    python docs/prediction_shape.py --work DIR --seeds 505,606 [--draws 100] [--json FILE]

A prediction interval is ``centre ± t(0.975, M − 1)·s·√(1 + 1/M)`` over ``M`` drawn twins' values
of a statistic, on the log scale for the spreads (standard deviation, coefficients of variation,
``Cvr``) and on the natural scale for the means (``rigtwin.pipeline.fit.prediction``). Whether
that is the right shape is a question the drawn twins answer on their own: per condition, leave
one draw out, build the interval of the other ``M − 1`` and see on which side, if any, the draw
falls. Right-shaped intervals miss it 2.5 % of the time below and 2.5 % above; an interval on the
wrong scale misses more on one side than on the other.

``WORK`` is the folder of ``docs/prediction_coverage.py`` (its campaigns ``c<seed>`` with their
``fit``); every condition of each campaign's manifest is predicted on its identified twin for as
many strikes a condition as its logs hold (about two minutes a campaign at 100 draws on 2 cores).
Prints, per statistic, profile and scale, the rates below and above, and how much of the draws'
spread is the sampling of the strikes alone (the same twin with its parameters and variation
fixed at their identified values): docs/rig.md, "Predictions and their check", quotes them.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics as st
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from rigtwin.pipeline.fit.discrepancy import LOG_SCALE
from rigtwin.pipeline.fit.identified import load_twin
from rigtwin.pipeline.fit.prediction import (
    STATISTICS,
    Condition,
    predict_conditions,
    predictive_moments,
)
from rigtwin.pipeline.storage.manifest import load_manifest


def misses(values: np.ndarray, log: bool) -> tuple[int, int, int]:
    """``(n, below, above)``: of ``values``' draws, how many fall below and above the 95 %
    prediction interval that :func:`predictive_moments` makes of the others (on the log scale
    for ``log``), as a prediction's own interval is made."""
    v = values[np.isfinite(values)]
    if log:
        v = v[v > 0]
    if len(v) < 4:
        return 0, 0, 0
    below = above = 0
    for k in range(len(v)):
        centre, variance, df = predictive_moments(np.delete(v, k), log)
        half = float(stats.t.ppf(0.975, df)) * math.sqrt(variance)
        x = math.log(v[k]) if log else float(v[k])
        below += int(x < centre - half)
        above += int(x > centre + half)
    return len(v), below, above


def _spread(values: np.ndarray, log: bool) -> float:
    v = values[np.isfinite(values) & ((values > 0) if log else True)]
    return float(np.std(np.log(v) if log else v / np.mean(v), ddof=1)) if len(v) > 2 else math.nan


def campaign_counts(folder: Path, draws: int) -> list[dict[str, Any]]:
    """Per condition of ``folder``'s campaign, statistic and scale: the leave-one-out misses,
    and the draws' spread (log-scale, or relative, standard deviation) with the parameters and
    the variation drawn and with both fixed at their identified values (the sampling of the
    strikes alone)."""
    manifest = load_manifest(folder / "campaign.toml", require_paths=False)
    twin, doc = load_twin(folder / "fit", manifest.rig, manifest.thresholds)
    fixed = replace(twin, keys=(), variation={k: {"value": v.get("value"), "ci95": None}
                                              for k, v in twin.variation.items()})
    strikes = [c["n_strikes"] for part in ("discrepancy", "prediction_check")
               for c in doc.get(part, {}).get("conditions", [])]
    conditions = [Condition(profile=p, eta=e, damping_nms_per_rad=d)
                  for p, e, d in manifest.conditions()]
    n = max(set(strikes), key=strikes.count)
    pred = predict_conditions(twin, conditions, n_strikes=n, draws=draws, discrepancy=False)
    alone = predict_conditions(fixed, conditions, n_strikes=n, draws=draws, discrepancy=False)
    rows = []
    for ci, cond in enumerate(conditions):
        sel = pred.draws[pred.draws["condition"] == ci]
        sel_alone = alone.draws[alone.draws["condition"] == ci]
        for stat, column in STATISTICS.items():
            for scale in ("log", "natural"):
                values = sel[column].to_numpy(float)
                n_, below, above = misses(values, scale == "log")
                rows.append({"campaign": folder.name, "profile": cond.profile, "eta": cond.eta,
                             "statistic": stat, "scale": scale, "interval_scale":
                             "log" if stat in LOG_SCALE else "natural",
                             "n": n_, "below": below, "above": above,
                             "spread": _spread(values, scale == "log"),
                             "spread_sampling_only": _spread(sel_alone[column].to_numpy(float),
                                                             scale == "log")})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True,
                        help="the folder docs/prediction_coverage.py made its fits in")
    parser.add_argument("--seeds", required=True, help="comma-separated campaign seeds")
    parser.add_argument("--draws", type=int, default=100,
                        help="twins drawn per condition (default 100)")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args(argv)
    rows: list[dict[str, Any]] = []
    for seed in (int(s) for s in args.seeds.split(",") if s.strip()):
        folder = args.work / f"c{seed}"
        if not (folder / "fit" / "identification.json").is_file():
            sys.exit(f"prediction_shape: {folder / 'fit'}: no fit; run "
                     f"docs/prediction_coverage.py --work {args.work} --seeds {seed} first")
        found = campaign_counts(folder, args.draws)
        rows.extend(found)
        print(f"seed {seed}: {len({(r['profile'], r['eta']) for r in found})} conditions, "
              f"{args.draws} draws each", flush=True)
    print(f"\n{'statistic':18s} {'profile':16s} {'scale':8s} {'draws':>6s} {'below':>7s} "
          f"{'above':>7s}   (the interval's scale marked *)")
    for stat in STATISTICS:
        for profile in sorted({r["profile"] for r in rows}):
            for scale in ("log", "natural"):
                sel = [r for r in rows if r["statistic"] == stat and r["profile"] == profile
                       and r["scale"] == scale]
                n = sum(r["n"] for r in sel)
                if not n:
                    continue
                mark = "*" if sel[0]["interval_scale"] == scale else " "
                print(f"{stat:18s} {profile:16s} {scale:7s}{mark} {n:6d} "
                      f"{100 * sum(r['below'] for r in sel) / n:6.2f}% "
                      f"{100 * sum(r['above'] for r in sel) / n:6.2f}%")
    print(f"\n{'statistic':18s} {'profile':16s} spread of the draws on the interval's scale, "
          "median over the conditions: all drawn / the strikes' sampling alone")
    for stat in ("peak_force_mean_n", "cvr"):
        for profile in sorted({r["profile"] for r in rows}):
            sel = [r for r in rows if r["statistic"] == stat and r["profile"] == profile
                   and r["scale"] == r["interval_scale"] and math.isfinite(r["spread"])]
            if sel:
                print(f"{stat:18s} {profile:16s} {st.median(r['spread'] for r in sel):.3f} / "
                      f"{st.median(r['spread_sampling_only'] for r in sel):.3f}")
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
