"""``index.html``: the report page a person opens first, self-contained and offline.

One HTML file, no external resource: the CSS is inline, there is no JavaScript, and every figure
is embedded as a base64 ``data:`` URI (each also links to its PNG in ``figures/``). Every piece
of text that comes from data (names, paths, parameters) goes through
:func:`rigtwin.pipeline.report.page.esc`, the escaping of the page base all rigtwin's pages share.

Contents, top to bottom: the campaign(s) and provenance (command line, date, software version,
every input with its SHA-256, rig parameters per source, how the simulated runs were made);
Table I (cp, cm derived beside the paper's, and which constants each source's constant runs
used); Tables II/III (α, β of the mean and the standard deviation of each quantity, bootstrap
95 % CIs, significant changes marked, the paper's numbers beside, and again which constants);
Table IV (Cvr); the figures (paper Figs. 3–8, distributions); and per condition the
twin beside the hardware (metric table with differences, overlays of force, θr, θ̇r).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rigtwin.pipeline.analysis.metrics import PAPER_TABLE_I
from rigtwin.pipeline.report import constants_used as used
from rigtwin.pipeline.report import figures as fig
from rigtwin.pipeline.report import verdict as verdicts
from rigtwin.pipeline.report.page import embedded_figure, esc, render_page, table
from rigtwin.pipeline.report.paper_tables import (
    PAPER_TABLE_II,
    PAPER_TABLE_III,
    PAPER_TABLE_IV,
    PaperAB,
)
from rigtwin.pipeline.storage.atomic import atomic_output
from rigtwin.pipeline.storage.dataset import LogRecord
from rigtwin.twin import SIMULATORS
from rigtwin.twin.damping import PROFILE_KINDS, ProfileKind

__all__ = ["DatasetInfo", "PageContent", "render_index", "write_index"]

SIMULATED_SOURCES = frozenset(entry.source for entry in SIMULATORS.values())
"""The ``source`` of every simulator: their α/β stand beside the paper's simulation (Table II)."""


@dataclass(frozen=True, kw_only=True)
class DatasetInfo:
    """Provenance of one dataset folder, gathered from its logs' metadata."""

    path: str
    logs: tuple[Mapping[str, Any], ...]
    """Per log: source, campaign, log, profile, eta, damping, key, software_version, inputs
    (file → SHA-256), params, run, thresholds, quality, clock_offset_s."""

    @classmethod
    def of(cls, path: Path, records: Iterable[LogRecord]) -> DatasetInfo:
        logs = []
        for record in records:
            meta = record.meta
            logs.append({
                "source": meta.source, "campaign": meta.campaign, "log": meta.log,
                "profile": meta.profile, "eta": meta.eta,
                "damping_nms_per_rad": meta.damping_nms_per_rad, "key": meta.key,
                "software_version": meta.software_version, "inputs": dict(meta.inputs),
                "params": dict(meta.params), "run": dict(meta.run),
                "thresholds": dict(meta.thresholds), "quality": dict(meta.quality),
                "clock_offset_s": meta.clock_offset_s,
            })
        return cls(path=str(path), logs=tuple(logs))


@dataclass(frozen=True, kw_only=True, eq=False)
class PageContent:
    """Everything the page shows (tables with the columns of docs/metrics.md and
    report/build.py)."""

    datasets: tuple[DatasetInfo, ...]
    trials: pd.DataFrame
    summary: pd.DataFrame
    comparison: pd.DataFrame
    constants: pd.DataFrame
    figures: Mapping[str, Path]
    overlays: Mapping[tuple[str, float], Path]
    command: str
    created_utc: str
    software_version: str
    n_boot: int
    seed: int
    notes: tuple[str, ...] = ()
    """What the reader should know about the inputs (logs given twice, counted once)."""
    identification: Mapping[str, Any] | None = None
    """An ``identification.json`` document (``rigtwin identify``), shown first."""
    fit_page: str | None = None
    """The fit page of that identification, relative to the report folder."""


# ---------------------------------------------------------------- small helpers


