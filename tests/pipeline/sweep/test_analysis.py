"""The sweep's analysis on constructed result tables: the force constraint, bootstrap intervals,
the indistinguishable set, the Pareto objective pruning, optimum.json and the page."""

from __future__ import annotations

import html
import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rigtwin.pipeline.errors import PipelineError
from rigtwin.pipeline.storage.atomic import write_json
from rigtwin.pipeline.sweep.analysis import (
    ObjectiveNoise,
    analyse,
    bootstrap_rows,
    force_limit,
    prune_objectives,
    resample_counts,
)
from rigtwin.pipeline.sweep.evaluate import RESULT_SCHEMA, STRIKE_COLUMNS
from rigtwin.pipeline.sweep.grid import parse_grid
from rigtwin.pipeline.sweep.page import write_page
from rigtwin.twin.damping import PROFILE_KINDS

STRIKES = 12
LIMIT = force_limit(50.0)  # docs/rig.md's load cell
_NOMINAL = {"peak_force": 1.0, "peak_velocity": 1.0, "peak_displacement": 0.05, "rms_power": 1.0}


def _row(candidate: int, profile: str, strikes: dict[str, np.ndarray], *,
         seed: int) -> dict[str, object]:
    """A result row whose statistics follow from its strikes as docs/metrics.md defines them."""
    row: dict[str, object] = {
        "candidate": candidate, "candidate_key": f"design-{candidate}", "eta": 0.5 * candidate,
        "c0_nms_per_rad": 0.2, "cmax_nms_per_rad": 5.0, "amplitude_rad": 4.97,
        "frequency_hz": 1.0, "seed": seed, "source": "twin", "profile": profile,
        "damping_nms_per_rad": math.nan if profile == "hyperbolic" else 1.0,
        "strikes": STRIKES,
    }
    cvr = 0.0
    for q, column in STRIKE_COLUMNS.items():
        values = np.asarray(strikes[q], dtype=float)
        done = values[np.isfinite(values)]
        mean = float(done.mean()) if done.size else math.nan
        std = float(done.std(ddof=1)) if done.size > 1 else math.nan
        row.update({f"{q}_mean": mean, f"{q}_std": std, f"{q}_cv": std / mean,
                    column: values.tolist()})
        if q != "rms_power":
            cvr += std / mean
    forces = np.asarray(strikes["peak_force"], dtype=float)
    row.update(n=int(np.isfinite(forces).sum()), cvr=cvr,
               peak_force_max=float(np.nanmax(forces)) if np.isfinite(forces).any()
               else math.nan)
    return row


def _design(candidate: int, *, seed: int, force_n: float, power_w: float = 5.0,
            scatter: float = 0.1, constant_force_n: float | None = None,
            constants: bool = True) -> list[dict[str, object]]:
    """The three rows of one design; the strikes' scatter is drawn from ``seed`` (the same seed:
    the same strikes, as under common strikes), the constants' forces peak at
    ``constant_force_n`` (default: as the hyperbolic profile's)."""
    z = np.random.default_rng(seed).standard_normal((len(_NOMINAL), STRIKES))
    rows = []
    for profile in (kind.value for kind in PROFILE_KINDS):
        level = force_n if profile == "hyperbolic" else (constant_force_n or force_n)
        means = {**_NOMINAL, "peak_force": level, "rms_power": power_w}
        strikes = {q: means[q] * (1 + scatter * z[i]) for i, q in enumerate(_NOMINAL)}
        if profile != "hyperbolic" and not constants:  # not run: no complete strike
            strikes = {q: np.full(STRIKES, math.nan) for q in _NOMINAL}
        rows.append(_row(candidate, profile, strikes, seed=seed))
    return rows


def _table(*designs: list[dict[str, object]]) -> pd.DataFrame:
    frame = pd.DataFrame([row for rows in designs for row in rows])
    return frame[RESULT_SCHEMA.names]


