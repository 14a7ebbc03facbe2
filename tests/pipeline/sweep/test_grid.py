"""Grid specs and --variation: parsing, defaults, seeds, and every error naming its token."""

from __future__ import annotations

import numpy as np
import pytest

from rigtwin.pipeline.errors import GridError, PipelineError
from rigtwin.pipeline.sweep.grid import candidate_seed, parse_grid, parse_variation
from rigtwin.twin.params import RigParams


def test_ranges_single_values_and_defaults() -> None:
    spec = parse_grid("eta=0:2:21,cmax=2:8:7, c0=0.3 ,amplitude=4")
    assert spec.axis("eta").values == tuple(np.linspace(0, 2, 21))
    assert spec.axis("cmax").values == (2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)
    assert spec.axis("c0").values == (0.3,)
    assert spec.axis("amplitude").values == (4.0,)
    assert spec.axis("frequency").values == (1.0,)  # docs/rig.md's default
    assert spec.size == 147
    assert [a.name for a in spec.swept] == ["eta", "cmax"]


def test_candidates_in_grid_order_eta_slowest() -> None:
    spec = parse_grid("cmax=4:5:2,eta=0:1:3")
    cands = spec.candidates()
    assert [c.index for c in cands] == list(range(6))
    assert [(c.eta, c.cmax_nms_per_rad) for c in cands[:3]] == [(0, 4), (0, 5), (0.5, 4)]
    rig = cands[1].rig(RigParams())
    assert rig.cmax_nms_per_rad == 5.0
    assert rig.trajectory.amplitude_rad == pytest.approx(4.97)


def test_defaults_come_from_the_campaign() -> None:
    base = RigParams(c0_nms_per_rad=0.4, trajectory=RigParams().trajectory)
    spec = parse_grid("eta=1", base=base)
    assert spec.axis("c0").values == (0.4,)


def test_long_column_names_are_accepted() -> None:
    spec = parse_grid("eta=1,cmax_nms_per_rad=3,frequency_hz=0.5")
    assert spec.axis("cmax").values == (3.0,)
    assert spec.axis("frequency").values == (0.5,)


def test_seed_depends_on_parameters_and_sweep_seed_only() -> None:
    a = parse_grid("eta=0:1:3").candidates()
    b = parse_grid("eta=0.5,cmax=5").candidates()
    assert candidate_seed(7, a[1]) == candidate_seed(7, b[0])  # same design, other grid/index
    assert candidate_seed(7, a[1]) != candidate_seed(8, a[1])
    assert len({candidate_seed(0, c) for c in a}) == 3
    assert 0 <= candidate_seed(0, a[0]) < 2**63
    common = {candidate_seed(7, c, common_strikes=True) for c in (*a, *b)}
    assert len(common) == 1
    assert common != {candidate_seed(8, a[0], common_strikes=True)}


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "--grid is empty"),
        ("cmax=2:8:7", "eta is missing"),
        ("eta=0:2:21,zeta=1", "token 'zeta=1': unknown parameter 'zeta'"),
        ("eta", "token 'eta': expected NAME=VALUES"),
        ("eta=abc", "token 'eta=abc': value 'abc' is not a number"),
        ("eta=0:2", "token 'eta=0:2': expected one number or start:stop:count"),
        ("eta=0:x:3", "token 'eta=0:x:3': stop 'x' is not a number"),
        ("eta=0:2:2.5", r"token 'eta=0:2:2.5': count '2.5' must be a whole number"),
        ("eta=0:2:0", "token 'eta=0:2:0': count 0 must be >= 1"),
        ("eta=0:2:1", "token 'eta=0:2:1': count 1 needs start == stop"),
        ("eta=2:0:3", "token 'eta=2:0:3': stop 0 is below start 2"),
        ("eta=-1", "token 'eta=-1': eta must be >= 0"),
        ("eta=nan", "token 'eta=nan': value 'nan' must be finite"),
        ("eta=1,frequency=0", "token 'frequency=0': frequency must be > 0"),
        ("eta=1,,cmax=3", "empty token"),
        ("eta=1,eta=2", "token 'eta=2': eta is already given by 'eta=1'"),
        ("eta=1,c0=0:6:3", r"c0 \(c0=0:6:3\) exceeds cmax \(default 5\) in 1 combination"),
    ],
)
def test_grid_errors_name_the_token(text: str, match: str) -> None:
    with pytest.raises(GridError, match=match):
        parse_grid(text)
    assert issubclass(GridError, PipelineError)


def test_variation_parsing() -> None:
    v = parse_variation("stiffness=0.1,offset=0")
    assert v.contact_stiffness_rel_std == 0.1
    assert v.contact_offset_std_rad == 0.0
    assert v.friction_rel_std == 0.10  # StrikeVariation's default kept
    assert parse_variation("") == parse_variation("drag=0.1")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("speed=0.1", "token 'speed=0.1': expected NAME=STD"),
        ("drag", "token 'drag': expected NAME=STD"),
        ("drag=-1", "token 'drag=-1': a standard deviation must be >= 0"),
        ("drag=x", "token 'drag=x': std 'x' is not a number"),
    ],
)
def test_variation_errors(text: str, match: str) -> None:
    with pytest.raises(GridError, match=match):
        parse_variation(text)
