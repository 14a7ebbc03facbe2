"""The one JSON writer: atomic, indented, a final newline, options as json.dumps's."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from rigtwin.pipeline.storage.atomic import PARTIAL_SUFFIX, write_json


def test_writes_indented_json_with_a_final_newline(tmp_path: Path) -> None:
    doc = {"b": 1, "a": [1.5, math.nan], "name": "θr"}
    path = write_json(tmp_path / "sub" / "doc.json", doc)
    text = path.read_text(encoding="utf-8")
    assert text == json.dumps(doc, indent=2) + "\n"
    assert list(tmp_path.rglob(f"*{PARTIAL_SUFFIX}")) == []


def test_sorted_keys_and_a_default(tmp_path: Path) -> None:
    path = write_json(tmp_path / "doc.json", {"b": Path("x"), "a": 1}, sort_keys=True,
                      default=str)
    assert path.read_text(encoding="utf-8") == '{\n  "a": 1,\n  "b": "x"\n}\n'


def test_a_failed_write_leaves_the_old_file_and_no_partial(tmp_path: Path) -> None:
    path = write_json(tmp_path / "doc.json", {"v": 1})
    with pytest.raises(TypeError):
        write_json(path, {"v": object()})
    assert json.loads(path.read_text(encoding="utf-8")) == {"v": 1}
    assert list(tmp_path.glob(f".*{PARTIAL_SUFFIX}")) == []