def _num(value: Any, digits: int = 4) -> str:
    """``value`` with ``digits`` significant digits (fixed notation; floating-point noise below
    1e-12 shown as 0); non-finite as an em dash."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        return esc(value)
    if not math.isfinite(x):
        return "—"
    if abs(x) < 1e-12:
        return "0"
    if abs(x) >= 10 ** digits:
        return f"{x:.0f}"
    decimals = min(8, max(0, digits - 1 - math.floor(math.log10(abs(x)))))
    return f"{x:.{decimals}f}"


def _count(value: float) -> str:
    return "—" if not math.isfinite(value) else str(int(value))


def _pct(value: Any) -> str:
    """A percentage with one decimal (−0.0 shown as 0.0)."""
    x = float(value)
    if not math.isfinite(x):
        return "—"
    text = f"{x:.1f}"
    return "0.0" if text == "-0.0" else text


def _sources(frame: pd.DataFrame) -> list[str]:
    return fig.sorted_sources(frame["source"]) if len(frame) else []


def _eta_match(frame: pd.DataFrame, eta: float) -> pd.DataFrame:
    return frame[np.isclose(frame["eta"].astype(float), eta)]


def _paper_lookup(table: PaperAB, eta: float, quantity: str, statistic: str) -> tuple[
        float, float] | None:
    for (e, q, s), value in table.items():
        if math.isclose(e, eta, abs_tol=1e-9) and q == quantity and s == statistic:
            return value
    return None


# ---------------------------------------------------------------- sections


def _provenance(content: PageContent) -> str:
    parts = ["<h2 id='provenance'>Provenance</h2>"]
    meta_rows = [
        ("command", f"<code>{esc(content.command)}</code>"),
        ("created (UTC)", esc(content.created_utc)),
        ("rigtwin version (report)", esc(content.software_version)),
        ("bootstrap", f"{content.n_boot} resamples per condition, seed {content.seed}; "
                      "percentile 95 % intervals"),
    ]
    versions = sorted({str(log["software_version"]) for d in content.datasets for log in d.logs})
    meta_rows.append(("rigtwin version (datasets)", esc(", ".join(versions))))
    parts.append("<table class='kv'><tbody>" + "".join(
        f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in meta_rows) + "</tbody></table>")

    rows = []
    for d in content.datasets:
        trials = content.trials
        srcs = sorted({log["source"] for log in d.logs})
        camps = sorted({log["campaign"] for log in d.logs})
        mine = trials[trials["source"].isin(srcs) & trials["campaign"].isin(camps)]
        rows.append([f"<code>{esc(d.path)}</code>", esc(", ".join(srcs)), esc(", ".join(camps)),
                     str(len(d.logs)), f"{int(mine['complete'].sum())} / {len(mine)}"])
    parts.append("<h3>Datasets</h3>")
    parts.append(table(["dataset", "source(s)", "campaign(s)", "logs",
                         "complete / all collisions"], rows))

    rows = []
    for d in content.datasets:
        for log in d.logs:
            inputs = log["inputs"] or {"(none: simulated run)": ""}
            quality = {k: v for k, v in log["quality"].items() if v not in (None, 0, [], {}, "")}
            extra = []
            if log["clock_offset_s"] is not None:
                extra.append(f"clock offset {_num(log['clock_offset_s'], 4)} s")
            if quality:
                extra.append(json.dumps(quality, sort_keys=True, default=str))
            for name, digest in inputs.items():
                rows.append([esc(log["source"]), esc(log["campaign"]), esc(log["log"]),
                             esc(log["profile"]), _num(log["eta"], 2), f"<code>{esc(name)}</code>",
                             f"<code class='hash'>{esc(digest)}</code>", esc("; ".join(extra))])
    parts.append("<h3>Inputs (SHA-256)</h3>")
    opened = " open" if len(rows) <= 16 else ""
    parts.append(f"<details{opened}><summary>{len(rows)} input file(s) of "
                 f"{sum(len(d.logs) for d in content.datasets)} log(s)</summary>"
                 + table(["source", "campaign", "log", "profile", "η", "input file", "SHA-256",
                           "quality / clock"], rows, cls="small") + "</details>")

    parts.append(_channel_mappings(content))
    parts.append(_parameters(content))
    parts.append(_runs(content))
    thresholds = sorted({json.dumps(log["thresholds"], sort_keys=True)
                         for d in content.datasets for log in d.logs})
    parts.append("<p>Segmentation thresholds: "
                 + esc("; ".join(t if t != "{}" else "docs/metrics.md defaults (F_on = 1 N, "
                                 "F_off = 0.5 N, W = 0.5 s)" for t in thresholds)) + "</p>")
    return "\n".join(parts)


def _channel_mappings(content: PageContent) -> str:
    """Per hardware log, the channel mapping ingest applied (docs/channels.md)."""
    rows = []
    for d in content.datasets:
        for log in d.logs:
            for signal, m in dict(log["quality"].get("channels") or {}).items():
                what = m.get("field") or m.get("joint") or ""
                scale = m.get("scale", m.get("scales", {}).get("position", ""))
                unit = m.get("unit", m.get("units", {}).get("position", ""))
                tare = m.get("tare_subtracted_n")
                offset = m.get("clock_offset_s")
                rows.append([esc(log["log"]), esc(signal), f"<code>{esc(m.get('source', ''))}"
                             "</code>", esc(what), esc(unit), esc(scale),
                             "" if tare is None else _num(tare, 4),
                             esc(m.get("clock", "")) + ("" if offset is None
                                                        else f" {_num(offset, 6)} s")])
    if not rows:
        return ""
    return ("<h3>Channel mapping</h3>" + table(
        ["log", "signal", "topic / file", "joint / field", "unit", "scale", "tare [N]",
         "clock"], rows, cls="small"))


def _flat(mapping: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    out: dict[str, str] = {}
    for key, value in mapping.items():
        if isinstance(value, Mapping):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = json.dumps(value, default=str)
    return out


def _runs(content: PageContent) -> str:
    """How the simulated runs were made: per source and campaign the settings all its runs
    share, then (folded) what differs per run (seeds, mostly)."""
    groups: dict[tuple[str, str], list[tuple[str, dict[str, str]]]] = {}
    for d in content.datasets:
        for log in d.logs:
            if log["run"]:
                groups.setdefault((log["source"], log["campaign"]), []).append(
                    (str(log["log"]), _flat(log["run"])))
    if not groups:
        return ""
    shared_rows, own_rows = [], []
    for (source, campaign), runs in sorted(groups.items()):
        keys = set.intersection(*(set(r) for _, r in runs))
        shared = {k: runs[0][1][k] for k in sorted(keys)
                  if all(r[k] == runs[0][1][k] for _, r in runs)}
        shared_rows.append([esc(source), esc(campaign), str(len(runs)), "<code>" + esc(
            ", ".join(f"{k} = {v}" for k, v in shared.items())) + "</code>"])
        for name, run in runs:
            own = {k: v for k, v in run.items() if k not in shared}
            own_rows.append([esc(source), esc(name), "<code>" + esc(
                ", ".join(f"{k} = {v}" for k, v in sorted(own.items()))) + "</code>"])
    return ("<h3>How the simulated runs were made</h3>"
            + table(["source", "campaign", "runs", "settings shared by all its runs"],
                     shared_rows, cls="small")
            + f"<details><summary>per-run settings ({len(own_rows)} runs)</summary>"
            + table(["source", "run", "settings of this run"], own_rows, cls="small")
            + "</details>")


def _parameters(content: PageContent) -> str:
    groups: dict[str, dict[str, set[str]]] = {}
    for d in content.datasets:
        for log in d.logs:
            # a log's params are the values it ran with: for hardware, the manifest's nominal
            # values (the identified ones are in the summary above)
            kind = "nominal (manifest)" if log["source"] == "hardware" else "run with"
            name = f"{log['source']} / {log['campaign']}: {kind}"
            for key, value in log["params"].items():
                groups.setdefault(name, {}).setdefault(key, set()).add(
                    json.dumps(value, default=str))
    if not groups:
        return ""
    names = sorted(groups)
    keys = sorted({k for g in groups.values() for k in g})
    rows = []
    for key in keys:
        cells = []
        for name in names:
            values = groups[name].get(key, set())
            shown = ("varies: " + ", ".join(sorted(values))) if len(values) > 1 else (
                next(iter(values)) if values else "—")
            cells.append(esc(shown))
        differs = len(set(cells)) > 1
        rows.append([f"<code>{esc(key)}</code>" + (" <span class='diff'>≠</span>" if differs
                                                    else ""), *cells])
    return ("<h3>Rig parameters (≠: differs between sources)</h3>"
            "<details><summary>show all parameters</summary>"
            + table(["parameter", *(esc(n) for n in names)], rows, cls="small") + "</details>")


def _ci_text(ci: Any) -> str:
    if not ci:
        return "not identifiable"
    return f"[{_num(ci[0])}, {_num(ci[1])}]"


def _identified(content: PageContent) -> str:
    """The identified parameters (value, 95 % interval, nominal) and the fit page's link."""
    doc = content.identification
    if doc is None:
        return ("<p>No identification given: run <code>rigtwin identify</code> and pass its "
                "<code>identification.json</code> with <code>--identified</code> to show the "
                "identified parameters here.</p>")
    rows = []
    entries = [(key, role, entry) for group, role in (("parameters", ""),
                                                      ("nuisance", " (nuisance)"))
               for key, entry in dict(doc.get(group, {})).items()]
    # an identification that compared structures widens each interval over the structures the
    # held-out collisions cannot tell apart; the selected structure's own is shown beside it
    across = any("ci95_within_structure" in entry for _k, _r, entry in entries)
    for key, role, entry in entries:
        row = [f"<code>{esc(key)}</code>{esc(role)}", f"<b>{_num(entry.get('value'))}</b>",
               _ci_text(entry.get("ci95"))]
        if across:
            structures = entry.get("ci95_structures") or []
            row += [_ci_text(entry.get("ci95_within_structure")), esc(", ".join(structures))]
        rows.append([*row, _num(entry.get("initial")), esc(str(entry.get("unit", "")))])
    structure = doc.get("selected", doc.get("model_structure"))
    parts = ["<h3>Identified parameters</h3>"]
    adequacy = dict(doc.get("adequacy") or {})
    if adequacy and not adequacy.get("adequate", True):
        affected = ", ".join(adequacy.get("affected") or []) or "every parameter"
        reasons = "".join(f"<li>{esc(r)}</li>" for r in adequacy.get("reasons") or [])
        parts.append("<div class='bad'><p><b>The twin does not explain these logs.</b> No "
                     "fitted structure reproduces what the rig did, so " + esc(affected)
                     + " may be biased; the intervals below are widened by the spread the "
                     "evidence shows. The evidence:</p><ul>" + reasons + "</ul></div>")
    undecided = dict(doc.get("selection") or {}).get("undecided_note")
    if undecided:
        parts.append(f"<p class='note'><b>The data cannot choose between structures:</b> "
                     f"{esc(undecided)}.</p>")
    if structure is not None:
        name = structure.get("selected", structure) if isinstance(structure, Mapping) \
            else structure
        parts.append(f"<p>Selected model structure: <b>{esc(name)}</b></p>")
    header = ["parameter", "identified",
              "95 % interval (across structures)" if across else "95 % interval"]
    if across:
        header += ["within the selected structure", "structures the interval spans"]
    parts.append(table([*header, "nominal (manifest)", "unit"], rows))
    rule = dict(doc.get("selection") or {}).get("interval_rule")
    if across and rule:
        parts.append(f"<p class='note'>Intervals across structures: {esc(rule)}.</p>")
    status = "converged" if doc.get("converged") else "NOT converged"
    link = (f" · <a href='{esc(content.fit_page)}'>the fit page</a>" if content.fit_page
            else "")
    parts.append(f"<p>Fit {esc(status)} over {esc(doc.get('n_collisions', '?'))} collisions of "
                 f"{esc(doc.get('n_logs', '?'))} logs (dataset {esc(doc.get('dataset', '?'))})"
                 f"{link}</p>")
    parts.extend(f"<p class='note'>{esc(w)}</p>" for w in doc.get("warnings", []))
    return "<div id='identified'>" + "".join(parts) + "</div>"


