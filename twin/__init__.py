"""rigtwin's physics: the rig's parameters, damping profiles and its three simulators.

``SIMULATORS`` is rigtwin's one registry of models: it maps a model name (:class:`Model`,
``rigtwin simulate --model NAME``) to a :class:`SimulatorEntry`, a factory returning a
:class:`rigtwin.twin.signals.Simulator` that also says which ``source`` its runs carry (the
simulator's ``name``) and whether it can replay a log (a prescribed plate and a given start):

- ``"paper"`` → :class:`rigtwin.twin.paper.PaperModel`, Model 1, the paper's eqs. 2–6
  (source ``paper_model``);
- ``"physical"`` → :class:`rigtwin.twin.physical.PhysicalModel`, Model 2 as a scipy ODE
  (``physical``; replays);
- ``"twin"`` → :class:`rigtwin.twin.pybullet_twin.PyBulletTwin`, Model 2 in PyBullet (``twin``;
  replays).

:mod:`rigtwin.twin.model2_batch` runs Model 2's robot side over many collision windows at once
(numpy, the twin's step scheme), for identification's inner loop; :mod:`rigtwin.twin.actuator`
holds the optional gearhead friction and EPOS loop terms of Model 2 (docs/actuator.md).

Each factory imports its module only when called, so ``import rigtwin.twin`` loads neither
numpy, PyBullet nor scipy (the command line's ``--help`` reads the names from here).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from enum import StrEnum
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, NamedTuple

from rigtwin.twin.errors import UnknownSimulatorError

if TYPE_CHECKING:
    from rigtwin.twin.signals import Simulator

__all__ = [
    "REPLAYING",
    "SIMULATORS",
    "Model",
    "SimulatorEntry",
    "UnknownSimulatorError",
    "get_simulator",
]


class Model(StrEnum):
    """The name of a model of the rig (``--model``)."""

    PAPER = "paper"
    PHYSICAL = "physical"
    TWIN = "twin"


class SimulatorEntry(NamedTuple):
    """One registered model: ``entry()`` makes its simulator (``module.attribute()``, the module
    imported on first use); ``source`` is that simulator's ``name``, the ``source`` of its runs;
    ``replays`` says whether it takes a recorded plate motion and a start state (``prescribed=``,
    ``initial=``), as ``rigtwin replay`` and ``rigtwin identify`` need.

    A named tuple rather than a dataclass: the command line reads the registry for ``--help``,
    and ``dataclasses`` alone would add a third to its start-up.
    """

    module: str
    attribute: str
    source: str
    replays: bool

    def __call__(self) -> Simulator:
        made: Any = getattr(importlib.import_module(self.module), self.attribute)()
        return made  # type: ignore[no-any-return]


SIMULATORS: Mapping[Model, SimulatorEntry] = MappingProxyType({
    # sorted by name (a test keeps it so)
    Model.PAPER: SimulatorEntry(module="rigtwin.twin.paper", attribute="PaperModel",
                                source="paper_model", replays=False),
    Model.PHYSICAL: SimulatorEntry(module="rigtwin.twin.physical", attribute="PhysicalModel",
                                   source="physical", replays=True),
    Model.TWIN: SimulatorEntry(module="rigtwin.twin.pybullet_twin", attribute="PyBulletTwin",
                               source="twin", replays=True),
})

REPLAYING: tuple[Model, ...] = tuple(name for name, entry in SIMULATORS.items() if entry.replays)
"""The models that can replay a log (``rigtwin replay --model``, ``rigtwin identify --model``)."""


def get_simulator(name: str) -> Simulator:
    """A new simulator for the model ``name`` (``"paper"``, ``"physical"`` or ``"twin"``).

    Raises :class:`UnknownSimulatorError` naming the known models.
    """
    try:
        entry = SIMULATORS[Model(name)]
    except ValueError:
        known = ", ".join(SIMULATORS)
        raise UnknownSimulatorError(
            f"unknown simulator {name!r}; known simulators are {known} (--model)"
        ) from None
    return entry()
