"""The physics' one exception family: every error :mod:`rigtwin.twin` raises is a ``TwinError``.

Each class also derives from the built-in exception it refines (``ValueError`` for a bad value,
``KeyError`` for an unknown name, ``RuntimeError`` for a failed integration), so code that
catches those keeps working. The command line prints a ``TwinError`` as ``rigtwin: error: …``
with exit status 2, as it does a pipeline error.
"""

from __future__ import annotations

__all__ = [
    "IntegrationError",
    "ParameterError",
    "SignalsError",
    "TwinError",
    "UnknownSimulatorError",
]


class TwinError(Exception):
    """Base of every error the physics raises."""


class ParameterError(TwinError, ValueError):
    """A rig parameter or an override of one is invalid (unknown key, wrong type, out of range)."""


class UnknownSimulatorError(TwinError, KeyError):
    """No simulator of that name; the message lists the known names."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0]) if self.args else ""


class IntegrationError(TwinError, RuntimeError):
    """An ODE solver failed, or the model's phase switches chatter, at the time it names."""


class SignalsError(TwinError, ValueError):
    """A :class:`~rigtwin.twin.signals.Signals` whose columns differ in length."""