def _headline(content: PageContent) -> str:
    """The α/β of Tables III/IV that answer the paper's question, with their intervals."""
    columns = [("peak_force", "mean", "Magnitude of peak force"),
               ("peak_force", "std", "Variability of peak force"),
               ("cvr", "value", "Cvr")]
    parts = ["<h3>Hyperbolic against constant damping (α: against cm, β: against cp)</h3>",
             "<p>α/β in % with bootstrap 95 % intervals; <span class='sig down'>▼</span> a "
             "significant reduction, <span class='sig up'>▲</span> a significant increase. "
             "All quantities: <a href='#table23'>Tables II/III</a>, "
             "<a href='#table4'>Table IV</a>.</p>"]
    for source in _sources(content.comparison):
        paper, name = ((PAPER_TABLE_II, "Table II") if source in SIMULATED_SOURCES
                       else ({**PAPER_TABLE_III, **PAPER_TABLE_IV}, "Tables III/IV"))
        parts.append(f"<h4>{esc(source)}</h4>")
        parts.append(_ratio_table(content, source, columns, paper, name))
    return "\n".join(parts)


def _verdict(content: PageContent) -> str:
    """The answer to the paper's question in a few sentences (:mod:`.verdict`), its caveat,
    and per η which of the three numbers the hyperbolic profile lowered."""
    sources = _sources(content.comparison)
    found = verdicts.verdict(content.comparison, sources)
    parts = ["<div id='verdict'>", f"<p class='verdict'><b>{esc(found.lead)}</b></p>"]
    if found.sentences:
        parts.append("<ul class='verdict'>" + "".join(f"<li>{esc(s)}</li>"
                                                    for s in found.sentences) + "</ul>")
    if found.caveat:
        parts.append(f"<p class='note'>{esc(found.caveat)}</p>")
    parts.append("</div>")
    return "".join(parts)


