"""The ``rigtwin`` command line: one subcommand per pipeline stage.

Each subcommand's command line is a module of its stage (``fit/identify_cli.py``,
``report/cli.py``, …) exposing ``configure(parser)`` (adds its arguments) and ``run(args) -> int``
(the exit status); ``run`` imports the stage's implementation when the command runs.
Bad input raises a :class:`~rigtwin.pipeline.errors.PipelineError` (or, from the physics, a
:class:`~rigtwin.twin.errors.TwinError`), printed here as ``rigtwin: error: …`` with exit status
2, and so is an OS error of a write (permission denied, read-only file system, full disk:
:func:`~rigtwin.pipeline.storage.atomic.write_failure`); nothing else is caught, so a bug still
shows its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from pathlib import Path

from rigtwin.pipeline import __version__
from rigtwin.pipeline._stdout import reserve_stdout
from rigtwin.pipeline.errors import PipelineError
from rigtwin.pipeline.storage.atomic import is_write_failure, write_failure
from rigtwin.twin.errors import TwinError

__all__ = ["COMMANDS", "main"]

COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("calibrate", "rigtwin.pipeline.calibrate.cli", "fit the twin to published statistics"),
    ("demo", "rigtwin.pipeline.demo_cli",
     "ingest, identify, simulate and report the shipped campaign"),
    ("identify", "rigtwin.pipeline.fit.identify_cli",
     "fit kr, cir, cie (and more) of the twin to hardware logs"),
    ("ingest", "rigtwin.pipeline.ingest.cli", "read a campaign's rig logs into a Parquet dataset"),
    ("inspect", "rigtwin.pipeline.ingest.inspect_cli",
     "what a bag, TDMS or CSV holds, and a proposed [channels] block"),
    ("plan", "rigtwin.pipeline.report.plan_cli",
     "derive the next constant-damping runs (Table I) from a dataset"),
    ("predict", "rigtwin.pipeline.predict.cli",
     "predict conditions not yet run on the identified twin, with prediction intervals"),
    ("replay", "rigtwin.pipeline.fit.replay_cli",
     "drive the twin with a recorded plate motion and compare"),
    ("report", "rigtwin.pipeline.report.cli",
     "tables, figures and an HTML page from one or more datasets"),
    ("simulate", "rigtwin.pipeline.simulation.cli",
     "run the twin, the physical ODE or the paper's model"),
    ("sweep", "rigtwin.pipeline.sweep.cli",
     "search damping-profile designs for the smallest Cvr (eq. 9)"),
)
"""(name, module, help) of every subcommand, sorted by name."""


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser of ``rigtwin ARGV``: every subcommand is listed, but only the one ``argv`` asks
    for is configured, so ``rigtwin --help`` imports no command module and ``rigtwin CMD --help``
    only CMD's (a command's module imports the numerical stack only when it runs). Without
    ``argv``, every subcommand is configured."""
    parser = argparse.ArgumentParser(
        prog="rigtwin",
        description="Digital twin and data pipeline of the two-motor collision rig.",
    )
    parser.add_argument("--version", action="version", version=f"rigtwin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    wanted = None if argv is None else next((a for a in argv if not a.startswith("-")), "")
    for name, module_name, help_text in COMMANDS:
        command = sub.add_parser(name, help=help_text, description=help_text)
        if wanted is None or name == wanted:
            module = importlib.import_module(module_name)
            module.configure(command)
            command.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    if argv is None:  # run as a program, not called from Python: keep stdout ours alone
        reserve_stdout()
        argv = sys.argv[1:]
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args))
    except (PipelineError, TwinError) as err:
        print(f"rigtwin: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        if not is_write_failure(err):  # anything else is a bug: its traceback shows
            raise
        # a write the system refused that no stage turned into its own error yet
        print(f"rigtwin: error: {write_failure(Path(err.filename or '.'), err)}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rigtwin: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
