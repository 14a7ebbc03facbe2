"""``rigtwin --help`` and ``rigtwin COMMAND --help`` import only what they print.

Each is run in a fresh interpreter, which then lists the heavy packages it imported: none of them
may be there (a command's module imports them only when the command runs).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from rigtwin.pipeline.cli import COMMANDS

HEAVY = ("numpy", "pandas", "pyarrow", "pybullet", "scipy", "matplotlib")

PROBE = f"""
import json, sys
from rigtwin.pipeline.cli import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))
"""

LIGHT_COMMANDS = [name for name, _, _ in COMMANDS]


def _heavy_imports(argv: list[str]) -> list[str]:
    done = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True,
                          timeout=120, check=True)
    assert "usage: rigtwin" in done.stdout  # it did print the help
    imported: list[str] = json.loads(done.stdout.strip().splitlines()[-1])
    return imported


def test_rigtwin_help_imports_no_heavy_package() -> None:
    assert _heavy_imports(["--help"]) == []


@pytest.mark.parametrize("command", LIGHT_COMMANDS)
def test_command_help_imports_no_heavy_package(command: str) -> None:
    assert _heavy_imports([command, "--help"]) == []


def test_the_probe_sees_a_heavy_import() -> None:
    """Not vacuous: a command that runs (here the report's, on no dataset) imports pandas."""
    done = subprocess.run([sys.executable, "-c", PROBE, "report", "nowhere", "--out", "x"],
                          capture_output=True, text=True, timeout=120, check=True)
    assert "pandas" in json.loads(done.stdout.strip().splitlines()[-1])