def _verdict_cell(found: Sequence[verdicts.Finding]) -> str:
    """What the hyperbolic profile did to one number at one η, against cm and against cp."""
    known = [f for f in found if f.direction != "unknown"]
    if not known:
        return "—"
    words = []
    for f in known:
        if f.direction == "lowered":
            words.append(f"<span class='sig down'>▼ lower</span> than {f.against} "
                         f"({_pct(f.value_pct)} %)")
        elif f.direction == "raised":
            words.append(f"<span class='sig up'>▲ higher</span> than {f.against} "
                         f"({_pct(f.value_pct)} %)")
    same = [f.against for f in known if f.direction == "unchanged"]
    if same and not words:
        return "no significant change"
    if same:
        words.append(f"no significant change against {' or '.join(same)}")
    return "<br>".join(words)


def _verdict_by_eta(content: PageContent) -> str:
    """Per η and source: did the hyperbolic profile lower the peak force, its variability and
    Cvr against each constant (the page's significance rule), beside the paper's numbers."""
    sources = _sources(content.comparison)
    found = verdicts.verdict(content.comparison, sources)
    if not found.by_source:
        return ""
    etas = sorted({f.eta for fs in found.by_source.values() for f in fs})
    header = ["η"]
    for source in found.by_source:
        header += [f"{esc(source)}: {esc(words)}" for _, _, words in verdicts.METRICS]
    header += [f"paper (Tables III/IV): {esc(words)}" for _, _, words in verdicts.METRICS]
    rows = []
    for eta in etas:
        row = [f"{eta:g}"]
        for fs in found.by_source.values():
            for quantity, statistic, _ in verdicts.METRICS:
                row.append(_verdict_cell([f for f in fs if math.isclose(f.eta, eta)
                                          and f.quantity == quantity
                                          and f.statistic == statistic]))
        for quantity, statistic, _ in verdicts.METRICS:
            ref = _paper_lookup({**PAPER_TABLE_III, **PAPER_TABLE_IV}, eta, quantity, statistic)
            row.append("—" if ref is None else
                       f"α {_pct(ref[0])} %, β {_pct(ref[1])} %")
        rows.append(row)
    return ("<h3>The verdict per η</h3><p>What the hyperbolic profile did to each number "
            "against the medium constant cm (α) and the peak constant cp (β): lower or higher "
            "where the bootstrap 95 % interval excludes 0, no significant change where it spans "
            "0.</p><div class='scroll'>" + table(header, rows, cls="small verdict") + "</div>")


