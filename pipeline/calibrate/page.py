"""The calibration's outputs in ``DIR``: ``index.html``, ``calibration.json``, ``calibrated.toml``,
``evaluations.csv`` and ``figures/*.png``.

``calibration.json`` is the whole result (:func:`outcome_document`); the page renders the same
document, so the two never disagree. The page is built on rigtwin's one HTML base
(``rigtwin.pipeline.report.page``: one offline file, figures embedded and linked): target by
target the paper's value beside the twin's before and after calibration, the bootstrap interval
and whether it is met; the parameters with their spread across restarts and identifiability; which
groups of targets pull against each other, and what moves when each is left out; for ``cp``
targets, the travel Table I implies (paper eq. 1 inverted) beside the twin's. Above all of it,
what the calibration did not achieve (``calibration.json``'s ``caveats``), which
``calibrated.toml``'s header repeats.
``calibrated.toml`` holds the calibrated parameters as a manifest's ``[rig]`` table (docs/logs.md).
"""

from __future__ import annotations

import csv
import io
import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from rigtwin.pipeline.calibrate import figures
from rigtwin.pipeline.calibrate.caveats import band_text, caveats, holds_zero
from rigtwin.pipeline.calibrate.objective import Evaluation
from rigtwin.pipeline.calibrate.outcome import CalibrationOutcome
from rigtwin.pipeline.report.page import embedded_figure, render_page, table
from rigtwin.pipeline.report.page import esc as _esc
from rigtwin.pipeline.storage.atomic import atomic_output, write_json