def test_infeasible_designs_are_greyed_and_never_recommended(tmp_path: Path) -> None:
    table = _table(
        _design(0, seed=1, force_n=30.0, scatter=0.12),
        # the smallest Cvr of all, but its peak constant overloads the 50 N cell
        _design(1, seed=2, force_n=30.0, scatter=0.02, constant_force_n=60.0),
        _design(2, seed=3, force_n=30.0, scatter=0.10, power_w=4.0),
        # its constants never struck completely: unmeasured, not infeasible
        _design(3, seed=4, force_n=30.0, scatter=0.01, constants=False),
    )
    analysis = analyse(table, limit=LIMIT, n_boot=300, seed=0)
    assert list(analysis.designs["status"]) == ["feasible", "infeasible", "feasible",
                                                "unmeasured"]
    assert (analysis.n_feasible, analysis.n_infeasible, analysis.n_unmeasured) == (2, 1, 1)
    assert analysis.designs.loc[1, "design_peak_force_max"] > 50.0
    assert analysis.optimum is not None
    assert int(analysis.optimum["candidate"]) == 2  # 1 has less scatter but is infeasible
    assert analysis.unconstrained is not None
    assert int(analysis.unconstrained["candidate"]) == 3  # the smallest Cvr, but unmeasured
    assert set(analysis.front["candidate"]) <= {0, 2}
    assert set(analysis.indistinguishable["candidate"]) <= {0, 2}
    assert 2 in set(analysis.indistinguishable["candidate"])
    spec = parse_grid("eta=0:1.5:4")
    document = analysis.document(spec)
    assert document["n_infeasible"] == 1
    assert document["n_feasible"] == 2
    assert document["argmin_cvr"]["candidate"] == 2
    assert document["argmin_cvr"]["feasible"] is True
    low, high = document["argmin_cvr"]["cvr_ci95"]
    assert low < document["argmin_cvr"]["cvr"] < high
    assert document["argmin_cvr"]["design_peak_force_max"] <= 50.0
    assert "strike_peak_force_n" not in document["argmin_cvr"]
    assert document["note"] is None
    assert 1 not in document["pareto_front_candidates"]

    page = write_page(tmp_path, analysis, spec=spec, settings={"grid": spec.text}).read_text()
    assert page.count('<tr class="infeasible">') == 2  # design 1 and 3 in "Every design"
    assert "2 of 4 designs are feasible" in page
    assert "1 is not (greyed below" in page
    assert "1 has a profile without a complete strike" in page
    assert "peak force, max of all profiles [N]" in page
    assert "Each design met its own strikes (--independent)" in page  # four seeds


UNITLESS_HEADERS = {"design", "profile", "feasible?", "objective (minimised)", "in the front"}


def test_page_headers_carry_units_and_tables_scroll_in_their_box(tmp_path: Path) -> None:
    table = _table(*(_design(i, seed=1, force_n=30.0 + 10 * i, scatter=0.1 - 0.01 * i)
                     for i in range(4)))
    analysis = analyse(table, limit=LIMIT, n_boot=200, seed=0)
    assert analysis.n_infeasible == 2  # 50 N and 60 N on average: strikes above the cell's range
    spec = parse_grid("eta=0:1.5:4")
    text = write_page(tmp_path, analysis, spec=spec, settings={"grid": spec.text}).read_text()
    data = text.split("<h2>Settings</h2>")[0]  # the settings table's rows are names, not data
    headers = {html.unescape(h) for h in re.findall(r"<th>(.*?)</th>", data)}
    assert "Cvr, 95 % CI [1]" in headers
    missing = sorted(h for h in headers if "[" not in h and h not in UNITLESS_HEADERS
                     and not h.startswith(("spread", "noise")))
    assert missing == []
    assert not any("_" in h for h in headers), "raw field names as headers"
    assert text.count("<table") == text.count('<div class="scroll')
    assert "Every design met the same strikes, so the difference to the best is judged" in text


def test_no_feasible_design_gives_null_and_a_note(tmp_path: Path) -> None:
    table = _table(_design(0, seed=1, force_n=260.0), _design(1, seed=2, force_n=270.0,
                                                              constant_force_n=700.0))
    analysis = analyse(table, limit=LIMIT, n_boot=200, seed=0)
    assert analysis.optimum is None
    assert analysis.best_including_constants is None
    assert analysis.front.empty
    assert analysis.indistinguishable.empty
    spec = parse_grid("eta=0:0.5:2")
    document = analysis.document(spec)
    assert document["argmin_cvr"] is None
    assert document["best_including_constants"] is None
    assert document["indistinguishable_candidates"] == []
    assert document["n_infeasible"] == 2
    assert document["n_feasible"] == 0
    note = document["note"]
    assert note.startswith("no design is feasible: each of the 2 measured designs reaches a "
                           "peak force above 50 N, the load cell's range (load_cell_range_n)")
    assert "candidate 0, peaks at" in note
    # every design still has its interval, for the page and for scripts
    assert np.isfinite(analysis.designs[["cvr_ci95_low", "cvr_ci95_high"]].to_numpy()).all()
    write_json(tmp_path / "optimum.json", document)
    assert json.loads((tmp_path / "optimum.json").read_text())["argmin_cvr"] is None
    page = write_page(tmp_path, analysis, spec=spec, settings={}).read_text()
    assert "<b>No recommendation.</b> no design is feasible" in page
    assert "0 of 2 designs are feasible" in page