def _first_screen(content: PageContent) -> str:
    """What a lab asks first: the verdict on the damping, the identified values, the answer of
    Tables III/IV per η, the notes."""
    notes = "".join(f"<p class='note'>{esc(n)}</p>" for n in content.notes)
    return ("<h2 id='summary'>At a glance</h2>" + _verdict(content) + notes
            + _identified(content) + _verdict_by_eta(content) + _headline(content))


def _table_i(content: PageContent) -> str:
    parts = ["<h2 id='table1'>Table I — constant damping parameters</h2>",
             "<p>cp(η): mean damping at the peak angle of the complete hyperbolic collisions; "
             "cm(η) = (cp + c0)/2. Units N·m·s/rad (the paper writes Ns/rad).</p>"]
    constants = content.constants
    if constants.empty:
        return "\n".join([*parts, "<p>No hyperbolic collisions: nothing to derive.</p>"])
    sources = _sources(constants)
    etas = sorted({float(e) for e in constants["eta"]} | set(PAPER_TABLE_I))
    header = ["η"]
    for s in sources:
        header += [f"cp {esc(s)}", f"cm {esc(s)}", f"n {esc(s)}"]
    header += ["cp paper", "cm paper"]
    rows = []
    for eta in etas:
        row = [f"{eta:g}"]
        for s in sources:
            at = _eta_match(constants[constants["source"] == s], eta)
            if at.empty:
                row += ["—", "—", "—"]
            else:
                r = at.iloc[0]
                row += [_num(r["cp_nms_per_rad"], 3), _num(r["cm_nms_per_rad"], 3),
                        str(int(r["n"]))]
        paper = PAPER_TABLE_I.get(eta)
        row += [_num(paper[0], 3), _num(paper[1], 3)] if paper else ["—", "—"]
        rows.append(row)
    parts.append(table(header, rows, cls="num"))
    parts.append(_constants_used(constants, sources))
    return "\n".join(parts)


