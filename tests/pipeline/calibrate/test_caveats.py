"""What a calibration did not achieve: wide bands, the force reduction, identifiability and the
restarts, read from calibration.json's document and shown before calibrated.toml is offered."""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

from rigtwin.pipeline.calibrate.caveats import band_text, caveats, holds_zero
from rigtwin.pipeline.calibrate.page import _calibrated_toml, _group_line, render_index


def _target(group: str, name: str, value: float, band: float, calibrated: float, *,
            statistic: str = "alpha", quantity: str = "cvr", of: str = "value",
            unit: str = "%") -> dict[str, Any]:
    return {"group": group, "name": name, "value": value, "band": band, "tolerance": band,
            "uncertainty": None, "unit": unit, "statistic": statistic, "quantity": quantity,
            "of": of, "calibrated": calibrated, "met": abs(calibrated - value) <= band,
            "index": 0, "source": "", "required": False, "start": calibrated,
            "interval": [calibrated, calibrated], "met_fraction": 1.0}


def _doc() -> dict[str, Any]:
    """A calibration like the paper's: Table IV met only through ±40 pp bands, the force
    reduction missed, nothing identifiable, two restarts far apart on one parameter."""
    targets = [
        _target("Table I", "cp, η = 1", 1.6, 0.24, 1.43, statistic="cp", quantity="",
                of="", unit="N·m·s/rad"),
        _target("Table III", "α of the mean peak force, η = 1", -23.1, 10.0, -7.8,
                quantity="peak_force", of="mean"),
        _target("Table III", "β of the mean peak force, η = 1", -29.0, 10.0, -14.8,
                statistic="beta", quantity="peak_force", of="mean"),
        _target("Table III", "β of the mean peak displacement, η = 1", 0.9, 10.0, 4.4,
                statistic="beta", quantity="peak_displacement", of="mean"),
        _target("Table IV", "α of Cvr, η = 1", -22.3, 40.0, -10.0),
        _target("Table IV", "β of Cvr, η = 1", -38.4, 40.0, -15.9, statistic="beta"),
    ]
    groups = [{"name": g, "targets": sum(t["group"] == g for t in targets),
               "met": sum(t["met"] for t in targets if t["group"] == g)}
              for g in ("Table I", "Table III", "Table IV")]
    parameters = [
        {"name": "gain_scale", "low": 0.01, "high": 1.0, "log": True, "identifiable": False,
         "restarts": [0.151, 0.011]},
        {"name": "kc", "low": 500.0, "high": 5000.0, "log": False, "identifiable": False,
         "restarts": [2047.0, 2100.0]},
    ]
    return {"targets": targets, "groups": groups, "parameters": parameters,
            "restarts": [{"number": 0}, {"number": 1}]}


def test_what_was_not_achieved_is_said() -> None:
    force, table_iv, identifiable, restarts = caveats(_doc())
    assert force == ("The force reduction is not reproduced: the twin's α, β of the mean peak "
                     "force are −7.8 to −14.8 % against the paper's −23.1 to −29.0 % (0 of 2 met "
                     "within ±10 pp); the calibrated twin gives 34 to 51 % of the paper's "
                     "reduction")
    assert table_iv.startswith("Table IV: 2 of 2 targets met, all within bands of ±40 pp, wider "
                               "than the paper's values themselves (−22.3 to −38.4 %)")
    assert identifiable.startswith("No parameter is identifiable: the targets pin none of the "
                                   "2 free parameters")
    assert restarts.startswith("The 2 restarts disagree on 1 of 2 parameters (gain_scale "
                               "0.151 against 0.011)")


def test_a_calibration_that_reached_its_targets_has_no_caveat() -> None:
    doc = _doc()
    for t in doc["targets"]:
        t["calibrated"], t["met"] = t["value"], True
        t["band"] = abs(t["value"]) / 2 or 1.0  # narrower than the effect
    for p in doc["parameters"]:
        p["identifiable"], p["restarts"] = True, [p["restarts"][0]] * 2
    assert caveats(doc) == []


def test_a_paper_value_of_no_change_is_rightly_met_within_its_band() -> None:
    """β of the mean peak displacement, +0.9 ± 10: the paper saw no change, and a band around
    it holds 0 rightly; −22.3 ± 40 is an effect the band cannot tell from none."""
    assert not holds_zero({"value": 0.9, "band": 10.0})
    assert holds_zero({"value": -22.3, "band": 40.0})
    assert not holds_zero({"value": -63.8, "band": 50.0})  # the band stops short of 0
    assert band_text([{"band": 10.0, "unit": "%"}, {"band": 50.0, "unit": "%"}]) == "±10–50 pp"
    assert band_text([{"band": 1.5, "unit": "N"}]) == "±1.5 N"


def test_the_page_says_it_before_offering_calibrated_toml(tmp_path: Path) -> None:
    doc = copy.deepcopy(_doc())
    doc["caveats"] = caveats(doc)
    for t in doc["targets"]:
        t.update({"index": 1, "source": "s", "tolerance": t["band"]})
    doc.update({
        "title": "t", "model": "twin", "strikes": 10, "seed": 0, "etas": [1.0],
        "settings": {"bootstrap": 8}, "objective": {"start": 5.0, "calibrated": 3.8},
        "identifiability": {"eigenvalues": [1e-6], "weakest": {"gain_scale": 1.0},
                            "correlation": [[1.0]]},
        "table_i_travel": {"calibrated": []}, "evaluations": {"total": 1, "computed": 1,
                                                              "cached": 0},
        "elapsed_s": 1.0, "targets_file": "targets.toml",
        "variation": {"contact_stiffness_rel_std": 0.05, "friction_rel_std": 0.1,
                      "contact_offset_std_rad": 0.02},
        "rig": {"kr_nm_per_rad": 1.0},
    })
    for p in doc["parameters"]:
        p.update({"what": "", "unit": "", "start": 1.0, "calibrated": p["restarts"][0],
                  "se": None, "spread": [min(p["restarts"]), max(p["restarts"])]})
    lines = [_group_line(doc, g) for g in doc["groups"]]
    assert "Table IV</b>: 2 of 2 met <span class='band'>(bands ±40 pp; all met only within " \
           "bands wider than the paper&#x27;s values)</span>" in lines[2]
    assert "(bands ±0.24 N·m·s/rad)" in lines[0]
    # the tension tables need the whole search, which is not what is tested here
    page = render_index({**doc, "groups": []}, [], tmp_path)
    text = re.sub(r"<[^>]+>", "", page)
    assert "What this calibration did not achieve" in text
    assert page.index("id='caveats'") < page.index("calibrated.toml'")
    assert "The force reduction is not reproduced" in text
    toml = _calibrated_toml(doc)
    assert "# Caution: The force reduction is not reproduced" in toml
    assert "# Caution: No parameter is identifiable" in toml
