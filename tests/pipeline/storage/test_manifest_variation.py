"""[rig.variation] in a manifest: what rigtwin identify writes in identified.toml is accepted."""

from __future__ import annotations

from pathlib import Path

import pytest

from rigtwin.pipeline.errors import ManifestError
from rigtwin.pipeline.storage.manifest import Manifest, load_manifest

BASE = """[campaign]
name = "c"

[rig]
kr_nm_per_rad = 8.5

[rig.variation]
{variation}

[[log]]
path = "logs/a"
profile = "hyperbolic"
eta = 1.0
"""


def _load(tmp_path: Path, variation: str) -> Manifest:
    path = tmp_path / "campaign.toml"
    path.write_text(BASE.format(variation=variation), encoding="utf-8")
    return load_manifest(path, require_paths=False)


def test_the_identified_variation_is_read_beside_the_rig(tmp_path: Path) -> None:
    m = _load(tmp_path, "contact_stiffness_rel_std = 0.048\nfriction_rel_std = 0.08\n"
                        "contact_offset_std_rad = 0.021")
    assert m.rig.kr_nm_per_rad == 8.5
    assert m.variation is not None
    assert (m.variation.contact_stiffness_rel_std, m.variation.friction_rel_std,
            m.variation.contact_offset_std_rad) == (0.048, 0.08, 0.021)


def test_a_manifest_without_it_has_none(tmp_path: Path) -> None:
    path = tmp_path / "campaign.toml"
    path.write_text(BASE.replace("[rig.variation]\n{variation}\n", ""), encoding="utf-8")
    assert load_manifest(path, require_paths=False).variation is None


@pytest.mark.parametrize(("text", "message"), [
    ("spread = 0.1", r"\[rig.variation\] key 'spread'"),
    ("friction_rel_std = -0.1", r"friction_rel_std.* must be a finite number >= 0"),
    ("friction_rel_std = 'a lot'", r"friction_rel_std.* must be a finite number >= 0"),
])
def test_bad_entries_are_named(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ManifestError, match=message):
        _load(tmp_path, text)