@pytest.mark.determinism
def test_the_bootstrap_is_deterministic_under_a_seed() -> None:
    table = _table(_design(0, seed=1, force_n=30.0), _design(1, seed=2, force_n=32.0))
    first = bootstrap_rows(table, n_boot=400, seed=7)
    again = bootstrap_rows(table, n_boot=400, seed=7)
    other = bootstrap_rows(table, n_boot=400, seed=8)
    for name in ("cvr", "peak_force_mean", "rms_power_mean"):
        np.testing.assert_array_equal(first[name], again[name])
        assert not np.array_equal(first[name], other[name])
    # a row's resamples do not depend on the rows around it or their order: the strikes drawn
    # are the same (below, by their counts), and so are the statistics up to the rounding of
    # sums that numpy blocks otherwise for another number of rows (1e-15 relative)
    reversed_rows = bootstrap_rows(table.iloc[::-1].reset_index(drop=True), n_boot=400, seed=7)
    np.testing.assert_allclose(reversed_rows["cvr"][::-1], first["cvr"], rtol=1e-12)
    alone = bootstrap_rows(table.iloc[3:6].reset_index(drop=True), n_boot=400, seed=7)
    np.testing.assert_allclose(alone["cvr"], first["cvr"][3:6], rtol=1e-12)
    # each resample's statistics are docs/metrics.md's, on the strikes it drew
    counts = resample_counts(7, int(table.loc[4, "seed"]), n_boot=400, strikes=STRIKES)
    assert (counts.sum(axis=1) == STRIKES).all()
    for b in (0, 1, 399):
        drawn = {q: np.repeat(np.asarray(table.loc[4, c], dtype=float), counts[b].astype(int))
                 for q, c in STRIKE_COLUMNS.items()}
        cvr = sum(drawn[q].std(ddof=1) / drawn[q].mean()
                  for q in ("peak_force", "peak_velocity", "peak_displacement"))
        assert first["cvr"][4, b] == pytest.approx(cvr, rel=1e-12)
        assert first["rms_power_mean"][4, b] == pytest.approx(drawn["rms_power"].mean(),
                                                               rel=1e-12)
    analysis = analyse(table, limit=LIMIT, n_boot=400, seed=7)
    assert analysis.designs["cvr_ci95_low"].equals(
        analyse(table, limit=LIMIT, n_boot=400, seed=7).designs["cvr_ci95_low"])
    with pytest.raises(PipelineError, match="bootstrap resamples 0: need at least 1"):
        bootstrap_rows(table, n_boot=0)


def test_incomplete_strikes_are_left_out_of_each_resample() -> None:
    rows = _design(0, seed=3, force_n=30.0)
    strikes = {q: np.asarray(rows[0][c], dtype=float) for q, c in STRIKE_COLUMNS.items()}
    for q in strikes:
        strikes[q][[0, 5]] = math.nan  # two incomplete strikes (docs/metrics.md)
    table = _table([_row(0, "hyperbolic", strikes, seed=3)])
    assert table.loc[0, "n"] == STRIKES - 2
    boot = bootstrap_rows(table, n_boot=50, seed=1)
    counts = resample_counts(1, 3, n_boot=50, strikes=STRIKES)
    for b in range(50):
        drawn = {q: np.repeat(v, counts[b].astype(int)) for q, v in strikes.items()}
        drawn = {q: v[np.isfinite(v)] for q, v in drawn.items()}
        cvr = sum(drawn[q].std(ddof=1) / drawn[q].mean()
                  for q in ("peak_force", "peak_velocity", "peak_displacement"))
        assert boot["cvr"][0, b] == pytest.approx(cvr, rel=1e-12)


def _shifted(rows: list[dict[str, object]], candidate: int,
             by: float) -> list[dict[str, object]]:
    """``rows`` as design ``candidate``: the same strikes, each peak raised by ``by`` × its
    nominal value (the scatter unchanged, so every cv, and Cvr, is a little smaller)."""
    out = []
    for row in rows:
        strikes = {q: np.asarray(row[column], dtype=float)
                   + (by * _NOMINAL[q] if q != "rms_power" else 0.0)
                   for q, column in STRIKE_COLUMNS.items()}
        out.append(_row(candidate, str(row["profile"]), strikes, seed=int(row["seed"])))
    return out


