"""One error family per package, and the command line prints both alike."""

from __future__ import annotations

import inspect

import pytest

from rigtwin.pipeline import cli, errors
from rigtwin.twin import errors as twin_errors
from rigtwin.twin.damping import Hyperbolic


def test_every_pipeline_error_is_a_pipeline_error() -> None:
    classes = [c for _, c in inspect.getmembers(errors, inspect.isclass)
               if c.__module__ == errors.__name__]
    assert sorted(c.__name__ for c in classes) == sorted(errors.__all__)
    assert all(issubclass(c, errors.PipelineError) for c in classes)
    assert issubclass(errors.GridError, errors.SweepError)
    assert issubclass(errors.LogRefusedError, errors.LogFormatError)


def test_every_twin_error_is_a_twin_error_and_keeps_its_builtin_base() -> None:
    classes = [c for _, c in inspect.getmembers(twin_errors, inspect.isclass)
               if c.__module__ == twin_errors.__name__]
    assert sorted(c.__name__ for c in classes) == sorted(twin_errors.__all__)
    assert all(issubclass(c, twin_errors.TwinError) for c in classes)
    assert issubclass(twin_errors.ParameterError, ValueError)
    assert issubclass(twin_errors.UnknownSimulatorError, KeyError)
    assert issubclass(twin_errors.IntegrationError, RuntimeError)


def test_the_cli_prints_a_twin_error_as_an_error(monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    def run(_: object) -> int:
        Hyperbolic(eta=-1.0)  # the physics refuses it
        return 0

    monkeypatch.setattr("rigtwin.pipeline.report.plan_cli.run", run)
    assert cli.main(["plan", "dataset", "--out", "plan.toml"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rigtwin: error: hyperbolic profile: eta = -1.0")