__all__ = ["outcome_document", "render_index", "write_outputs"]


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _clean(value: Any) -> Any:
    """``value`` with every non-finite float as None (strict JSON), recursively."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return _plain(value)


def _params(e: Evaluation) -> dict[str, float]:
    return {k: float(v) for k, v in e.values.items()}


def _travel(outcome: CalibrationOutcome, e: Evaluation, eta: float, cp: float) -> dict[str, Any]:
    """Table I's cp at ``eta`` as the travel it implies (eq. 1 inverted), beside the twin's."""
    real = outcome.space.realise(e.values)
    c0 = real.rig.c0_nms_per_rad / real.gain_scale
    cmax = real.rig.cmax_nms_per_rad / real.gain_scale
    fraction = (cp - c0) / (cmax - c0) if cmax > c0 else math.nan
    implied = -math.log(1 - fraction) / eta if 0 <= fraction < 1 and eta > 0 else math.nan
    rows = e.rows
    mine = rows[(rows["profile"] == "hyperbolic") & np.isclose(rows["eta"], eta)] if len(
        rows) else rows
    twin = float(mine["peak_displacement_mean"].iloc[0]) if len(mine) else math.nan
    return {"eta": eta, "cp": cp, "implied_travel_rad": implied, "twin_travel_rad": twin}


def outcome_document(outcome: CalibrationOutcome) -> dict[str, Any]:
    """``calibration.json``: settings, targets, parameters, restarts, groups, evaluations, and
    ``caveats``: what the calibration did not achieve
    (:func:`~rigtwin.pipeline.calibrate.caveats.caveats`)."""
    best, start, boot, ident = outcome.best, outcome.start, outcome.bootstrap, \
        outcome.identifiability
    targets = []
    for i, t in enumerate(outcome.targets.targets):
        targets.append({
            "index": t.index, "name": t.name, "group": t.group, "statistic": t.statistic,
            "quantity": t.quantity, "of": t.of, "profile": t.profile, "eta": list(t.etas),
            "reduce": t.reduce, "value": t.value, "tolerance": t.tolerance,
            "uncertainty": t.uncertainty, "band": t.band, "unit": t.unit, "source": t.source,
            "note": t.note, "weight": t.weight, "required": t.required,
            "start": _plain(start.statistics[i]),
            "calibrated": _plain(best.statistics[i]),
            "interval": [_plain(boot.low[i]), _plain(boot.high[i])],
            "met": t.met(float(best.statistics[i])), "met_start": t.met(float(start.statistics[i])),
            "met_fraction": _plain(boot.met_fraction[i]),
            "residual": _plain(best.residuals[i]),
        })
    parameters = []
    for k, p in enumerate(outcome.space.free):
        found = [float(r.best.values[p.name]) for r in outcome.search.restarts]
        parameters.append({
            **outcome.space.describe()[k], "calibrated": float(best.values[p.name]),
            "se": _plain(ident.se[k]), "rel_se": _plain(ident.rel_se[k]),
            "identifiable": ident.identifiable[k], "restarts": found,
            "spread": [min(found), max(found)],
        })
    groups = []
    names = list(outcome.space.names)
    for g, group in enumerate(outcome.targets.groups):
        mine = [t for t in targets if t["group"] == group]
        refit, alone = outcome.refits[g], outcome.closest[g]
        groups.append({
            "name": group, "targets": len(mine), "met": sum(t["met"] for t in mine),
            "pull": {n: _plain(v) for n, v in zip(names, outcome.gradients[g], strict=True)},
            "cosine": {h: _plain(outcome.cosines[g, j])
                       for j, h in enumerate(outcome.targets.groups)},
            "refit_without": {"parameters": _params(refit.evaluation),
                              "objective_rest": _plain(refit.objective_rest),
                              "objective_group": _plain(refit.objective_group),
                              "optimum_rest": _plain(refit.optimum_rest),
                              "optimum_group": _plain(refit.optimum_group),
                              "statistics": [_plain(v) for v in refit.evaluation.statistics]},
            "closest_alone": {"parameters": _params(alone.evaluation),
                              "phase": alone.evaluation.phase,
                              "objective_group": _plain(alone.objective_group),
                              "objective_rest": _plain(alone.objective_rest),
                              "statistics": [_plain(v) for v in alone.evaluation.statistics]},
        })
    cp_rows = [t for t in outcome.targets.targets if t.statistic == "cp" and len(t.etas) == 1]
    real = outcome.space.realise(best.values)
    s = outcome.settings
    doc = {
        "title": outcome.targets.title, "targets_file": str(outcome.targets.path),
        "model": s.model, "strikes": s.strikes, "seed": s.seed, "etas": list(
            outcome.targets.etas),
        "settings": {k: _plain(v) for k, v in outcome.info.items()},
        "objective": {"start": _plain(start.objective), "calibrated": _plain(best.objective)},
        "targets": targets, "parameters": parameters,
        "fixed": {k: float(v) for k, v in outcome.space.fixed.items()},
        "identifiability": {"eigenvalues": list(ident.eigenvalues),
                            "weakest": dict(zip(names, ident.weakest, strict=True)),
                            "correlation": [list(r) for r in ident.correlation]},
        "restarts": [{"number": r.number, "start": r.start, "best": _params(r.best),
                      "objective": _plain(r.best.objective), "evaluations": r.evaluations,
                      "generations": r.generations, "stop": r.stop}
                     for r in outcome.search.restarts],
        "groups": groups,
        "table_i_travel": {
            "calibrated": [_travel(outcome, best, t.etas[0], t.value) for t in cp_rows],
        },
        "evaluations": {"total": len(outcome.history), "computed": outcome.computed,
                        "cached": outcome.cached},
        "elapsed_s": outcome.elapsed_s,
        "gain_scale": real.gain_scale,
        "variation": {"contact_stiffness_rel_std": real.variation.contact_stiffness_rel_std,
                      "friction_rel_std": real.variation.friction_rel_std,
                      "contact_offset_std_rad": real.variation.contact_offset_std_rad},
        "rig": real.rig.to_manifest(),
    }
    doc["caveats"] = caveats(doc)
    return doc


# ---------------------------------------------------------------- HTML


def _num(value: Any, digits: int = 4) -> str:
    if value is None:
        return "—"
    x = float(value)
    if not math.isfinite(x):
        return "—"
    return f"{x:.{digits}g}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], cls: str = "") -> str:
    return table(header, rows, cls=cls)


def _image(path: Path, out: Path, caption: str) -> str:
    return embedded_figure(path, out, alt=caption, caption_html=_esc(caption))


def _mark(ok: bool) -> str:
    return "<span class='ok'>met</span>" if ok else "<span class='bad'>not met</span>"


def _targets_html(doc: dict[str, Any]) -> str:
    rows = []
    for t in doc["targets"]:
        band = ("± " + _num(t["tolerance"])) if t["tolerance"] is not None else (
            f"± 2·{_num(t['uncertainty'])}")
        lo, hi = t["interval"]
        rows.append([
            str(t["index"]), _esc(t["group"]), _esc(t["name"]), _esc(t["source"]),
            f"{_num(t['value'])} {band} {_esc(t['unit'])}"
            + (" <i>(required)</i>" if t["required"] else ""), _num(t["start"]),
            f"<b>{_num(t['calibrated'])}</b>", f"[{_num(lo)}, {_num(hi)}]",
            _mark(t["met"]), _num(t["met_fraction"], 2),
        ])
    return _table(["#", "group", "target", "source", "paper (band)", "start", "calibrated twin",
                   "bootstrap 95 %", "", "P(met)"], rows, "num")


def _parameters_html(doc: dict[str, Any]) -> str:
    rows = []
    for p in doc["parameters"]:
        lo, hi = p["spread"]
        se = "—" if p["se"] is None else f"± {_num(p['se'], 2)}"
        rows.append([
            _esc(p["name"]), _esc(p["what"]), _esc(p["unit"]),
            f"[{_num(p['low'])}, {_num(p['high'])}]{' log' if p['log'] else ''}",
            _num(p["start"]), f"<b>{_num(p['calibrated'])}</b>", se,
            "yes" if p["identifiable"] else "<span class='bad'>no</span>",
            f"{_num(lo)} … {_num(hi)}", ", ".join(_num(v) for v in p["restarts"]),
        ])
    weakest = doc["identifiability"]["weakest"]
    combo = " ".join(f"{v:+.2f}·{_esc(n)}" for n, v in weakest.items() if abs(v) >= 0.1)
    return (_table(["parameter", "what", "unit", "bounds", "start", "calibrated",
                    "standard error", "identifiable", "spread over restarts", "restarts"],
                   rows, "num")
            + f"<p>Least pinned combination of the targets (unit-cube eigenvector of the smallest "
              f"eigenvalue of JᵀWJ, {_num(doc['identifiability']['eigenvalues'][0], 3)}): "
              f"{combo or '—'}.</p>")


def _groups_html(doc: dict[str, Any]) -> str:
    groups = doc["groups"]
    names = [g["name"] for g in groups]
    params = [p["name"] for p in doc["parameters"]]
    cos_rows = [[_esc(g["name"]), *(_num(g["cosine"][h], 2) for h in names)] for g in groups]
    pull_rows = []
    for g in groups:
        cells = []
        for name in params:
            v = g["pull"][name]
            arrow = "—" if v is None or abs(v) < 1e-9 else ("↓" if v > 0 else "↑")
            cells.append(f"{arrow} {_num(v, 2)}")
        pull_rows.append([_esc(g["name"]), f"{g['met']}/{g['targets']}", *cells])
    refit_rows = []
    best = {p["name"]: p["calibrated"] for p in doc["parameters"]}
    for g in groups:
        r, a = g["refit_without"], g["closest_alone"]
        still = all(r["parameters"][n] == best[n] for n in params)
        refit_rows.append([
            _esc(g["name"]), *(("—" if still else _num(r["parameters"][n])) for n in params),
            f"{_num(r['optimum_rest'], 3)} → {_num(r['objective_rest'], 3)}",
            f"{_num(r['optimum_group'], 3)} → {_num(r['objective_group'], 3)}",
            _num(a["objective_group"], 3), _esc(", ".join(f"{n}={_num(a['parameters'][n])}"
                                                      for n in params)),
        ])
    values = [[_esc(t["name"]), _num(t["value"]), f"<b>{_num(t['calibrated'])}</b>",
               *(_num(g["refit_without"]["statistics"][i]) for g in groups)]
              for i, t in enumerate(doc["targets"])]
    return (
        "<h3>Which groups pull against each other</h3><p>Cosine between the groups' gradients "
        "at the optimum (−1: they pull the parameters in opposite directions; +1: the same "
        "way). The arrows say which way each group would move each parameter (↑ up, ↓ down).</p>"
        + _table(["", *map(_esc, names)], cos_rows, "num")
        + _table(["group", "met", *map(_esc, params)], pull_rows, "num")
        + "<h3>Refit without each group</h3><p>The damped Gauss–Newton refit of the other "
          "targets, simulated: its parameters, the objective of the targets it kept and of the "
          "group left out; then the best candidate of the search for the group alone. A row of "
          "— is a refit in which no linearised step fitted the kept targets better than the "
          "optimum: there the objective is too far from quadratic for one step to say what "
          "would move, and the cosines above, from the gradients, are the measure of the pull."
          "</p>"
        + _table(["left out", *map(_esc, params), "objective of the kept (optimum → refit)",
                  "of the left out (optimum → refit)",
                  "best alone: objective", "best alone: parameters"], refit_rows, "num")
        + "<details><summary>Every target under each refit</summary>"
        + _table(["target", "paper", "calibrated", *(f"without {_esc(n)}" for n in names)],
                 values, "num small") + "</details>")


def _travel_html(doc: dict[str, Any]) -> str:
    rows = doc["table_i_travel"]["calibrated"]
    if not rows:
        return ""
    body = [[_num(r["eta"]), _num(r["cp"]), _num(r["implied_travel_rad"], 3),
             _num(r["twin_travel_rad"], 3)] for r in rows]
    return ("<h3>Table I as travel</h3><p>By eq. 1, <code>cp = c0 + (cmax − c0)(1 − e^(−η·d))"
            "</code>: each cp of the paper is a peak displacement <i>d</i> of the hyperbolic "
            "runs. The twin's mean hyperbolic peak displacement at the calibrated parameters is "
            "beside it; cp cannot match where the travel does not.</p>"
            + _table(["η", "paper cp", "implied travel d [rad]", "twin travel [rad]"], body,
                     "num"))


def _group_line(doc: dict[str, Any], group: dict[str, Any]) -> str:
    """``Table IV: 6 of 6 met (bands ±40 pp; all 6 wider than the paper's values)``."""
    mine = [t for t in doc["targets"] if t["group"] == group["name"]]
    wide = [t for t in mine if t["met"] and holds_zero(t)]
    bands = band_text(mine)
    extra = ""
    if wide:
        extra = ("; all met only within bands wider than the paper's values"
                 if len(wide) == group["met"] else
                 f"; {len(wide)} of the met only within bands wider than the paper's values")
    return (f"<li><b>{_esc(group['name'])}</b>: {group['met']} of {group['targets']} met "
            f"<span class='band'>(bands {_esc(bands)}{_esc(extra)})</span></li>")


def _caveats_html(doc: dict[str, Any]) -> str:
    """What the calibration did not achieve: before anything offers its result for reuse."""
    items = doc.get("caveats") or []
    if not items:
        return ""
    return ("<div id='caveats' class='note'><b>What this calibration did not achieve</b> (read "
            "before reusing <code>calibrated.toml</code>):<ul>"
            + "".join(f"<li>{_esc(c)}.</li>" for c in items) + "</ul></div>")


def render_index(doc: dict[str, Any], figs: Sequence[tuple[Path, str]], out: Path) -> str:
    """The page (module docstring) of ``doc`` with the figures ``(path, caption)``."""
    met = sum(t["met"] for t in doc["targets"])
    verdicts = "".join(_group_line(doc, g) for g in doc["groups"])
    settings = _table(["setting", "value"], [[_esc(k), _esc(v)] for k, v in
                                             doc["settings"].items()], "kv")
    body = f"""<p class='optimum' id='verdict'>{met} of {len(doc['targets'])} targets met;
objective (mean squared residual, in bands) {_num(doc['objective']['start'], 3)} at the start →
<b>{_num(doc['objective']['calibrated'], 3)}</b> calibrated.</p><ul>{verdicts}</ul>
{_caveats_html(doc)}
<h2 id='targets'>Targets</h2><p>The twin's statistic at the calibrated parameters (the strikes
of seed {doc['seed']}), its parametric-bootstrap 95 % interval (the calibrated twin again with
{doc['settings'].get('bootstrap')} fresh sets of strikes) and how often such a replicate meets the
target.</p><div class='scroll'>{_targets_html(doc)}</div>
{_travel_html(doc)}
<h2 id='parameters'>Parameters</h2>{_parameters_html(doc)}
<h2 id='tension'>Tension between targets</h2>{_groups_html(doc)}
<h2 id='figures'>Figures</h2>{''.join(_image(p, out, c) for p, c in figs)}
<h2 id='settings'>Settings</h2>{settings}
<p>Files: <a href='calibration.json'>calibration.json</a> (everything on this page) ·
<a href='calibrated.toml'>calibrated.toml</a> (the calibrated [rig] table) ·
<a href='evaluations.csv'>evaluations.csv</a> (every evaluation) · results/ (the stored
sweep rows, one Parquet file per evaluation).</p>"""
    subtitle = (f"model {doc['model']} · {doc['strikes']} strikes per condition · η ∈ "
                f"{', '.join(f'{e:g}' for e in doc['etas'])} · {doc['evaluations']['total']} "
                f"evaluations ({doc['evaluations']['computed']} computed, "
                f"{doc['evaluations']['cached']} from the store) · {doc['elapsed_s']:.0f} s")
    return render_page(title=f"rigtwin calibrate — {doc['title']}", subtitle=subtitle, body=body,
                       nav=[("targets", "Targets"), ("parameters", "Parameters"),
                            ("tension", "Tension"), ("figures", "Figures"),
                            ("settings", "Settings")])


def _write_text(path: Path, text: str) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _evaluations_csv(outcome: CalibrationOutcome) -> str:
    buffer = io.StringIO()
    names = list(outcome.space.names)
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["phase", "seed", "key", "objective", *names,
                     *(t.name for t in outcome.targets.targets)])
    for e in outcome.history:
        writer.writerow([e.phase, e.seed, e.key, repr(e.objective),
                         *(repr(float(e.values[n])) for n in names),
                         *(repr(float(v)) for v in e.statistics)])
    return buffer.getvalue()


