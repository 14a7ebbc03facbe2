"""rigtwin: a PyBullet digital twin of a two-motor collision rig, and the pipeline that turns the
rig's recorded trials into identified parameters and reports.

The physics is :mod:`rigtwin.twin` (parameters, damping profiles, the paper's model, the physical
ODE and the PyBullet twin); files, metrics, identification and reports are
:mod:`rigtwin.pipeline`. See ``docs/architecture.md`` for how the two fit together.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("rigtwin")
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
