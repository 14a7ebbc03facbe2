"""Build the API reference (``make docs``): HTML from the docstrings, with pdoc.

Every public module of the package is documented: the package root (the Python API), the physics
(``rigtwin.twin``) and each pipeline stage. Run it where the package has its installed shape
(``make docs`` runs it in the lint link tree, ``build/lint``).

    python docs/build_api.py OUT_DIR
"""

from __future__ import annotations

import pkgutil
import sys
import warnings
from pathlib import Path

import pdoc
import pdoc.render

import rigtwin


def modules() -> list[str]:
    """``rigtwin`` and every module below it, private ones (``_name``) left out."""
    names = ["rigtwin"]
    for info in pkgutil.walk_packages(rigtwin.__path__, prefix="rigtwin."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return names


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    out = Path(argv[0])
    pdoc.render.configure(docformat="restructuredtext",
                          footer_text=f"rigtwin {rigtwin.__version__}")
    # pdoc walks a package without __all__ by itself; naming its modules again is harmless
    warnings.filterwarnings("ignore", message="The module specification .* adds a module named")
    pdoc.pdoc(*modules(), output_directory=out)
    print(f"API reference: {out / 'index.html'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
