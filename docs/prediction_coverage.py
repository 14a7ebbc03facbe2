"""The coverage of rigtwin's prediction intervals on held-out conditions, counted over seeds.

    python docs/prediction_coverage.py --seeds 505,606,707,808 [--work DIR] [--collisions 20]
        [--etas 0,0.75,1.5] [--holdout eta=0.75] [--variation stiffness=0.08,drag=0.05,offset=0.03]
        [--plant environment_coulomb_nm=none] [--workers 2] [--json FILE] [--reuse-fits]

Per seed: an emulated campaign (``data/make_campaign.py``: the plant, the variation, η × the three
profiles, N strikes a log), ``rigtwin ingest``, ``rigtwin identify --holdout-conditions``; then
from ``identification.json``'s ``"prediction_check"``, per held-out condition, whether its
measured mean peak force and ``Cvr`` lie inside their 95 % prediction intervals (``pi95``: with
the twin's structural misfit on the training conditions; ``twin_pi95``: its own uncertainty
only) and the intervals' half-widths relative to the prediction (for ``Cvr`` the larger side, the
intervals being on the log scale), and whether the identified variation's 95 % intervals hold the
truth. Prints the counted rates and the median and largest half-widths (docs/rig.md, "Predictions
and their check", quotes them). A campaign already made in ``WORK`` with the same settings is
reused (making one takes about 3 min, identifying it about 2 min on 2 cores); ``identify`` runs
again unless ``--reuse-fits`` (then the fits this script made there with the same
``--holdout`` and ``--structure`` are counted again).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
TERMS = {"contact_stiffness_rel_std": "stiffness", "friction_rel_std": "drag",
         "contact_offset_std_rad": "offset"}


def _run(cmd: list[str], log: Path) -> None:
    with log.open("a", encoding="utf-8") as out:
        out.write("$ " + " ".join(cmd) + "\n")
        out.flush()
        done = subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, check=False)
    if done.returncode != 0:
        sys.exit(f"prediction_coverage: {' '.join(cmd)} failed (exit {done.returncode}); "
                 f"see {log}")


def _rigtwin() -> str:
    return str(Path(sys.executable).with_name("rigtwin"))


def campaign(work: Path, seed: int, settings: dict[str, Any]) -> Path:
    """The dataset of seed ``seed``'s campaign in ``work`` (made unless already there)."""
    folder = work / f"c{seed}"
    marker = folder / "settings.json"
    wanted = {**settings, "seed": seed}
    if (folder / "ds").is_dir() and marker.is_file() and json.loads(
            marker.read_text(encoding="utf-8")) == wanted:
        return folder / "ds"
    folder.mkdir(parents=True, exist_ok=True)
    log = folder / "study.log"
    cmd = [sys.executable, str(ROOT / "data" / "make_campaign.py"), "--out", str(folder),
           "--collisions", str(settings["collisions"]), "--etas", settings["etas"],
           "--seed", str(seed), "--variation", settings["variation"]]
    for item in settings["plant"]:
        cmd += ["--plant", item]
    _run(cmd, log)
    if (folder / "ds").exists():
        subprocess.run(["rm", "-rf", str(folder / "ds")], check=True)
    _run([_rigtwin(), "ingest", str(folder / "campaign.toml"), "--dataset", str(folder / "ds")],
         log)
    marker.write_text(json.dumps(wanted), encoding="utf-8")
    return folder / "ds"


def _half(stat: dict[str, Any], key: str, log: bool) -> float:
    lo, hi = (float(v) for v in stat[key])
    p = float(stat["twin_predicted" if key == "twin_pi95" else "predicted"])
    return (max(hi - p, p - lo) if log else (hi - lo) / 2) / p


def tally(doc: dict[str, Any], truth: dict[str, float]) -> dict[str, Any]:
    """One identification.json's held-out conditions and variation, counted."""
    rows = []
    for cond in doc["prediction_check"]["conditions"]:
        for stat in ("peak_force_mean_n", "cvr"):
            s = cond["statistics"][stat]
            m = s["measured"]
            rows.append({"condition": f"{cond['profile']} eta={cond['eta']:g}", "statistic": stat,
                         "predicted": s["predicted"], "measured": m,
                         "inside": s["pi95"][0] <= m <= s["pi95"][1],
                         "inside_twin": s["twin_pi95"][0] <= m <= s["twin_pi95"][1],
                         "half": _half(s, "pi95", stat == "cvr"),
                         "half_twin": _half(s, "twin_pi95", stat == "cvr")})
    variation = {name: {"value": doc["variation"][name]["value"],
                        "ci95": doc["variation"][name]["ci95"], "truth": truth[short],
                        "inside": bool(doc["variation"][name]["ci95"]
                                       and doc["variation"][name]["ci95"][0] <= truth[short]
                                       <= doc["variation"][name]["ci95"][1])}
                 for name, short in TERMS.items()}
    disc = doc.get("discrepancy", {}).get("statistics", {})
    return {"selected": doc.get("selected"), "rows": rows, "variation": variation,
            "discrepancy": {k: {"bias": disc[k]["bias"], "rel_std": disc[k]["rel_std"]}
                            for k in ("peak_force_mean_n", "cvr") if k in disc}}


