"""Decisions at a threshold: the same answer under 1e-12 relative perturbations of their inputs,
and a knife edge reported rather than flipped (structure selection, the identifiability rule)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rigtwin.pipeline.emulation.plants import UnseenPlant
from rigtwin.pipeline.fit.decisions import EDGE, SNAP, at_most, lowest
from rigtwin.pipeline.fit.identify import identify
from rigtwin.pipeline.fit.intervals import too_wide
from rigtwin.pipeline.fit.parameters import PARAMETERS
from rigtwin.pipeline.fit.structures import (
    STRUCTURES,
    across_structures,
    compare_scores,
    disagreement,
    select,
)
from tests.pipeline.emulated_logs import PLANT
from tests.pipeline.fit.unseen_plants import unseen_dataset

PERTURBATIONS = (0.0, 1e-12, -1e-12, 3e-13, -7e-13)


def _perturbed(value: float, rel: float) -> float:
    return value * (1.0 + rel)


def test_a_value_on_its_threshold_gets_one_answer_whatever_its_last_bits() -> None:
    answers = set()
    for rel in PERTURBATIONS:
        edges: list = []
        answers.add(at_most(_perturbed(0.25, rel), 0.25, what="x", edges=edges))
        assert len(edges) == 1
        assert edges[0]["decision"] == "x"
    assert answers == {True}


def test_a_value_clear_of_its_threshold_is_not_a_knife_edge() -> None:
    edges: list = []
    assert at_most(0.2, 0.25, what="x", edges=edges) is True
    assert at_most(0.3, 0.25, what="x", edges=edges) is False
    assert edges == []


def test_a_value_just_outside_the_edge_band_is_decided_plainly() -> None:
    edges: list = []
    assert at_most(1.0 + 10 * EDGE, 1.0, what="x", edges=edges) is False
    assert at_most(1.0 + 0.5 * SNAP, 1.0, what="x", edges=edges) is True
    assert len(edges) == 1


def test_ties_go_to_the_first_item_under_perturbation() -> None:
    for rel in PERTURBATIONS:
        edges: list = []
        keys = {"coulomb": 1.0, "stribeck": _perturbed(1.0, rel), "full": 2.0}
        assert lowest(list(keys), keys.__getitem__, what="best", edges=edges) == "coulomb"
        assert edges[0]["tied_with"] == ["stribeck"]


def _scores(rng: np.random.Generator) -> dict[str, dict[tuple[str, int], float]]:
    """Held-out scores of five candidates over 12 collisions: coulomb and stribeck identical
    and best (a Stribeck hump fitted to nothing), full a little worse on average but within
    noise, viscous and loop clearly worse."""
    base = rng.uniform(0.05, 0.07, 12)
    keys = [("logs/a", i) for i in range(12)]
    rows = {"viscous": base + 0.1, "coulomb": base, "stribeck": base.copy(),
            "loop": base + 0.05, "full": base + 0.001 + rng.normal(0, 0.004, 12)}
    return {name: dict(zip(keys, rows[name].tolist(), strict=True)) for name in rows}


def test_selection_is_the_same_under_perturbations_of_the_scores() -> None:
    scores = _scores(np.random.default_rng(4))
    bic = {"viscous": 1.9e6, "coulomb": 1.657e6, "stribeck": 1.657e6, "loop": 1.93e6,
           "full": 1.62e6}
    answers = set()
    rng = np.random.default_rng(9)
    for rel in PERTURBATIONS:
        moved = {n: {k: _perturbed(v, rel * rng.uniform(-1, 1)) for k, v in s.items()}
                 for n, s in scores.items()}
        moved_bic = {n: _perturbed(b, rel) for n, b in bic.items()}
        comparison = compare_scores(moved, seed=0)
        chosen = select(tuple(STRUCTURES.values()), comparison, moved_bic)
        answers.add((comparison["best"], tuple(comparison["candidates"]), chosen))
    assert len(answers) == 1, answers
    best, candidates, chosen = answers.pop()
    assert best == "coulomb"  # tied with stribeck: the simpler
    assert "stribeck" in candidates  # identical to coulomb: within noise, not by a hair
    assert "full" in candidates
    assert chosen == "coulomb"


def test_identical_candidates_are_reported_as_knife_edges() -> None:
    scores = _scores(np.random.default_rng(4))
    edges = compare_scores(scores, seed=0)["knife_edges"]
    best = next(e for e in edges if e["decision"] == "the best mean held-out score")
    assert best["answer"] == "coulomb"
    assert best["tied_with"] == ["stribeck"]
    within = next(e for e in edges if e["decision"].startswith("stribeck within noise"))
    assert within["answer"] is True
    assert within["value"] == 0.0


@pytest.mark.parametrize("rel", PERTURBATIONS)
def test_the_identifiability_rule_does_not_flip_on_its_limit(rel: float) -> None:
    spec = PARAMETERS["kr"]
    edges: list = []
    assert too_wide(spec, 8.0, _perturbed(4.0, rel), edges=edges) is None
    assert len(edges) == 1
    assert "kr_nm_per_rad" in edges[0]["decision"]
    assert too_wide(spec, 8.0, 4.1) is not None


@pytest.mark.parametrize("rel", PERTURBATIONS)
def test_the_rule_on_the_interval_across_structures_does_not_flip(rel: float) -> None:
    """coulomb's fc 0.04 and stribeck's interval reaching exactly ±50 % of it from the value:
    on the limit, identifiable, whatever the last bits."""
    specs = {"robot_coulomb_nm": PARAMETERS["fc"]}
    parameters = {
        "coulomb": {"robot_coulomb_nm": {"value": 0.04, "ci95": [0.039, 0.041],
                                         "identifiable": True}},
        "stribeck": {"robot_coulomb_nm": {"value": 0.03, "ci95": [_perturbed(0.02, rel), 0.04],
                                          "identifiable": True}},
    }
    edges: list = []
    out = across_structures("coulomb", parameters, ["coulomb", "stribeck"], specs, edges=edges)
    assert out["robot_coulomb_nm"]["identifiable"] is True
    assert edges


def _entry(value: float, lo: float, hi: float) -> dict:
    return {"value": value, "ci95": [lo, hi], "identifiable": True}


def test_disagreement_names_structures_whose_intervals_do_not_overlap() -> None:
    parameters = {
        "coulomb": {"kr_nm_per_rad": _entry(8.8, 8.7, 8.9), "cir_nms_per_rad": _entry(
            0.67, 0.65, 0.69)},
        "full": {"kr_nm_per_rad": _entry(8.4, 8.3, 8.5), "cir_nms_per_rad": _entry(
            0.68, 0.66, 0.70)},
        "viscous": {"kr_nm_per_rad": _entry(9.5, 9.4, 9.6)},
    }
    out = disagreement(parameters, ["coulomb", "full"], ["kr_nm_per_rad", "cir_nms_per_rad"])
    assert list(out) == ["kr_nm_per_rad"]  # viscous is not within noise; cir overlaps
    assert out["kr_nm_per_rad"]["pairs"] == [["coulomb", "full"]]


@pytest.mark.parametrize("rel", PERTURBATIONS)
def test_touching_intervals_are_an_overlap_whatever_the_last_bits(rel: float) -> None:
    parameters = {"coulomb": {"kr_nm_per_rad": _entry(8.8, 8.5, 8.9)},
                  "full": {"kr_nm_per_rad": _entry(8.3, 8.1, _perturbed(8.5, rel))}}
    edges: list = []
    assert disagreement(parameters, ["coulomb", "full"], ["kr_nm_per_rad"], edges) == {}
    assert len(edges) == 1


def _decisions(doc: dict) -> dict:
    """What identification.json decided (every answer taken at a threshold)."""
    return {
        "selected": doc["selected"],
        "best": doc["selection"]["best"],
        "candidates": doc["selection"]["candidates"],
        "undecided": sorted(doc["selection"]["undecided"] or {}),
        "identifiable": {name: {k: e["identifiable"] for k, e in s["parameters"].items()}
                         for name, s in doc["structures"].items()},
        "adequate": doc["adequacy"]["adequate"],
        "subsets": {split: {k: row["disagree"] for k, row in info["parameters"].items()}
                    for split, info in doc["adequacy"]["subsets"].items()},
    }


@pytest.mark.slow
def test_identify_decides_the_same_on_logs_perturbed_by_1e_12(tmp_path: Path) -> None:
    """Model 2 fitted as viscous, coulomb and stribeck: the plant has no friction, so the
    friction fits end at (nearly) none and their scores come close to viscous's. The logs
    perturbed by 1e-12 relative give the same decisions, and the same knife edges if any."""
    docs = []
    for k, rel in enumerate((0.0, 1e-12)):
        root = tmp_path / f"run{k}"
        unseen_dataset(root / "dataset", UnseenPlant(params=PLANT), n_collisions=3, seed=7,
                       perturb=rel)
        identify(root / "dataset", root / "out", structure="viscous,coulomb,stribeck",
                 workers=1, page=False)
        docs.append(json.loads((root / "out" / "identification.json").read_text()))
    assert _decisions(docs[0]) == _decisions(docs[1])
    assert docs[0]["selected"] == "viscous"
    assert [e["decision"] for e in docs[0]["knife_edges"]] == [
        e["decision"] for e in docs[1]["knife_edges"]]
