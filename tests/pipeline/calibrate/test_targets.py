"""The targets file and the free parameters: what they accept, and every error path."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from rigtwin.pipeline.calibrate.objective import REQUIRED_PENALTY, objective_value
from rigtwin.pipeline.calibrate.space import KNOWN, parse_params, space_from_table
from rigtwin.pipeline.calibrate.targets import CalibrationError, load_targets, parse_targets
from rigtwin.twin.params import RigParams

REPO = Path(__file__).resolve().parents[3]

GOOD = """
title = "small"

[[target]]
group = "Table I"
statistic = "cp"
eta = 0.5
value = 1.0
tolerance = 0.15
source = "Table I"

[[target]]
statistic = "mean"
quantity = "peak_force"
profile = "hyperbolic"
eta = [0.5, 1.5]
reduce = "mean"
value = 11.0
uncertainty = 1.0
source = "§VII-B"

[[target]]
statistic = "beta"
quantity = "peak_force"
of = "std"
eta = 1.5
value = -67.1
uncertainty = 25
weight = 2
source = "Table III"

[[target]]
statistic = "alpha"
quantity = "cvr"
eta = 1.0
value = -22.3
tolerance = 30
source = "Table IV"
"""


def parse(text: str):
    return parse_targets(textwrap.dedent(text), Path("targets.toml"))


def test_a_good_file_parses_into_targets_with_their_conditions() -> None:
    ts = parse(GOOD)
    assert ts.title == "small"
    assert [t.statistic for t in ts.targets] == ["cp", "mean", "beta", "alpha"]
    assert ts.etas == (0.5, 1.0, 1.5)
    assert ts.groups == ("Table I", "§VII-B", "Table III", "Table IV")  # group defaults to source
    cp, force, beta, cvr = ts.targets
    assert (cp.band, cp.unit, cp.name) == (0.15, "N·m·s/rad", "cp, η = 0.5")
    assert (force.band, force.unit, force.reduce) == (2.0, "N", "mean")
    assert (beta.weight, beta.of, beta.unit) == (2, "std", "%")
    assert cvr.of == "value"
    assert cp.met(1.15)
    assert not cp.met(1.16)
    assert not cp.met(math.nan)


def test_the_papers_targets_cite_their_source_and_cover_every_table() -> None:
    ts = load_targets(REPO / "data" / "paper" / "targets.toml")
    assert ts.groups == ("Table I", "§VII-B forces", "Fig. 7", "Table III", "Table IV")
    assert len(ts.in_group("Table I")) == 3
    assert len(ts.in_group("Table III")) == 42  # 7 columns × α, β × 3 η
    assert len(ts.in_group("Table IV")) == 6
    assert all(t.source.startswith(t.group.split()[0]) or t.group in t.source
               or t.source.startswith("§VII-B") for t in ts.targets)
    cps = {t.etas[0]: t.value for t in ts.in_group("Table I")}
    assert cps == {0.5: 1.0, 1.0: 1.6, 1.5: 2.18}
    # "within 15 %" of Table I is the band of its targets
    assert all(math.isclose(t.band, 0.15 * t.value) for t in ts.in_group("Table I"))


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ('statistic = "median"\nquantity = "peak_force"\nprofile = "hyperbolic"',
         r"#1 \('x'\), line 2: unknown statistic 'median'; use one of alpha, beta, cm, cp"),
        ('statistic = "mean"\nquantity = "peak_force"\nprofile = "quadratic"',
         r"unknown profile 'quadratic'; use one of hyperbolic, medium_constant, peak_constant"),
        ('statistic = "mean"\nquantity = "stiffness"\nprofile = "hyperbolic"',
         r"unknown quantity 'stiffness'"),
        ('statistic = "alpha"\nquantity = "peak_force"', r"of is missing; give one of mean, std"),
        ('statistic = "cp"\nprofile = "hyperbolic"',
         r"profile does not apply to statistic 'cp'; remove it"),
    ],
)
def test_a_bad_statistic_or_condition_names_the_entry_and_the_remedy(entry: str,
                                                                     message: str) -> None:
    text = f'\n[[target]]\nname = "x"\n{entry}\neta = 0.5\nvalue = 1\ntolerance = 1\nsource = "s"\n'
    with pytest.raises(CalibrationError, match=message):
        parse_targets(text, Path("t.toml"))


def test_a_condition_that_does_not_exist_is_an_error() -> None:
    base = 'statistic = "cp"\nvalue = 1\ntolerance = 1\nsource = "s"\n'
    with pytest.raises(CalibrationError, match=r"eta = -0.5 is not a condition: η must be finite "
                                               r"and >= 0"):
        parse(f"[[target]]\neta = -0.5\n{base}")
    with pytest.raises(CalibrationError, match=r"eta is missing; give the condition's η"):
        parse(f"[[target]]\n{base}")
    with pytest.raises(CalibrationError, match=r"reduce is missing; give one of max, mean, min"):
        parse(f"[[target]]\neta = [0.5, 1]\n{base}")


def test_every_problem_of_every_entry_is_reported_at_once() -> None:
    text = """
    [[target]]
    statistic = "cp"
    eta = 0.5
    value = 1
    source = "Table I"

    [[target]]
    statistic = "mean"
    quantity = "peak_force"
    profile = "hyperbolic"
    eta = 1
    tolerance = 1
    uncertainty = 1
    color = "red"
    """
    with pytest.raises(CalibrationError) as info:
        parse(text)
    message = str(info.value)
    assert message.startswith("5 problem(s) in the targets file")
    assert "targets.toml: [[target]] #1, line 2: give exactly one of tolerance" in message
    assert "#2, line 8: unknown key 'color'" in message
    assert "#2, line 8: value is missing" in message
    assert "#2, line 8: source is missing" in message


def test_duplicate_names_unreadable_files_and_bad_toml() -> None:
    one = ('[[target]]\nname = "a"\nstatistic = "cp"\neta = 1\nvalue = 1\ntolerance = 1\n'
           'source = "s"\n')
    with pytest.raises(CalibrationError, match=r"name 'a' repeats that of #1"):
        parse(one + one)
    with pytest.raises(CalibrationError, match=r"no \[\[target\]\] entries"):
        parse('title = "empty"\n')
    with pytest.raises(CalibrationError, match=r"not valid TOML"):
        parse("[[target]\n")
    with pytest.raises(CalibrationError, match=r"cannot read the targets file .*--targets"):
        load_targets(Path("/nonexistent/targets.toml"))


# ---------------------------------------------------------------- parameters


def test_known_parameters_are_sorted_and_defaults_start_inside_their_bounds() -> None:
    assert list(KNOWN) == sorted(KNOWN)
    space = space_from_table({}, where="t.toml")
    assert space.names == ("gain_scale", "kc", "dc", "l0", "amplitude", "variation")
    for p in space.free:
        assert p.low <= p.start <= p.high
        assert math.isclose(p.from_unit(p.to_unit(p.start)), p.start)
    real = space.realise({p.name: p.start for p in space.free})
    assert real.rig == RigParams()
    assert real.gain_scale == 1.0


def test_params_spec_frees_fixes_and_maps_onto_the_rig() -> None:
    space = parse_params("gain_scale=0.05:0.5:2,kc=1e3:1e5,l0=4.5,cir_nms_per_rad")
    assert space.names == ("gain_scale", "kc", "cir_nms_per_rad")
    assert space.fixed == {"l0": 4.5}
    gain, kc, cir = space.free
    assert (gain.start, gain.log, kc.start, cir.low, cir.high) == (0.5, True, 2000.0, 0.08, 8.0)
    real = space.realise({"gain_scale": 0.25, "kc": 4e4, "cir_nms_per_rad": 0.5})
    rig = real.rig
    assert (rig.kr_nm_per_rad, rig.c0_nms_per_rad, rig.cmax_nms_per_rad) == (2.0, 0.05, 1.25)
    assert (rig.contact_stiffness_n_per_m, rig.cir_nms_per_rad, rig.trajectory.l0_rad) == (
        4e4, 0.5, 4.5)
    assert real.gain_scale == 0.25
    scaled = parse_params("variation").realise({"variation": 2.0}).variation
    assert scaled.contact_offset_std_rad == pytest.approx(0.04)


def test_a_bound_that_excludes_the_start_is_an_error_naming_the_entry_and_the_remedy() -> None:
    with pytest.raises(CalibrationError, match=r"--params token 'l0=5:6': start \(the base value "
                                               r"4.7\) lies outside the bounds \[5, 6\]; give a "
                                               r"start inside them \(l0=5:START:6\) or widen"):
        parse_params("l0=5:6")
    with pytest.raises(CalibrationError, match=r"start lies outside the bounds \[0.1, 0.5\]"):
        parse_params("gain_scale=0.1:0.9:0.5")
    table = {"kc": {"low": 1e3, "high": 1e4, "start": 5e4}, "dc": 20.0}
    text = '[parameters]\ndc = 20.0\n\n[parameters.kc]\nlow = 1e3\nhigh = 1e4\nstart = 5e4\n'
    lines = parse_targets(text + GOOD, Path("t.toml")).parameter_lines
    with pytest.raises(CalibrationError, match=r"t.toml: \[parameters\] kc \(line 4\): start lies "
                                               r"outside the bounds \[1000, 10000\]"):
        space_from_table(table, where="t.toml", lines=lines)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("stiffness", r"unknown parameter 'stiffness'; use one of amplitude, dc, frequency"),
        ("kc,kc=1:2e5", r"kc is given twice"),
        ("kc,contact_stiffness_n_per_m",
         r"contact_stiffness_n_per_m is given twice \(also as kc\)"),
        ("gain_scale,kr_nm_per_rad", r"gain_scale and kr_nm_per_rad both set"),
        ("kc=1e5:1e3", r"bounds \[100000, 1000\] are empty"),
        ("l0=-1:0:1:2", r"expected NAME, NAME=VALUE, NAME=LOW:HIGH or NAME=LOW:START:HIGH"),
        ("kc=stiff", r"value 'stiff' is not a number"),
        ("kc=3", r"no free parameter"),
        ("", r"--params: is empty"),
        ("gain_scale,", r"empty token"),
    ],
)
def test_bad_params_specs(spec: str, message: str) -> None:
    with pytest.raises(CalibrationError, match=message):
        parse_params(spec)


def test_an_impossible_start_rig_is_an_error() -> None:
    with pytest.raises(CalibrationError, match=r"the start is not a valid rig .*c0"):
        parse_params("cmax_nms_per_rad,c0_nms_per_rad=9")


def test_a_required_target_outside_its_band_outweighs_the_others() -> None:
    entry = ('[[target]]\nstatistic = "cp"\neta = 1\nvalue = 1\ntolerance = 0.1\nsource = "s"\n'
             'required = true\n')
    (target,) = parse(entry).targets
    assert target.required
    weights, required, bands = np.ones(2), np.array([1.0, 0.0]), np.array([1.0, 2.0])
    inside = objective_value(np.array([0.9, 3.0]), weights, required, bands)
    assert inside == pytest.approx(objective_value(np.array([0.9, 3.0]), weights))
    outside = objective_value(np.array([2.0, 0.0]), weights, required, bands)
    assert outside > REQUIRED_PENALTY * 0.9 > inside
    with pytest.raises(CalibrationError, match=r"required = 'yes' must be true or false"):
        parse(entry.replace("required = true", 'required = "yes"'))
