"""The long kill loop, run by hand: ``python -m tests.faults.kill_loop [--kills 30] [COMMAND ...]``.

Each command (ingest, report, identify, sweep) is run again and again into a folder holding an
earlier run of other settings, and killed with SIGKILL after a random delay within one run's
duration; after every kill the folder is checked: the earlier run's outputs or the new run's,
whole (a dataset: every log once, readable, no visible partial file). The fault suite's tests
(``test_rerun_kill.py``, ``test_report_kill.py``, ``test_log_versions.py``) kill at every named
step instead; this loop samples the moments in between. Prints one line per command: kills,
mixed folders found, and how the kills fell (old / new).
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import subprocess
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from rigtwin.pipeline.emulation.logwriters import recording_from_signals, write_rosbag2
from rigtwin.pipeline.errors import PipelineError
from rigtwin.pipeline.storage.dataset import read_logs
from rigtwin.twin.damping import Hyperbolic
from rigtwin.twin.params import RigParams
from rigtwin.twin.physical import simulate_physical
from rigtwin.twin.variation import StrikeVariation
from tests.faults.conftest import REPOSITORY, child_env, rigtwin_cmd
from tests.faults.test_rerun_kill import GRIDS, identify_state, sweep_state
from tests.pipeline.emulated_logs import emulate_dataset
from tests.pipeline.report.report_data import write_dataset

State = Callable[[], str | None]


def _run(cmd: list[str]) -> float:
    started = time.monotonic()
    done = subprocess.run(cmd, cwd=REPOSITORY, env=child_env(), capture_output=True, text=True,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{cmd[3:5]} failed: {done.stderr[-1000:]}")
    return time.monotonic() - started


def _kill_after(cmd: list[str], delay_s: float) -> bool:
    """Run ``cmd``, SIGKILL its process group after ``delay_s``; whether it was killed."""
    proc = subprocess.Popen(cmd, cwd=REPOSITORY, env=child_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        proc.wait(timeout=delay_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return True
    return False


def _loop(name: str, commands: dict[str, list[str]], state: State, kills: int,
          rng: random.Random) -> str:
    """Kill runs of the settings the folder does not hold until ``kills`` kills are made."""
    current = state()
    assert current is not None, f"{name}: the first run left a mixed folder"
    full_s = max(_run(commands[other]) for other in commands if other != current)
    made, mixed, fell = 0, 0, Counter[str]()
    current = state()
    while made < kills:
        target = next(k for k in commands if k != current)
        if not _kill_after(commands[target], rng.uniform(0.0, full_s * 1.1)):
            current = state()
            continue
        made += 1
        after = state()
        if after is None:
            mixed += 1
            fell["mixed"] += 1
        else:
            fell["new" if after == target else "old"] += 1
            current = after
    return f"{name}: {made} kills, {mixed} mixed folders ({dict(fell)})"


def _campaign(root: Path) -> tuple[Path, Path]:
    rig = RigParams()
    entries = []
    for i in range(4):
        signals = simulate_physical(rig, Hyperbolic(eta=1.0),
                                    duration_s=rig.trajectory.duration_for(3),
                                    variation=StrikeVariation(seed=60 + i))
        write_rosbag2(root / "logs" / f"b{i}", recording_from_signals(signals, t0_s=1000.0))
        entries.append(f'[[log]]\npath = "logs/b{i}"\nprofile = "hyperbolic"\neta = 1.0\n')
    manifests = []
    for name, kr in (("a", 8.0), ("b", 8.77)):
        path = root / f"{name}.toml"
        path.write_text(f'[campaign]\nname = "loop"\n\n[rig]\nkr_nm_per_rad = {kr}\n\n'
                        + "\n".join(entries))
        manifests.append(path)
    return manifests[0], manifests[1]


def ingest_loop(root: Path, kills: int, rng: random.Random) -> str:
    first, second = _campaign(root)
    dataset = root / "ds"
    commands = {str(m): rigtwin_cmd("ingest", str(m), "--dataset", str(dataset), "--quiet")
                for m in (first, second)}

    def state() -> str | None:
        visible = [p for p in dataset.rglob("*.partial") if ".rigtwin-tmp" not in p.parts]
        try:
            records = read_logs(dataset)
        except PipelineError:
            return None
        logs = Counter(r.meta.log for r in records)
        if visible or any(n > 1 for n in logs.values()):
            return None
        krs = {r.meta.params["kr_nm_per_rad"] for r in records}
        # a dataset mid-way between two manifests holds some logs of each: each log once, whole
        return str(first if krs == {8.0} else second) if len(krs) == 1 else "partly"

    _run(commands[str(first)])
    return _loop("ingest", {**commands, "partly": commands[str(first)]}, state, kills, rng)


def report_loop(root: Path, kills: int, rng: random.Random) -> str:
    datasets = [write_dataset(root / "d1"), write_dataset(root / "d2", campaign="other",
                                                          scale=1.3)]
    out = root / "report"
    commands = {str(d): rigtwin_cmd("report", str(d), "--out", str(out), "--bootstrap", "50",
                                    "--quiet") for d in datasets}

    def state() -> str | None:
        page = (out / "index.html").read_text()
        trials = (out / "trials.csv").read_text()
        shown = [str(d) for d in datasets if str(d) in page]
        campaign = "other" if ",other," in trials else "known"
        if len(shown) != 1 or (campaign == "other") != (shown[0] == str(datasets[1])):
            return None
        figures = sorted(p.name for p in (out / "figures").iterdir())
        return shown[0] if all(f in page for f in figures) else None

    _run(commands[str(datasets[0])])
    return _loop("report", commands, state, kills, rng)


def identify_loop(root: Path, kills: int, rng: random.Random) -> str:
    datasets = [root / "first", root / "second"]
    emulate_dataset(datasets[0], conditions=(("hyperbolic", 1.0, None),), n_collisions=4, seed=2)
    emulate_dataset(datasets[1], conditions=(("hyperbolic", 0.5, None),), n_collisions=4, seed=3)
    out = root / "fit"
    commands = {str(d): rigtwin_cmd("identify", str(d), "--out", str(out), "--structure",
                                    "viscous", "--params", "kr", "--nuisance", "none",
                                    "--max-nfev", "2", "--workers", "2", "--quiet")
                for d in datasets}
    _run(commands[str(datasets[0])])
    return _loop("identify", commands, lambda: identify_state(out), kills, rng)


def sweep_loop(root: Path, kills: int, rng: random.Random) -> str:
    out = root / "sweep"
    commands = {grid: rigtwin_cmd("sweep", "--grid", grid, "--collisions", "3", "--model",
                                  "paper", "--workers", "2", "--chunk-size", "1", "--out",
                                  str(out), "--quiet", "--replace") for grid in GRIDS}
    _run(commands[GRIDS[0]])
    return _loop("sweep", commands, lambda: sweep_state(out), kills, rng)


LOOPS = {"ingest": ingest_loop, "report": report_loop, "identify": identify_loop,
         "sweep": sweep_loop}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("commands", nargs="*", default=list(LOOPS), choices=list(LOOPS))
    parser.add_argument("--kills", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    for name in args.commands:
        root = Path(tempfile.mkdtemp(prefix=f"rigtwin-kill-loop-{name}-"))
        try:
            print(LOOPS[name](root, args.kills, rng), flush=True)
        finally:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
