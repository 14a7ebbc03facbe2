"""rigtwin: a PyBullet digital twin of a two-motor collision rig, and the pipeline that turns the
rig's recorded trials into identified parameters and reports.

The physics is :mod:`rigtwin.twin` (parameters, damping profiles, the paper's model, the physical
ODE and the PyBullet twin); files, metrics, identification and reports are
:mod:`rigtwin.pipeline`. See ``docs/architecture.md`` for how the two fit together.
"""

from __future__ import annotations

__all__ = ["__version__"]

__version__ = "0.1.0"
"""The one place the version is written (pyproject.toml reads it from here). Reading it from the
installed metadata instead would cost every command a third of its start-up (importlib.metadata)."""
