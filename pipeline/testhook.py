"""The kill tests' hook: a command stops itself at a named point, so a test kills it exactly there.

With the environment variable ``RIGTWIN_TEST_PAUSE_AT`` naming a point, :func:`pause_point`
stops the process that reaches it with ``SIGSTOP``: the test sees the stop (an event, not a guessed
delay) and kills it. The points are the steps of the atomic writes
(:mod:`rigtwin.pipeline.storage.atomic`) and a few of the commands' own. It stops the command's
own process only: pool workers unset it when they start (:mod:`rigtwin.pipeline.pool`), since a
worker stopped at a point would leave the command waiting for its task instead. Not part of the
API.
"""

from __future__ import annotations

import os
import signal

__all__ = ["PAUSE_AT_ENV", "pause_point"]

PAUSE_AT_ENV = "RIGTWIN_TEST_PAUSE_AT"


def pause_point(point: str) -> None:
    """Stop this process with ``SIGSTOP`` if ``RIGTWIN_TEST_PAUSE_AT`` is ``point``.

    Read at every call (one dictionary look-up), so a test process can arm it between writes.
    """
    if os.environ.get(PAUSE_AT_ENV) == point:
        os.kill(os.getpid(), signal.SIGSTOP)