def test_rows_of_the_same_strikes_resample_jointly() -> None:
    base = _design(0, seed=1, force_n=1.0)
    table = _table(base, _shifted(base, 1, 0.03))
    boot = bootstrap_rows(table, n_boot=500, seed=0)
    assert (boot["cvr"][3] < boot["cvr"][0]).all()  # the same strikes in every resample
    analysis = analyse(table, limit=LIMIT, n_boot=500, seed=0)
    assert analysis.optimum is not None
    assert int(analysis.optimum["candidate"]) == 1
    # a difference far below either interval's width, which the paired bootstrap resolves
    assert list(analysis.indistinguishable["candidate"]) == [1]
    assert list(analysis.overlapping["candidate"]) == [1, 0]
    low, high = analysis.designs.loc[0, ["cvr_diff_ci95_low", "cvr_diff_ci95_high"]]
    assert 0 < low < high
    # the same designs on independent strikes: the difference is lost in the noise
    other = _design(0, seed=99, force_n=1.0)
    independent = analyse(_table(other, _shifted(base, 1, 0.03)), limit=LIMIT, n_boot=500,
                          seed=0)
    assert len(independent.indistinguishable) == 2


def test_pareto_objectives_below_their_noise_are_dropped() -> None:
    # the peak force differs in the fifth digit, the power by 2 W: only the power separates them
    table = _table(*(_design(i, seed=1, force_n=30.0 + 1e-4 * i, power_w=5.0 + 2.0 * i)
                     for i in range(4)))
    analysis = analyse(table, limit=LIMIT, n_boot=300, seed=0)
    verdicts = {o.objective: o for o in analysis.objectives}
    assert not verdicts["peak_force_mean"].kept
    assert verdicts["peak_force_mean"].spread == pytest.approx(3e-4, rel=0.1)
    # ≈ 10 % scatter of 30 N over √12 strikes: a thousand times the spread
    assert verdicts["peak_force_mean"].noise_se > 1000 * verdicts["peak_force_mean"].spread
    assert verdicts["rms_power_mean"].kept
    assert "rms_power_mean" in analysis.kept_objectives
    # Cvr is the same for all four (the same relative scatter): dropped as well
    assert not verdicts["cvr"].kept
    assert list(analysis.front["candidate"]) == [0]
    document = analysis.document(parse_grid("eta=0:1.5:4"))
    assert document["pareto_objectives"] == ["rms_power_mean"]
    assert [d["objective"] for d in document["pareto_objectives_dropped"]] == [
        "peak_force_mean", "cvr"]
    assert document["pareto_front_candidates"] == [0]


def test_with_no_objective_left_no_design_dominates_another() -> None:
    table = _table(*(_design(i, seed=1, force_n=30.0 + 1e-4 * i) for i in range(3)))
    analysis = analyse(table, limit=LIMIT, n_boot=200, seed=0)
    assert analysis.kept_objectives == ()
    assert sorted(analysis.front["candidate"]) == [0, 1, 2]


def test_prune_objectives_compares_spread_with_the_median_error() -> None:
    designs = pd.DataFrame({
        "peak_force_mean": [10.0, 10.5, 11.0], "peak_force_mean_se": [0.2, 0.9, 0.3],
        "cvr": [0.20, 0.21, 0.19], "cvr_se": [0.05, 0.04, 0.06],
        "rms_power_mean": [1.0, math.nan, 3.0], "rms_power_mean_se": [0.1, 0.1, math.nan],
    })
    verdicts = prune_objectives(designs)
    assert verdicts == (
        ObjectiveNoise(objective="peak_force_mean", spread=1.0, noise_se=0.3),
        ObjectiveNoise(objective="cvr", spread=pytest.approx(0.02), noise_se=0.05),
        ObjectiveNoise(objective="rms_power_mean", spread=2.0, noise_se=0.1),
    )
    assert [v.kept for v in verdicts] == [True, False, True]


def test_an_optimum_close_to_the_limit_gets_a_warning() -> None:
    near = analyse(_table(_design(0, seed=1, force_n=47.0, scatter=0.02)), limit=LIMIT,
                   n_boot=100)
    assert near.margin_note is not None
    assert near.margin_note.endswith("is within 10 % of the 50 N limit: a longer test will meet "
                                     "larger peaks; give --max-force-n for a margin")
    far = analyse(_table(_design(0, seed=1, force_n=30.0, scatter=0.02)), limit=LIMIT,
                  n_boot=100)
    assert far.margin_note is None


