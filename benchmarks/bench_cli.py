"""Start-up of the command line: ``rigtwin --help`` against a bare interpreter.

- ``cli_help_vs_python_startup``: the wall time of ``rigtwin --help`` (the installed console
  script, a new process each time) ÷ the wall time of ``python -c pass`` with the same
  interpreter, the median of back-to-back pairs measured in this run. Goal ≤ 3: ``--help``
  imports only what it prints (no numpy, pandas, PyBullet, …; the test suite checks the modules).
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


def _rigtwin() -> str:
    beside = Path(sys.executable).with_name("rigtwin")
    if beside.is_file():
        return str(beside)
    found = shutil.which("rigtwin")
    if found is None:
        raise FileNotFoundError("no rigtwin console script beside the interpreter or on PATH; "
                                "install the package (make setup)")
    return found


def _wall_s(command: list[str]) -> float:
    started = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - started


def bench_cli_help(quick: bool) -> dict[str, Any]:
    """Median over back-to-back (python -c pass, rigtwin --help) pairs of the per-pair ratio."""
    repeats = 9 if quick else 31
    help_cmd, bare_cmd = [_rigtwin(), "--help"], [sys.executable, "-c", "pass"]
    _wall_s(help_cmd)  # warm the file cache: the first run reads the modules from disk
    helps, bares, ratios = [], [], []
    for _ in range(repeats):
        bare = _wall_s(bare_cmd)
        help_s = _wall_s(help_cmd)
        bares.append(bare)
        helps.append(help_s)
        ratios.append(help_s / bare)
    return {"value": statistics.median(helps), "unit": "s",
            "baseline": statistics.median(bares), "ratio": statistics.median(ratios),
            "goal": "<= 3"}


BENCHMARKS = [("cli_help_vs_python_startup", bench_cli_help)]