ESTIMATES = {"contact_stiffness_rel_std": ("contact_stiffness_factor", "contact_stiffness_factor"),
             "friction_rel_std": ("friction_factor", "friction_factor"),
             "contact_offset_std_rad": ("contact_offset_rad", "contact_offset_rad")}
"""Per variation term: the per-strike estimate in ``variation_strikes`` and the emulator's draw."""


def strike_estimates(doc: dict[str, Any], folder: Path, truth: dict[str, float]
                     ) -> dict[str, dict[str, float]]:
    """How the per-strike estimates identify's variation is made of follow the strikes' true
    values (the emulator's draws, regenerated from TRUTH.toml's seeds), per term: the least-squares
    slope on the strike's own value and on the strike before's (each log's mean removed), and the
    standard deviation of what is left."""
    import tomllib

    import numpy as np

    from rigtwin.twin.variation import StrikeVariation

    seeds = {log["path"]: int(log["variation_seed"]) for log in
             tomllib.loads((folder / "TRUTH.toml").read_text(encoding="utf-8"))["log"]}
    strikes = doc.get("variation_strikes", [])
    out: dict[str, dict[str, float]] = {}
    for term, (column, drawn) in ESTIMATES.items():
        est, own, before = [], [], []
        logs = 0
        for name in sorted({s["log"] for s in strikes}):
            rows = [s for s in strikes if s["log"] == name and s[column] is not None
                    and np.isfinite(s[column])]
            if len(rows) < 3 or name not in seeds:
                continue
            n = max(r["collision"] for r in rows)
            draws = StrikeVariation(contact_stiffness_rel_std=truth["stiffness"],
                                    friction_rel_std=truth["drag"],
                                    contact_offset_std_rad=truth["offset"],
                                    seed=seeds[name]).draw(n)
            true = getattr(draws, drawn)
            k = np.array([r["collision"] for r in rows])
            logs += 1
            for values, into in ((np.array([r[column] for r in rows]), est), (true[k], own),
                                 (true[k - 1], before)):
                into.extend((values - values.mean()).tolist())
        if len(est) < 5:
            continue
        A = np.column_stack([own, before])
        coef, *_ = np.linalg.lstsq(A, np.array(est), rcond=None)
        left = np.array(est) - A @ coef
        out[term] = {"slope": float(coef[0]), "slope_before": float(coef[1]),
                     "left_std": float(np.std(left, ddof=2)), "n": len(est),
                     # what the campaign's own strikes spread by, as the estimate sees them
                     "drawn_std": float(np.sqrt(np.sum(np.square(own)) / (len(own) - logs)))}
    return out


USEFUL_HALF = {"peak_force_mean_n": 0.15, "cvr": 0.60}
"""The half-widths (relative to the prediction) within which an interval is still useful."""


