"""``docs/readme_numbers.py`` (a script, not a module of the package) loaded for the tests."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

REPOSITORY = Path(__file__).resolve().parents[1]


def readme_numbers() -> ModuleType:
    spec = importlib.util.spec_from_file_location("readme_numbers",
                                                  REPOSITORY / "docs" / "readme_numbers.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
