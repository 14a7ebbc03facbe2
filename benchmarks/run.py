"""Run rigtwin's benchmarks: one JSON object a line, each ratio measured in this same run.

    python benchmarks/run.py [--quick] [--json] [--only NAME[,NAME...]]

Every benchmark module ``benchmarks/bench_*.py`` exposes ``BENCHMARKS``: a sequence of
``(name, function)``; ``function(quick: bool) -> dict`` returns ``{"value", "unit", "baseline",
"ratio", "goal"}`` (``baseline`` is what the value was measured against in the same process, and
``goal`` a string such as ``"<= 2.0"``). These machines are shared and noisy: only ratios against
a baseline measured in the same run mean anything, so no benchmark reports a bare time as its
verdict, and none of them is asserted in the test suite.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import traceback
from pathlib import Path

from rigtwin.pipeline._stdout import reserve_stdout

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))


def _met(ratio: float | None, goal: str) -> bool | None:
    if ratio is None or not goal:
        return None
    op, _, number = goal.partition(" ")
    target = float(number)
    return ratio <= target if op == "<=" else ratio >= target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller problem sizes (for CI)")
    parser.add_argument("--json", action="store_true", help="JSON lines only, no table")
    parser.add_argument("--only", default="", help="comma-separated benchmark names")
    args = parser.parse_args(argv)
    reserve_stdout()  # PyBullet's banner goes to stderr, not between the JSON lines
    only = {name for name in args.only.split(",") if name}

    failed = False
    for module_path in sorted(HERE.glob("bench_*.py")):
        module = importlib.import_module(module_path.stem)
        for name, function in module.BENCHMARKS:
            if only and name not in only:
                continue
            try:
                result = function(args.quick)
            except Exception:  # a broken benchmark is reported, the others still run
                traceback.print_exc()
                result = {"value": None, "unit": "", "baseline": None, "ratio": None, "goal": ""}
                failed = True
            row = {"name": name, **result}
            row["met"] = _met(row.get("ratio"), str(row.get("goal", "")))
            if args.json:
                print(json.dumps(row), flush=True)
            else:
                print(
                    f"{name:34s} ratio={row['ratio']!s:>10.10s} goal {row['goal']:>7s} "
                    f"value={row['value']!s:.12s} {row['unit']}  "
                    f"{'met' if row['met'] else 'NOT MET' if row['met'] is False else ''}",
                    flush=True,
                )
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
