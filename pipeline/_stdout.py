"""Keep C libraries' chatter off the program's standard output.

PyBullet prints ``pybullet build time: …`` with C's ``printf`` on every connect and disconnect;
the text sits in the C library's stdout buffer and lands on file descriptor 1 whenever that
buffer is flushed (often at exit), in the middle of what the program printed. That corrupts
machine-readable output (``benchmarks/run.py --json``, tables piped to a file).

:func:`reserve_stdout` gives Python's ``sys.stdout`` a private duplicate of the real standard
output and points file descriptor 1 (what C code writes to) at standard error: the program's
own output stays clean, and the chatter is still visible on the terminal.
"""

from __future__ import annotations

import io
import os
import sys

__all__ = ["reserve_stdout"]

_done = False


def reserve_stdout() -> None:
    """Route C-level writes to fd 1 onto stderr; Python's prints keep the real stdout."""
    global _done
    if _done:
        return
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, io.UnsupportedOperation):  # captured (pytest) or closed
        return
    if fd != 1:
        return
    stream = sys.stdout
    stream.flush()
    line_buffering = bool(getattr(stream, "line_buffering", False))
    private = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = io.TextIOWrapper(
        os.fdopen(private, "wb"),
        encoding=stream.encoding,
        errors=stream.errors,
        line_buffering=line_buffering,
        write_through=True,
    )
    _done = True
