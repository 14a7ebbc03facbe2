"""rigtwin's data pipeline: rig logs and twin runs → Parquet dataset → metrics → reports.

Stages, each a subpackage (``docs/architecture.md`` draws them): :mod:`.storage` (the trial
table, the dataset, atomic writes, the manifest), :mod:`.ingest`, :mod:`.analysis`
(segmentation, metrics, alignment), :mod:`.simulation`, :mod:`.fit` (identification, replay),
:mod:`.report`, :mod:`.sweep` and :mod:`.emulation` (the synthetic campaign).
"""

from __future__ import annotations

from rigtwin import __version__

__all__ = ["__version__"]