def test_the_force_limit() -> None:
    assert force_limit(50.0).limit_n == 50.0
    assert force_limit(50.0).source == "load_cell_range_n"
    tighter = force_limit(50.0, 40.0)
    assert (tighter.limit_n, tighter.source) == (40.0, "--max-force-n")
    assert tighter.describe() == "40 N, --max-force-n (the load cell's range is 50 N)"
    # a limit above the cell's range cannot make a saturated reading trustworthy
    assert force_limit(50.0, 80.0).limit_n == 50.0
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(PipelineError, match=r"--max-force-n .*: the force limit must be a "
                                                r"number > 0"):
            force_limit(50.0, bad)


# ---------------------------------------------------------------- verdicts and the last bit


def _verdicts(table: pd.DataFrame) -> tuple[object, ...]:
    analysis = analyse(table, limit=LIMIT, n_boot=300, seed=0)
    designs = analysis.designs
    return (None if analysis.optimum is None else int(analysis.optimum["candidate"]),
            tuple(designs["status"]), tuple(designs["indistinguishable"]),
            tuple(designs["on_front"]), analysis.kept_objectives, tuple(designs["knife_edges"]))


def _perturbed(table: pd.DataFrame, seed: int, rel: float = 1e-12) -> pd.DataFrame:
    """Every strike value and statistic moved by up to ``rel`` of itself (random signs)."""
    rng = np.random.default_rng(seed)
    out = table.copy()
    for column in out.columns:
        if column in STRIKE_COLUMNS.values():
            out[column] = [list(np.asarray(v, float) * (1 + rel * rng.uniform(-1, 1, len(v))))
                           for v in out[column]]
        elif out[column].dtype == float and column not in ("eta", "damping_nms_per_rad"):
            out[column] = out[column] * (1 + rel * rng.uniform(-1, 1, len(out)))
    return out


@pytest.mark.determinism
def test_verdicts_on_a_knife_edge_do_not_flip_under_last_bit_perturbations() -> None:
    """Ties that another machine's last bits could break either way: two designs of the same
    strikes (their Cvr equal: the optimum a tie, each indistinguishable from the other, neither
    dominating) and a design whose largest peak sits at the 50 N limit. Perturbed by 1e-12
    relative, as other SIMD kernels or BLAS would, every verdict stays, and each is reported as
    a knife edge."""
    same = _design(0, seed=5, force_n=30.0)
    twin = [{**row, "candidate": 1, "candidate_key": "design-1", "eta": 0.5} for row in same]
    at_limit = _design(2, seed=9, force_n=30.0, scatter=0.05)
    for row in at_limit:  # its largest strike peaks exactly at the limit
        strikes = np.asarray(row["strike_peak_force_n"], dtype=float)
        strikes[np.argmax(strikes)] = 50.0
        row.update(_row(2, str(row["profile"]), {
            "peak_force": strikes, **{q: np.asarray(row[c], float) for q, c in
                                      STRIKE_COLUMNS.items() if q != "peak_force"}},
            seed=9))
    table = _table(same, twin, at_limit, _design(3, seed=11, force_n=31.0, scatter=0.2))
    reference = _verdicts(table)
    optimum, status, indistinguishable, _, _, edges = reference
    assert optimum in (0, 1)
    assert optimum == 0  # the tie goes to the lowest candidate
    assert status[2] == "infeasible"  # a peak at the limit may be a saturated reading
    assert indistinguishable[0]
    assert indistinguishable[1]
    assert "optimum" in edges[0]
    assert "optimum" in edges[1]
    assert "feasibility" in edges[2]
    document = analyse(table, limit=LIMIT, n_boot=300, seed=0).document(parse_grid("eta=0:1.5:4"))
    assert any("candidate 2" in line and "force limit" in line
               for line in document["knife_edges"])
    for seed in range(6):
        assert _verdicts(_perturbed(table, seed)) == reference, seed


def test_verdicts_with_room_to_spare_report_no_knife_edge() -> None:
    table = _table(_design(0, seed=1, force_n=30.0), _design(1, seed=2, force_n=32.0,
                                                             scatter=0.3))
    analysis = analyse(table, limit=LIMIT, n_boot=300, seed=0)
    assert list(analysis.designs["knife_edges"]) == ["", ""]
    assert analysis.document(parse_grid("eta=0:1.5:4"))["knife_edges"] == []
