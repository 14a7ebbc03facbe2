"""The one progress display of every command: a tqdm bar on stderr, on a terminal only.

A stage that can show progress takes ``progress: bool`` (``False`` from ``--quiet``); the bar is
drawn only when that is true *and* stderr is a terminal, so logs and pipes never fill with bars.
A bar that is not drawn takes the same calls (``update``, ``set_postfix``, ``close``) and does
nothing, so callers need no ``if``.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import Any, TypeVar

from tqdm import tqdm

__all__ = ["progress_bar"]

T = TypeVar("T")


def _on_terminal() -> bool:
    isatty = getattr(sys.stderr, "isatty", None)
    return bool(isatty is not None and isatty())


def progress_bar(
    iterable: Iterable[T] | None = None,
    *,
    desc: str,
    unit: str,
    show: bool,
    total: int | None = None,
    initial: int = 0,
    leave: bool = True,
    smoothing: float = 0.3,
) -> tqdm[T]:
    """A tqdm bar over ``iterable`` (or counting to ``total``) on stderr, drawn only when ``show``
    and stderr is a terminal."""
    options: dict[str, Any] = {"desc": desc, "unit": unit, "total": total, "initial": initial,
                               "leave": leave, "smoothing": smoothing, "file": sys.stderr,
                               "dynamic_ncols": True, "disable": not (show and _on_terminal())}
    return tqdm(iterable, **options)