def _constants_used(constants: pd.DataFrame, sources: Sequence[str]) -> str:
    """Per source, which constants its constant-damping runs used (constants.csv's
    ``constants_used``): Table I's published ones, as the paper's simulation did, or derived."""
    lines = [text for s in sources if (text := used.describe(constants, s))]
    return "".join(f"<p class='constants-used'>{esc(text)}</p>" for text in lines)


_QUANTITY_TITLES = {
    "peak_force": "peak collision force",
    "peak_displacement": "peak displacement",
    "peak_velocity": "peak velocity",
    "rms_power": "RMS of power",
    "cvr": "Cvr",
}


def _ab_cell(row: pd.Series | None, ratio: str) -> str:
    if row is None:
        return "—"
    value = float(row[f"{ratio}_pct"])
    low, high = float(row.get(f"{ratio}_ci95_low", np.nan)), float(
        row.get(f"{ratio}_ci95_high", np.nan))
    significant = bool(row.get(f"{ratio}_significant", False))
    text = _pct(value)
    ci = f"<span class='ci'>[{_pct(low)}, {_pct(high)}]</span>" if math.isfinite(
        low) else ""
    found = verdicts.direction(value, low, high, significant)
    if found == "lowered":
        return f"<span class='sig down' title='95 % CI excludes 0: a reduction'>▼ {text}</span>{ci}"
    if found == "raised":
        return f"<span class='sig up' title='95 % CI excludes 0: an increase'>▲ {text}</span>{ci}"
    return f"<span>{text}</span>{ci}"


def _paper_cell(value: float | None) -> str:
    return "—" if value is None else f"<span class='paper'>{_pct(value)}</span>"