def _calibrated_toml(doc: dict[str, Any]) -> str:
    v = doc["variation"]
    free = ", ".join(f"{p['name']} = {p['calibrated']:.6g}" for p in doc["parameters"])
    header = (f"# rigtwin calibrate: the {doc['model']} model calibrated to {doc['targets_file']}\n"
              f"# ({sum(t['met'] for t in doc['targets'])} of {len(doc['targets'])} targets met; "
              f"objective {_num(doc['objective']['calibrated'], 4)}). Free parameters: {free}.\n"
              f"# Strike-to-strike variation (not a [rig] key): contact stiffness "
              f"{v['contact_stiffness_rel_std']:.4g} relative, drag {v['friction_rel_std']:.4g} "
              f"relative, contact offset {v['contact_offset_std_rad']:.4g} rad (std).\n")
    for caveat in doc.get("caveats") or []:
        header += "# Caution: " + "\n#   ".join(textwrap.wrap(caveat + ".", 88)) + "\n"
    return header + tomli_w.dumps({"rig": doc["rig"]})


def write_outputs(outcome: CalibrationOutcome, out: Path) -> Path:
    """Write every output of the calibration into ``out``; return the page's path."""
    out = Path(out)
    folder = out / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    doc = _clean(outcome_document(outcome))
    figs = [
        (figures.targets_figure(outcome, folder / "targets.png"),
         "Every target: the twin against the paper before (×) and after (●) calibration"),
        (figures.parameters_figure(outcome, folder / "parameters.png"),
         "Where the restarts ended in each parameter's bounds"),
        (figures.convergence_figure(outcome, folder / "convergence.png"),
         "Best objective against evaluations, per restart"),
        (figures.refit_figure(outcome, folder / "refits.png"),
         "Parameter moves of the refit without each group"),
    ]
    write_json(out / "calibration.json", doc)
    _write_text(out / "calibrated.toml", _calibrated_toml(doc))
    _write_text(out / "evaluations.csv", _evaluations_csv(outcome))
    page = out / "index.html"
    _write_text(page, render_index(doc, figs, out))
    return page
