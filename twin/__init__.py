"""rigtwin's physics: the rig's parameters, damping profiles and its three simulators.

``SIMULATORS`` maps a model name (``rigtwin simulate --model NAME``) to a factory returning a
:class:`rigtwin.twin.signals.Simulator`; ``sim.name`` is the ``source`` its runs carry:

- ``"paper"`` → :class:`rigtwin.twin.paper.PaperModel`, Model 1, the paper's eqs. 2–6
(``paper_model``);
- ``"physical"`` → :class:`rigtwin.twin.physical.PhysicalModel`, Model 2 as a scipy ODE
  (``physical``);
- ``"twin"`` → :class:`rigtwin.twin.pybullet_twin.PyBulletTwin`, Model 2 in PyBullet (``twin``).

:mod:`rigtwin.twin.model2_batch` runs Model 2's robot side over many collision windows at once
(numpy, the twin's step scheme), for identification's inner loop; :mod:`rigtwin.twin.actuator`
holds the optional gearhead friction and EPOS loop terms of Model 2 (docs/actuator.md).

Each factory imports its module only when called, so ``import rigtwin.twin`` loads neither
PyBullet nor scipy, and a model whose module is missing fails only when asked for.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from rigtwin.twin.signals import Simulator, SimulatorFactory

__all__ = ["SIMULATORS", "UnknownSimulatorError", "get_simulator"]


class UnknownSimulatorError(KeyError):
    """No simulator of that name; the message lists the known names."""

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0]) if self.args else ""


def _lazy(module: str, attribute: str) -> SimulatorFactory:
    def factory() -> Simulator:
        made: Any = getattr(importlib.import_module(module), attribute)()
        return made  # type: ignore[no-any-return]

    factory.__doc__ = f"``{module}.{attribute}()``, imported on first use."
    factory.__qualname__ = factory.__name__ = f"make_{attribute}"
    return factory


SIMULATORS: Mapping[str, SimulatorFactory] = MappingProxyType({
    # sorted by name (a test keeps it so)
    "paper": _lazy("rigtwin.twin.paper", "PaperModel"),
    "physical": _lazy("rigtwin.twin.physical", "PhysicalModel"),
    "twin": _lazy("rigtwin.twin.pybullet_twin", "PyBulletTwin"),
})


def get_simulator(name: str) -> Simulator:
    """A new simulator for the model ``name`` (``"paper"``, ``"physical"`` or ``"twin"``).

    Raises :class:`UnknownSimulatorError` naming the known models.
    """
    try:
        factory = SIMULATORS[name]
    except KeyError:
        known = ", ".join(SIMULATORS)
        raise UnknownSimulatorError(
            f"unknown simulator {name!r}; known simulators are {known} (--model)"
        ) from None
    return factory()
