"""The distribution installs one import package, ``rigtwin``, over the repository's folders.

pyproject.toml maps ``rigtwin`` to ``src/rigtwin``, ``rigtwin.twin`` to ``twin/``,
``rigtwin.pipeline`` to ``pipeline/`` and ``rigtwin.urdf`` to ``urdf/`` (``package-dir``) and lists
every package by hand (``packages``): a subpackage added without its line there would be left out
of a wheel. These tests keep the list equal to the folders, and check from outside the repository
that only ``rigtwin`` is importable.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path
from typing import Any

REPOSITORY = Path(__file__).resolve().parents[1]


def _setuptools() -> dict[str, Any]:
    with open(REPOSITORY / "pyproject.toml", "rb") as handle:
        config: dict[str, Any] = tomllib.load(handle)["tool"]["setuptools"]
    return config


def _packages_on_disk() -> list[str]:
    """``rigtwin.twin…`` and ``rigtwin.pipeline…`` for every folder holding an ``__init__.py``."""
    found = ["rigtwin", "rigtwin.urdf"]
    for folder in ("twin", "pipeline"):
        for init in sorted((REPOSITORY / folder).rglob("__init__.py")):
            parts = init.parent.relative_to(REPOSITORY).parts
            found.append(".".join(("rigtwin", *parts)))
    return sorted(found)


def test_the_package_list_is_every_folder_with_an_init() -> None:
    listed = _setuptools()["packages"]
    assert listed == sorted(listed), "keep [tool.setuptools] packages sorted"
    assert listed == _packages_on_disk(), (
        "[tool.setuptools] packages must list exactly the folders holding an __init__.py "
        f"(missing: {sorted(set(_packages_on_disk()) - set(listed))}, "
        f"extra: {sorted(set(listed) - set(_packages_on_disk()))})")


def test_every_listed_package_maps_to_an_existing_folder() -> None:
    config = _setuptools()
    mapping: dict[str, str] = config["package-dir"]
    for package in config["packages"]:
        root = max((name for name in mapping if package == name or package.startswith(name + ".")),
                   key=len)
        folder = REPOSITORY / mapping[root] / Path(*package[len(root):].split(".")[1:])
        assert folder.is_dir(), f"{package} maps to {folder}, which does not exist"
    assert (REPOSITORY / mapping["rigtwin.urdf"] / "rig.urdf").is_file()
    assert config["package-data"]["rigtwin.urdf"] == ["*.urdf"]


IMPORTS_OUTSIDE = textwrap.dedent(
    """
    import importlib, json
    result = {}
    for name in ("pipeline", "twin"):
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as err:
            result[name] = "missing" if err.name == name else f"broken: {err}"
        else:
            result[name] = "importable"
    import rigtwin, rigtwin.pipeline, rigtwin.twin
    from rigtwin.pipeline.cli import main
    from rigtwin.twin.urdf import shipped_urdf_path
    result["rigtwin"] = rigtwin.__version__
    result["urdf"] = str(shipped_urdf_path())
    print(json.dumps(result))
    """
)


def test_only_rigtwin_is_importable_outside_the_repository(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONSTARTUP")}
    done = subprocess.run([sys.executable, "-c", IMPORTS_OUTSIDE], cwd=tmp_path, env=env,
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["pipeline"] == "missing", "a top-level `pipeline` is importable"
    assert result["twin"] == "missing", "a top-level `twin` is importable"
    assert result["rigtwin"] != "0.0.0+unknown", "rigtwin is importable but not installed"
    # the shipped file (urdf/ beside twin/, as in a wheel's rigtwin/urdf/), not the fallback
    # rendering into the temporary directory
    urdf = Path(result["urdf"])
    assert urdf.is_file()
    assert urdf.parent.name == "urdf", f"{urdf} is not the shipped URDF"
    assert "<robot " in urdf.read_text(encoding="utf-8")


# --- the lock: make setup's exact versions within pyproject.toml's ranges -------------------


def _locked() -> dict[str, tuple[str, list[str]]]:
    """``requirements.lock``'s pins: normalised name -> (version, its sha256 hashes)."""
    import re

    pins: dict[str, tuple[str, list[str]]] = {}
    text = (REPOSITORY / "requirements.lock").read_text(encoding="utf-8")
    for block in re.split(r"\n(?=[A-Za-z0-9])", text):
        head = re.match(r"([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)", block)
        if head:
            name = re.sub(r"[-_.]+", "-", head.group(1)).lower()
            pins[name] = (head.group(2), re.findall(r"--hash=sha256:([0-9a-f]{64})", block))
    return pins


def test_the_lock_pins_every_requirement_within_its_range_with_hashes() -> None:
    """``make setup`` installs ``requirements.lock`` with ``--require-hashes``; a dependency added
    to pyproject.toml without ``make lock`` would be missing from it (or pinned outside the new
    range), and the fresh clone's set-up would fail or install other versions than the ones the
    published numbers come from."""
    from packaging.requirements import Requirement

    with open(REPOSITORY / "pyproject.toml", "rb") as handle:
        project = tomllib.load(handle)["project"]
    wanted = [*project["dependencies"], *project["optional-dependencies"]["test"],
              *project["optional-dependencies"]["docs"], "setuptools>=77", "wheel"]
    pins = _locked()
    for text in wanted:
        requirement = Requirement(text)
        name = requirement.name.replace("_", "-").replace(".", "-").lower()
        assert name in pins, f"{name} is not in requirements.lock: run make lock"
        version, hashes = pins[name]
        assert requirement.specifier.contains(version, prereleases=True), (
            f"requirements.lock pins {name}=={version} outside {requirement.specifier}: "
            "run make lock")
    for name, (version, hashes) in pins.items():
        assert hashes, f"{name}=={version} has no hash in requirements.lock"
