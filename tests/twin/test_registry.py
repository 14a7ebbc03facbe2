"""The simulator registry: sorted, lazy, and clear about unknown names."""

from __future__ import annotations

import pytest

from rigtwin import twin
from rigtwin.twin import SIMULATORS, UnknownSimulatorError, get_simulator


def test_registry_is_sorted_and_complete() -> None:
    assert list(SIMULATORS) == sorted(SIMULATORS)
    assert set(SIMULATORS) == {"paper", "physical", "twin"}


@pytest.mark.parametrize(("name", "source"), [("physical", "physical"), ("twin", "twin")])
def test_get_simulator_names_its_source(name: str, source: str) -> None:
    sim = get_simulator(name)
    assert sim.name == source
    assert callable(sim)


def test_paper_model_is_registered() -> None:
    assert get_simulator("paper").name == "paper_model"


def test_unknown_simulator_lists_the_known_ones() -> None:
    with pytest.raises(UnknownSimulatorError, match=r"'bogus'.*paper, physical, twin"):
        get_simulator("bogus")
    assert isinstance(UnknownSimulatorError("x"), KeyError)
    assert "SIMULATORS" in (twin.__doc__ or "")
