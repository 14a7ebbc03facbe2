"""The documentation holds together: every link between its pages resolves, and every ``docs/…``
page the code, its messages or the README name exists."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\[[^\]]*\]\(([^)#\s]+)(?:#[^)]*)?\)")
DOC_PATH = re.compile(r"docs/[A-Za-z0-9_-]+\.md")


def _tracked(*patterns: str) -> list[Path]:
    out = subprocess.run(["git", "ls-files", *patterns], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.split()
    return [ROOT / p for p in out if not re.match(r"data/.*/logs/", p)]


MARKDOWN = _tracked("*.md")


@pytest.mark.parametrize("page", MARKDOWN, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page: Path) -> None:
    missing = [target for target in LINK.findall(page.read_text(encoding="utf-8"))
               if "://" not in target and not target.startswith("mailto:")
               and not (page.parent / target).exists()]
    assert not missing, f"{page.relative_to(ROOT)} links to missing {missing}"


def test_every_docs_page_named_anywhere_exists() -> None:
    named: dict[str, set[str]] = {}
    for path in _tracked("*.py", "*.md", "*.toml", "Makefile"):
        if not path.is_file():
            continue
        for ref in DOC_PATH.findall(path.read_text(encoding="utf-8", errors="replace")):
            named.setdefault(ref, set()).add(str(path.relative_to(ROOT)))
    missing = {ref: sorted(where) for ref, where in named.items() if not (ROOT / ref).is_file()}
    assert not missing, f"docs pages named but absent: {missing}"


def test_the_architecture_page_draws_the_tree_the_code_has() -> None:
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    tree = text[text.index("## The tree"):]
    tree = tree[tree.index("```text\n") + 8:]
    tree = tree[:tree.index("```")]
    drawn: set[str] = set()
    stack: list[str] = []
    for line in tree.splitlines():
        if not line.strip() or line.startswith(" " * 29):
            continue
        indent = (len(line) - len(line.lstrip())) // 2
        name = line.split()[0]
        stack = stack[:indent]
        if name.endswith("/"):
            stack.append(name.rstrip("/"))
        elif name.endswith(".py"):
            drawn.add("/".join([*stack, name]) if indent else name)
    code = {str(p.relative_to(ROOT)) for folder in ("twin", "pipeline")
            for p in (ROOT / folder).rglob("*.py")} | {"src/rigtwin/__init__.py"}
    assert sorted(code - drawn) == [], "modules missing from docs/architecture.md's tree"
    assert sorted(d for d in drawn - code if not d.startswith("data/")) == [], \
        "drawn but not in the code"