def summarise(per_seed: dict[int, dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for stat in ("peak_force_mean_n", "cvr"):
        rows = [r for t in per_seed.values() for r in t["rows"] if r["statistic"] == stat]
        out[stat] = {
            "n": len(rows),
            "inside": sum(r["inside"] for r in rows),
            "inside_twin": sum(r["inside_twin"] for r in rows),
            "median_half": statistics.median(r["half"] for r in rows) if rows else None,
            "max_half": max((r["half"] for r in rows), default=None),
            "useful_half": USEFUL_HALF[stat],
            "within_useful_half": sum(r["half"] <= USEFUL_HALF[stat] for r in rows),
            "median_half_twin": (statistics.median(r["half_twin"] for r in rows) if rows
                                 else None),
            "max_abs_error": max((abs(r["measured"] / r["predicted"] - 1) for r in rows),
                                 default=None)}
    terms = [v for t in per_seed.values() for v in t["variation"].values()]
    out["variation"] = {"n": len(terms), "inside": sum(v["inside"] for v in terms)}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", required=True, help="comma-separated campaign seeds")
    parser.add_argument("--work", type=Path, default=Path("build/prediction-coverage"),
                        help="folder for the campaigns, datasets and fits (default "
                             "build/prediction-coverage)")
    parser.add_argument("--collisions", type=int, default=20,
                        help="strikes a log (default 20)")
    parser.add_argument("--etas", default="0,0.75,1.5",
                        help="the campaign's eta values (default 0,0.75,1.5)")
    parser.add_argument("--holdout", default="eta=0.75",
                        help="rigtwin identify --holdout-conditions (default eta=0.75)")
    parser.add_argument("--variation", default="stiffness=0.08,drag=0.05,offset=0.03",
                        help="the emulated strike-to-strike variation (make_campaign.py "
                             "--variation; default stiffness=0.08,drag=0.05,offset=0.03)")
    parser.add_argument("--plant", action="append", default=None, metavar="KEY=VALUE",
                        help="a plant term of make_campaign.py, repeatable (default "
                             "environment_coulomb_nm=none)")
    parser.add_argument("--structure", default="auto",
                        help="rigtwin identify --structure (default auto)")
    parser.add_argument("--workers", type=int, default=2,
                        help="rigtwin identify --workers (default 2)")
    parser.add_argument("--json", type=Path, default=None,
                        help="also write the per-seed rows and the summary to this file")
    parser.add_argument("--reuse-fits", action="store_true",
                        help="take the fits this script already made in WORK (same holdout "
                             "and structure) instead of identifying again")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    plant = args.plant if args.plant is not None else ["environment_coulomb_nm=none"]
    settings = {"collisions": args.collisions, "etas": args.etas, "variation": args.variation,
                "plant": plant}
    truth = {k: float(v) for k, v in (p.split("=") for p in args.variation.split(","))}
    per_seed: dict[int, dict[str, Any]] = {}
    fitting = {"holdout": args.holdout, "structure": args.structure}
    for seed in seeds:
        dataset = campaign(args.work, seed, settings)
        fit = args.work / f"c{seed}" / "fit"
        marker = args.work / f"c{seed}" / "fit-settings.json"
        if not (args.reuse_fits and marker.is_file()
                and json.loads(marker.read_text(encoding="utf-8")) == fitting):
            marker.unlink(missing_ok=True)
            _run([_rigtwin(), "identify", str(dataset), "--out", str(fit), "--quiet",
                  "--holdout-conditions", args.holdout, "--structure", args.structure,
                  "--workers", str(args.workers)], args.work / f"c{seed}" / "study.log")
            marker.write_text(json.dumps(fitting), encoding="utf-8")
        doc = json.loads((fit / "identification.json").read_text(encoding="utf-8"))
        per_seed[seed] = tally(doc, truth)
        t = per_seed[seed]
        t["strike_estimates"] = strike_estimates(doc, args.work / f"c{seed}", truth)
        print(f"seed {seed}: structure {t['selected']}; the twin's misfit on the training "
              "conditions: " + ", ".join(f"{k} common {v['bias']:+.3f} scatter {v['rel_std']:.3f}"
                                         for k, v in t["discrepancy"].items()), flush=True)
        for r in t["rows"]:
            print(f"  {r['condition']:24s} {r['statistic']:18s} measured {r['measured']:.4g} "
                  f"predicted {r['predicted']:.4g} ±{100 * r['half']:.0f} % "
                  f"{'inside' if r['inside'] else 'OUTSIDE'}  (twin's own ±"
                  f"{100 * r['half_twin']:.0f} % {'inside' if r['inside_twin'] else 'outside'})",
                  flush=True)
    summary = summarise(per_seed)
    print(f"\nseeds {', '.join(map(str, seeds))}; {args.collisions} strikes a condition, "
          f"{args.holdout} held out")
    for stat, label in (("peak_force_mean_n", "mean peak force"), ("cvr", "Cvr")):
        s = summary[stat]
        print(f"{label:16s} inside {s['inside']}/{s['n']} (the twin's own interval "
              f"{s['inside_twin']}/{s['n']}); half-width median {100 * s['median_half']:.1f} %, "
              f"largest {100 * s['max_half']:.1f} % of the prediction (twin's own median "
              f"{100 * s['median_half_twin']:.1f} %), {s['within_useful_half']}/{s['n']} "
              f"within ±{100 * s['useful_half']:.0f} %; largest error "
              f"{100 * s['max_abs_error']:.1f} %")
    v = summary["variation"]
    print(f"variation        {v['inside']}/{v['n']} truths inside their 95 % intervals")
    for seed, t in per_seed.items():
        for term, entry in t["variation"].items():
            if not entry["inside"]:
                drawn = t.get("strike_estimates", {}).get(term, {}).get("drawn_std")
                print(f"  seed {seed}: {term} {entry['value']:.4g} {entry['ci95']} misses the "
                      f"truth {entry['truth']:g}" + ("" if drawn is None else
                                                     f" (its strikes' draws spread {drawn:.4g})"))
    for term in ESTIMATES:
        fits = [t["strike_estimates"][term] for t in per_seed.values()
                if term in t.get("strike_estimates", {})]
        if fits:
            print(f"  per-strike estimates of {term}: slope on the strike's true value "
                  f"{min(f['slope'] for f in fits):.3f}-{max(f['slope'] for f in fits):.3f}, on "
                  f"the strike before's {min(f['slope_before'] for f in fits):+.3f} to "
                  f"{max(f['slope_before'] for f in fits):+.3f}, left "
                  f"{statistics.median(f['left_std'] for f in fits):.4f} (median std)")
    if args.json is not None:
        args.json.write_text(json.dumps({"settings": settings, "seeds": seeds,
                                         "per_seed": per_seed, "summary": summary}, indent=1),
                             encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
