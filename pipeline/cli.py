"""The ``rigtwin`` command line: one subcommand per pipeline stage.

Each subcommand lives in the module that does the work; the module exposes
``configure(parser)`` (adds its arguments) and ``run(args) -> int`` (the exit status).
Bad input raises a :class:`~rigtwin.pipeline.errors.PipelineError`, printed here as ``rigtwin:
error: …`` with exit status 2; nothing else is caught, so a bug still shows its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from rigtwin.pipeline import __version__
from rigtwin.pipeline._stdout import reserve_stdout
from rigtwin.pipeline.errors import PipelineError

__all__ = ["COMMANDS", "main"]

COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("calibrate", "rigtwin.pipeline.calibrate.cli", "fit the twin to published statistics"),
    ("demo", "rigtwin.pipeline.demo",
     "ingest, identify, simulate and report the shipped campaign"),
    ("identify", "rigtwin.pipeline.fit.identify",
     "fit kr, cir, cie (and more) of the twin to hardware logs"),
    ("ingest", "rigtwin.pipeline.ingest", "read a campaign's rig logs into a Parquet dataset"),
    ("plan", "rigtwin.pipeline.report.plan",
     "derive the next constant-damping runs (Table I) from a dataset"),
    ("replay", "rigtwin.pipeline.fit.replay",
     "drive the twin with a recorded plate motion and compare"),
    ("report", "rigtwin.pipeline.report.build",
     "tables, figures and an HTML page from one or more datasets"),
    ("simulate", "rigtwin.pipeline.simulation.simulate",
     "run the twin, the physical ODE or the paper's model"),
    ("sweep", "rigtwin.pipeline.sweep",
     "search damping-profile designs for the smallest Cvr (eq. 9)"),
)
"""(name, module, help) of every subcommand, sorted by name."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rigtwin",
        description="Digital twin and data pipeline of the two-motor collision rig.",
    )
    parser.add_argument("--version", action="version", version=f"rigtwin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name, help_text in COMMANDS:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            if err.name == module_name:  # that stage is not part of this build
                continue
            raise
        command = sub.add_parser(name, help=help_text, description=help_text)
        module.configure(command)
        command.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    if argv is None:  # run as a program, not called from Python: keep stdout ours alone
        reserve_stdout()
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args))
    except PipelineError as err:
        print(f"rigtwin: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rigtwin: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