def _ratio_table(content: PageContent, source: str, columns: Sequence[tuple[str, str, str]],
                 paper: PaperAB, paper_name: str) -> str:
    """One source's α/β table: ``columns`` = (quantity, statistic, group title)."""
    comparison = content.comparison[content.comparison["source"] == source]
    etas = sorted({float(e) for e in comparison["eta"]})
    head_groups = "".join(f"<th colspan='2'>{esc(title)}</th>" for _, _, title in columns)
    head_ab = "".join("<th>α %</th><th>β %</th>" for _ in columns)
    body = []
    for eta in etas:
        at = _eta_match(comparison, eta)
        cells = []
        paper_cells = []
        for quantity, statistic, _ in columns:
            sel = at[(at["quantity"] == quantity) & (at["statistic"] == statistic)]
            row = sel.iloc[0] if len(sel) else None
            cells += [_ab_cell(row, "alpha"), _ab_cell(row, "beta")]
            ref = _paper_lookup(paper, eta, quantity, statistic)
            paper_cells += [_paper_cell(ref[0] if ref else None),
                            _paper_cell(ref[1] if ref else None)]
        body.append(f"<tr><th>{eta:g}</th>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
        if any(c != "—" for c in paper_cells):
            body.append(f"<tr class='paperrow'><th title='{esc(paper_name)} of the paper'>"
                        f"paper</th>"
                        + "".join(f"<td>{c}</td>" for c in paper_cells) + "</tr>")
    return ("<div class='scroll'><table class='ab'><thead><tr><th rowspan='2'>η</th>"
            f"{head_groups}</tr>"
            f"<tr>{head_ab}</tr></thead><tbody>{''.join(body)}</tbody></table></div>")


def _chance_note(comparison: pd.DataFrame) -> str:
    """How many 'significant' marks chance alone would give, and the η = 0 check."""
    finite = int(np.isfinite(comparison.get("alpha_ci95_low", pd.Series(dtype=float))).sum()
                 + np.isfinite(comparison.get("beta_ci95_low", pd.Series(dtype=float))).sum())
    text = (f"Read the marks with care: of the {finite} α/β intervals in comparison.csv, about "
            f"{0.05 * finite:.0f} would exclude 0 by chance alone at 95 % even if no profile "
            "made any difference.")
    if len(comparison) and np.isclose(comparison["eta"].astype(float), 0.0).any():
        text += (" At η = 0 the three profiles are the same damping (cp = cm = c0), so marks "
                 "there are such chance findings: they show the noise level.")
    return esc(text)


def _tables_ii_iii(content: PageContent) -> str:
    columns: list[tuple[str, str, str]] = []
    for q in ("peak_force", "peak_displacement", "peak_velocity"):
        columns.append((q, "mean", f"Magnitude of {_QUANTITY_TITLES[q]}"))
        columns.append((q, "std", f"Variability of {_QUANTITY_TITLES[q]}"))
    columns.append(("rms_power", "mean", "RMS of power"))
    parts = [
        "<h2 id='table23'>Tables II / III — hyperbolic against constant damping</h2>",
        "<p>α = 100·(h − cm)/cm, β = 100·(h − cp)/cp of the mean (magnitude) and the sample "
        "standard deviation (variability) over complete collisions; negative: the hyperbolic "
        "profile reduced it. Below each value its bootstrap 95 % interval; "
        "<span class='sig down'>▼</span> a significant reduction, "
        "<span class='sig up'>▲</span> a significant increase (interval excludes 0). "
        "Grey rows: the paper's numbers (Table II, simulation, for simulated sources; Table III, "
        "experiment, for hardware).</p>",
        f"<p class='note'>{_chance_note(content.comparison)}</p>",
        "<p>Which constants each source's constant-damping runs used: under "
        "<a href='#table1'>Table I</a>.</p>",
    ]
    for source in _sources(content.comparison):
        paper, name = ((PAPER_TABLE_II, "Table II") if source in SIMULATED_SOURCES
                       else (PAPER_TABLE_III, "Table III"))
        parts.append(f"<h3>{esc(source)}</h3>")
        parts.append(_ratio_table(content, source, columns, paper, name))
    return "\n".join(parts)


def _table_iv(content: PageContent) -> str:
    parts = ["<h2 id='table4'>Table IV — coefficient of variation of the joint, Cvr</h2>",
             "<p>Cvr = CvF + Cvv + Cvd (paper eqs. 7–8); grey rows: the paper's Table IV "
             "(experiment).</p>"]
    for source in _sources(content.comparison):
        parts.append(f"<h3>{esc(source)}</h3>")
        parts.append(_ratio_table(content, source, [("cvr", "value", "Cvr")], PAPER_TABLE_IV,
                                  "Table IV"))
    return "\n".join(parts)


_FIGURE_CAPTIONS: tuple[tuple[str, str], ...] = (
    ("damping_profiles", "Fig. 3 — hyperbolic damping profiles ch(θ) per η (eq. 1, lines) "
                         "with the derived cp (×) and cm (+); open dots: the damping the "
                         "controller logged in one collision per η, from onset to the peak "
                         "angle (on the line where the controller applied eq. 1)."),
    ("means", "Figs. 4 and 6 — means against η, error bars ±1 standard deviation; colour = "
              "profile, line style = source."),
    ("force_trace", "Fig. 5 — a raw force reading and the relative angular velocity θ̇r − θ̇e."),
    ("std", "Fig. 7 — standard deviations (variability) against η; colour = profile, line "
            "style = source."),
    ("cvr", "Fig. 8 — coefficient of variation of the joint Cvr against η; colour = profile, "
            "line style = source."),
    ("distributions", "Per-collision values of every metric per condition (box: quartiles; "
                      "points: collisions)."),
)


def _figures(content: PageContent, out: Path) -> str:
    parts = ["<h2 id='figures'>Figures</h2>"]
    for name, caption in _FIGURE_CAPTIONS:
        if name in content.figures:
            parts.append(embedded_figure(content.figures[name], out, alt=caption,
                                         caption_html=esc(caption)))
    if len(parts) == 1:
        parts.append("<p>No figures were drawn (<code>--no-figures</code>).</p>")
    return "\n".join(parts)


def _conditions(content: PageContent, out: Path) -> str:
    summary = content.summary
    sources = _sources(summary)
    reference = "hardware" if "hardware" in sources else (sources[0] if sources else "")
    others = [s for s in sources if s != reference]
    if reference == "hardware" and "twin" in others:
        heading = "Per condition: the twin beside the hardware"
    elif others:
        heading = f"Per condition: {', '.join(others)} beside {reference}"
    else:
        heading = f"Per condition: {reference}"
    parts = [f"<h2 id='conditions'>{esc(heading)}</h2>",
             "<p>Means and standard deviations over complete collisions"
             + (f"; Δ = source − {esc(reference)}, Δ % relative to {esc(reference)}" if others
                else "") + ".</p>"]
    conditions = sorted({(str(p), float(e)) for p, e in zip(summary["profile"], summary["eta"],
                                                           strict=True)},
                        key=lambda c: (c[1], PROFILE_KINDS.index(ProfileKind(c[0]))
                                       if c[0] in PROFILE_KINDS else 9, c[0]))
    for profile, eta in conditions:
        at = _eta_match(summary[summary["profile"] == profile], eta)
        by_source = {str(r["source"]): r for _, r in at.iterrows()}
        header = ["quantity", *(esc(s) for s in sources)]
        for s in others:
            header += [f"Δ {esc(s)}", f"Δ % {esc(s)}"]
        rows = []
        stats = [(q, s) for q in fig.QUANTITIES for s in ("mean", "std")]
        for quantity, statistic in [*stats, (None, "cvr"), (None, "n")]:
            if quantity is None:
                column, label = statistic, ("Cvr [–]" if statistic == "cvr"
                                            else "complete collisions n")
            else:
                column = f"{quantity.name}_{statistic}"
                label = f"{statistic} {quantity.label} [{quantity.unit}]"
            values = {s: float(by_source[s][column]) if s in by_source else math.nan
                      for s in sources}
            show = _count if column == "n" else _num
            row = [esc(label), *(show(values[s]) for s in sources)]
            for s in others:
                ref, value = values.get(reference, math.nan), values[s]
                row.append(show(value - ref))
                row.append(_pct(100 * (value - ref) / ref) if ref else "—")
            rows.append(row)
        title = f"{fig.PROFILE_LABELS.get(profile, profile)}, η = {eta:g}"
        parts.append(f"<section class='condition'><h3>{esc(title)}</h3><div class='pair'>"
                     + table(header, rows, cls="num small cond"))
        if (profile, eta) in content.overlays:
            parts.append(embedded_figure(
                content.overlays[(profile, eta)], out, alt=f"overlay {title}",
                caption_html=esc(f"{title}: force, θr − θr(t_on) and θ̇r of a representative "
                                 "collision (median peak force) of each source, aligned at "
                                 "onset.")))
        parts.append("</div></section>")
    return "\n".join(parts)


def _downloads(out: Path) -> str:
    links = []
    for name in ("trials", "summary", "comparison", "constants"):
        for ext in ("csv", "parquet"):
            if (out / f"{name}.{ext}").exists():
                links.append(f"<a href='{name}.{ext}'>{name}.{ext}</a>")
    return "<h2 id='data'>Data</h2><p>" + " · ".join(links) + "</p>"


def render_index(content: PageContent, out: Path) -> str:
    """The page as one HTML string (figures read from disk and embedded)."""
    campaigns = sorted({str(log["campaign"]) for d in content.datasets for log in d.logs})
    sources = sorted({str(log["source"]) for d in content.datasets for log in d.logs})
    n_done = int(content.trials["complete"].sum()) if len(content.trials) else 0
    body = [
        _first_screen(content),
        _provenance(content),
        _table_i(content),
        _tables_ii_iii(content),
        _table_iv(content),
        _figures(content, out),
        _conditions(content, out),
        _downloads(out),
    ]
    return render_page(
        title=f"rigtwin report — {', '.join(campaigns)}",
        subtitle=f"sources: {', '.join(sources)} · {n_done} complete collisions · created "
                 f"{content.created_utc} · rigtwin {content.software_version}",
        nav=_NAV, body="\n".join(body))


_NAV = (("summary", "At a glance"), ("provenance", "Provenance"), ("table1", "Table I"),
        ("table23", "Tables II/III"),
        ("table4", "Table IV"), ("figures", "Figures"), ("conditions", "Per condition"),
        ("data", "Data"))


def write_index(content: PageContent, out: Path) -> Path:
    """Write ``out/index.html`` atomically and return its path."""
    out = Path(out)
    path = out / "index.html"
    text = render_index(content, out)
    with atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path
