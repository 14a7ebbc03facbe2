"""--holdout-conditions: its grammar, and which logs it leaves out."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from rigtwin.pipeline.errors import IdentifyError
from rigtwin.pipeline.fit.holdout import Selector, parse_holdout_conditions, split_conditions


def test_selectors_are_comma_separated_and_parts_joined_by_plus() -> None:
    got = parse_holdout_conditions("eta=1.5, profile=peak_constant+eta=0.5,damping=0.31")
    assert got == (Selector(eta=1.5), Selector(profile="peak_constant", eta=0.5),
                   Selector(damping=0.31))
    assert got[1].describe() == "profile=peak_constant+eta=0.5"


@pytest.mark.parametrize(("spec", "message"), [
    ("eta", "not key=value"),
    ("speed=3", "not key=value with a key of damping, eta, profile"),
    ("eta=fast", "eta='fast' must be a finite number"),
    ("eta=1,,eta=2", "an empty selector"),
    ("eta=1+eta=2", "eta given twice"),
])
def test_bad_selectors_are_refused_by_name(spec: str, message: str) -> None:
    with pytest.raises(IdentifyError, match=message):
        parse_holdout_conditions(spec)


def _record(profile: str, eta: float, damping: float | None = None,
            source: str = "hardware") -> SimpleNamespace:
    meta = SimpleNamespace(profile=profile, eta=eta, damping_nms_per_rad=damping, source=source,
                           log=f"{profile}_{eta}")
    return SimpleNamespace(meta=meta, path=Path(meta.log))


def test_a_log_is_held_out_when_any_selector_matches_all_its_parts() -> None:
    records = [_record("hyperbolic", 0.0), _record("hyperbolic", 1.5),
               _record("peak_constant", 1.5, 0.5), _record("peak_constant", 0.0, 0.2),
               _record("hyperbolic", 1.5, source="twin")]
    kept, held = split_conditions(records, parse_holdout_conditions(  # type: ignore[arg-type]
        "profile=peak_constant+eta=1.5,eta=1.5+profile=hyperbolic"))
    assert [r.meta.log for r in held] == ["hyperbolic_1.5", "peak_constant_1.5"]
    assert len(kept) == 3  # the twin run stays: identification ignores it


def test_a_selector_matching_nothing_or_everything_is_refused() -> None:
    records = [_record("hyperbolic", 0.0), _record("hyperbolic", 1.0)]
    with pytest.raises(IdentifyError, match=r"no hardware log .* matches \(its conditions: "
                                            r"hyperbolic η=0; hyperbolic η=1\)"):
        split_conditions(records, parse_holdout_conditions("eta=2"))  # type: ignore[arg-type]
    with pytest.raises(IdentifyError, match="holds out every hardware log"):
        split_conditions(records,  # type: ignore[arg-type]
                         parse_holdout_conditions("profile=hyperbolic"))
