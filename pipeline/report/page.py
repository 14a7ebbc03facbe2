"""The one HTML base of rigtwin's pages: the report's, the fit's and the sweep's.

Every page is one offline file: inline CSS (:data:`CSS`, shared by all three), no script, no
external resource. :func:`render_page` is the skeleton (a header with the page's title, an
optional navigation bar, the content in ``<main>``); :func:`esc` is the one escaping function,
through which every piece of text that comes from data (names, paths, parameters, messages)
goes; :func:`table` and :func:`embedded_figure` are the two building blocks the pages share.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

__all__ = ["CSS", "embedded_figure", "esc", "render_page", "table"]


def esc(value: Any) -> str:
    """``value`` as HTML text: ``&``, ``<``, ``>`` and both quotes escaped."""
    return html.escape(str(value), quote=True)


def table(header: Sequence[str], rows: Iterable[Sequence[str]], *, cls: str = "") -> str:
    """A table from pre-escaped cell HTML (``cls``: its CSS classes, e.g. ``num`` to right-align
    numbers)."""
    head = "".join(f"<th>{h}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    attribute = f' class="{esc(cls)}"' if cls else ""
    return f"<table{attribute}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def embedded_figure(path: Path, out: Path, *, alt: str, caption_html: str) -> str:
    """The PNG at ``path`` embedded as a ``data:`` URI (the page needs no other file), linked to
    the file itself (relative to the page's folder ``out``), with a caption (pre-escaped)."""
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    try:
        rel = Path(path).resolve().relative_to(Path(out).resolve()).as_posix()
    except ValueError:
        rel = Path(path).name
    return (f'<figure><a href="{esc(rel)}"><img src="data:image/png;base64,{data}" '
            f'alt="{esc(alt)}"></a><figcaption>{caption_html}</figcaption></figure>')


def render_page(*, title: str, body: str, subtitle: str = "",
                nav: Sequence[tuple[str, str]] = ()) -> str:
    """A whole page: ``title`` (the document's and the header's), ``subtitle`` under it (plain
    text), ``nav`` links ``(anchor, label)``, then ``body`` (HTML) as the page's content."""
    header = f"<header><h1>{esc(title)}</h1>"
    if subtitle:
        header += f"<p>{esc(subtitle)}</p>"
    header += "</header>"
    links = ("<nav>" + "".join(f"<a href='#{esc(anchor)}'>{esc(label)}</a>"
                               for anchor, label in nav) + "</nav>") if nav else ""
    return ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{esc(title)}</title><style>{CSS}</style></head><body>\n"
            f"{header}{links}<main>\n{body}\n</main>\n</body></html>\n")


CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,"DejaVu Sans",sans-serif;margin:0;
color:#1d1d1f;background:#fafafa;line-height:1.45}
header{background:#1f3a5f;color:#fff;padding:18px 28px}
header h1{margin:0 0 4px;font-size:1.5em}header p{margin:0;opacity:.85}
nav{background:#e8eef5;padding:8px 28px;position:sticky;top:0;border-bottom:1px solid #cdd8e4}
nav a{margin-right:18px;color:#1f3a5f;text-decoration:none;font-weight:600}
main{max-width:1400px;margin:0 auto;padding:8px 28px 48px}
h2{border-bottom:2px solid #1f3a5f;padding-bottom:4px;margin-top:36px}
h3{margin:22px 0 8px;color:#1f3a5f}
table{border-collapse:collapse;margin:8px 0 16px;background:#fff;font-size:.9em}
th,td{border:1px solid #d5dbe3;padding:4px 8px;text-align:left;vertical-align:top}
thead th{background:#eef2f7}
table.num td,table.ab td{text-align:right;font-variant-numeric:tabular-nums}
table.num td:first-child{text-align:left}
table.small{font-size:.8em}table.kv td:first-child{font-weight:600}
table.ab td span{display:block}
.ci{color:#666;font-size:.85em;white-space:nowrap}.scroll{overflow-x:auto}
table.ab td{white-space:nowrap}table.kv th{background:#eef2f7;text-align:left}
.sig{font-weight:700}.sig.down{color:#1a7f37}.sig.up{color:#b42318}
.bad{color:#b42318}.ok{color:#1a7f37}
tr.paperrow td,tr.paperrow th{background:#f4f4f4;color:#777;font-style:italic;font-size:.9em}
code{font-family:ui-monospace,"DejaVu Sans Mono",monospace;font-size:.92em}
code.hash{font-size:.8em;word-break:break-all}
.diff{color:#b42318;font-weight:700}
figure{margin:12px 0 24px;background:#fff;border:1px solid #d5dbe3;padding:8px;
display:inline-block;max-width:100%}
figure img{max-width:100%;height:auto;display:block}
figcaption{font-size:.85em;color:#444;margin-top:4px;max-width:900px}
.pair{display:flex;flex-wrap:wrap;gap:16px;align-items:flex-start}
.pair>table{flex:0 0 auto}.pair>figure{flex:1 1 420px;max-width:640px}
.note{background:#fff8e1;border-left:4px solid #f0b400;padding:6px 10px}
.optimum{font-size:1.2em;background:#eef6ee;padding:.6em}
table.cond td:first-child{text-align:left}
table.ab{font-size:.8em}table.ab th,table.ab td{padding:3px 5px}
details summary{cursor:pointer;color:#1f3a5f;margin:6px 0}
p.verdict{font-size:1.08em;background:#eef2f7;border-left:4px solid #1f3a5f;padding:8px 12px;
margin:10px 0 6px;max-width:1100px}
table.verdict td{min-width:9em}ul.verdict{margin:4px 0 8px;max-width:1100px}
ul.verdict li{margin:2px 0}.band{color:#555;font-size:.9em}
#caveats ul{margin:4px 0 2px}
"""
"""The one stylesheet of every page."""
