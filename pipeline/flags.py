"""Command-line spellings shared by the commands: ``--quiet``, and the old names of renamed flags.

Every count and number a command takes has a range, checked when the command line is read
(:func:`count`, :func:`number`): a value outside it is an exit-2 error naming the flag and the
range, before any work starts.

Every command spells a concept the same way: ``--workers`` (processes), ``--collisions`` (strikes
per condition or design), ``--quiet`` (no progress display; progress shows only on a terminal
anyway) and ``--independent`` (each condition or design draws its own strikes). The spellings
they replace (``--jobs``, ``--cycles``, ``--strikes``, ``--no-progress``,
``--independent-strikes``) are still accepted for one release, with a note on stderr.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["DEFAULT_WORKERS", "SEED_MAX", "WORKERS_MAX", "add_deprecated_alias", "add_quiet",
           "add_workers_or_cluster", "count", "number"]

DEFAULT_WORKERS = 2
"""``--workers``' default in every command that has it: the machine's two cores are the
setting the benchmarks and the README's timings assume."""
WORKERS_MAX = 1024
"""The most processes ``--workers`` may ask for."""
SEED_MAX = 2**32 - 1
"""The largest ``--seed`` (seeds are 0 … 2³² − 1, what every random generator used accepts)."""

QUIET_HELP = "no progress display (it shows only on a terminal anyway)"


class _DeprecatedAlias(argparse.Action):
    """An old spelling: stores into the new flag's destination and says so on stderr."""

    def __init__(self, option_strings: Sequence[str], dest: str, *, new: str,
                 **kwargs: Any) -> None:
        super().__init__(option_strings, dest, **kwargs)
        self.new = new

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: str | Sequence[Any] | None, option_string: str | None = None) -> None:
        print(f"rigtwin: {option_string} is deprecated; use {self.new}", file=sys.stderr)
        setattr(namespace, self.dest, self.const if self.nargs == 0 else values)


def add_quiet(parser: argparse.ArgumentParser, *, also: str = "") -> None:
    """``--quiet``: no progress display (``also``: what else it leaves out, e.g. a summary)."""
    parser.add_argument("--quiet", action="store_true",
                        help=QUIET_HELP if not also else f"{QUIET_HELP}; {also}")


def add_workers_or_cluster(parser: argparse.ArgumentParser) -> None:
    """``--workers N`` (local processes, :data:`DEFAULT_WORKERS` by default) or ``--cluster
    ADDRESS`` (a Dask scheduler), one or the other."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=count(1, WORKERS_MAX), default=DEFAULT_WORKERS,
                       metavar="N",
                       help=f"local worker processes (default {DEFAULT_WORKERS}; 1 = in this "
                            "process)")
    where.add_argument("--cluster", metavar="ADDRESS",
                       help="Dask scheduler to run on, e.g. tcp://10.0.0.5:8786")


def add_deprecated_alias(parser: argparse.ArgumentParser, old: str, new: str) -> None:
    """Accept ``old`` as a hidden spelling of the flag ``new`` (already added to ``parser``).

    A switch (``store_true``) stays a switch; a flag with a value keeps its type and metavar.
    """
    action = parser._option_string_actions[new]
    if action.nargs == 0:
        parser.add_argument(old, action=_DeprecatedAlias, new=new, dest=action.dest, nargs=0,
                            const=action.const, help=argparse.SUPPRESS)
        return
    value: dict[str, Any] = {"metavar": action.metavar}
    if action.type is not None:
        value["type"] = action.type
    parser.add_argument(old, action=_DeprecatedAlias, new=new, dest=action.dest,
                        help=argparse.SUPPRESS, **value)


def _ranged(convert: Callable[[str], Any], what: str, low: float, high: float,
            span: str) -> Callable[[str], Any]:
    """An argparse ``type`` converting with ``convert`` and refusing a value outside
    ``[low, high]`` (``span`` says the range in words)."""

    def parse(text: str) -> Any:
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {what} (allowed: {span})") from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f"{text} is outside the allowed range, {span}")
        return value

    parse.__name__ = what.split()[-1]
    return parse


def count(low: int, high: int) -> Callable[[str], int]:
    """An argparse ``type``: a whole number from ``low`` to ``high`` (a value outside it is an
    error naming the range)."""
    parse: Callable[[str], int] = _ranged(int, "a whole number", low, high, f"{low} to {high}")
    return parse


def number(low: float, high: float, unit: str = "") -> Callable[[str], float]:
    """An argparse ``type``: a finite number from ``low`` to ``high`` (in ``unit``)."""
    span = f"{low:g} to {high:g}" + (f" {unit}" if unit else "")
    parse: Callable[[str], float] = _ranged(float, "a number", low, high, span)
    return parse
