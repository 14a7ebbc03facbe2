"""rigtwin: a PyBullet digital twin of a two-motor collision rig, and the pipeline that turns the
rig's recorded trials into identified parameters and reports.

The physics is :mod:`rigtwin.twin` (parameters, damping profiles, the paper's model, the physical
ODE and the PyBullet twin); files, metrics, identification and reports are
:mod:`rigtwin.pipeline`. See ``docs/architecture.md`` for how the two fit together.

The Python API, here at the root (implemented in :mod:`rigtwin.pipeline.api`):
:func:`ingest` (rig logs → dataset), :func:`load` (a dataset's logs or its per-collision
table), :func:`identify` (the twin's parameters with 95 % intervals), :func:`predict` (what the
rig will measure under conditions not yet run, with 95 % prediction intervals), :func:`report`,
:func:`replay`, :func:`simulate`. ``import rigtwin`` alone loads none of them (nor numpy,
pandas or PyBullet); the first use of a name imports what it needs. Example::

    import rigtwin

    rigtwin.ingest("data/campaign/campaign.toml", "ds")
    fit = rigtwin.identify("ds", params=("kr", "cir", "cie"))
    print(fit.parameters["kr_nm_per_rad"]["ci95"])
    rigtwin.report("ds", "report")
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["__version__", "identify", "ingest", "load", "predict", "replay", "report",
           "simulate"]

__version__ = "0.1.0"
"""The one place the version is written (pyproject.toml reads it from here). Reading it from the
installed metadata instead would cost every command a third of its start-up (importlib.metadata)."""

_API = frozenset({"identify", "ingest", "load", "predict", "replay", "report", "simulate"})


def __getattr__(name: str) -> Any:
    """The API's functions, imported on first use (so ``import rigtwin`` and ``rigtwin --help``
    stay free of the numerical stack). Imported by name rather than by an import statement: the
    pipeline's modules import this root for its version, and the layer contracts forbid the
    lower stages to reach the API through it."""
    if name in _API:
        value = getattr(importlib.import_module("rigtwin.pipeline.api"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'rigtwin' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_API})
