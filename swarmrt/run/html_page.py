"""The building blocks of swarmrt's self-contained HTML pages (no script, no network): the style sheet,
number formatting, tables, badges, embedded PNG figures and the page itself. Used by the run report
(:mod:`swarmrt.run.html_report`) and the evaluations' table reports (:mod:`swarmrt.run.html_eval`).
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

CSS = """body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1100px;color:#111}
h1{font-size:1.5em}h2{border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;font-size:.9em}td,th{border:1px solid #ccc;padding:.25em .6em;text-align:right}
th{background:#f3f4f6}td.l,th.l{text-align:left}.verdict{color:#fff;padding:.3em .8em;border-radius:.3em}
#plots{display:grid;grid-template-columns:1fr 1fr;gap:1em}figure{margin:0}figure img{max-width:100%;border:1px solid #eee}pre{background:#f8f8f8;padding:1em;
overflow:auto;font-size:.85em}.warning{color:#b7791f}.error,.fatal{color:#b91c1c}
.nw{white-space:nowrap}tr.pass{background:#dcfce7}tr.fail{background:#fee2e2}tr.skip{background:#f3f4f6;color:#6b7280}"""
"""The pages' style sheet; table rows of class ``pass``/``fail``/``skip`` are green/red/grey."""


def fmt(v, spec: str = ".3f") -> str:
    """A number formatted with ``spec`` ("–" for None or a non-finite float), anything else escaped."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return format(v, spec) if isinstance(v, int | float) and not isinstance(v, bool) else html.escape(str(v))


def table(head: list[str], rows: list[list[str]], left: int = 1, classes: list[str] | None = None) -> str:
    """A table with header ``head`` and ``rows`` of HTML cells; the first ``left`` columns left-aligned;
    ``classes``: one CSS class per row (e.g. ``pass``/``fail``/``skip``)."""
    th = "".join(f'<th class="{"l" if i < left else ""}">{html.escape(h)}</th>' for i, h in enumerate(head))
    body = "".join(
        (f'<tr class="{classes[j]}">' if classes else "<tr>")
        + "".join(f'<td class="{"l" if i < left else ""}">{c}</td>' for i, c in enumerate(r))
        + "</tr>"
        for j, r in enumerate(rows)
    )
    return f"<table><tr>{th}</tr>{body}</table>"


def badge(text: str, colour: str) -> str:
    """``text`` as a coloured label (the run's verdict, an evaluation's all-pass)."""
    return f'<span class="verdict" style="background:{colour}">{html.escape(text)}</span>'


def img(path: Path, caption: str) -> str:
    """The PNG ``path`` embedded (base64) as a figure with ``caption``."""
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    cap = html.escape(caption)
    return (
        f'<figure><img alt="{cap}" src="data:image/png;base64,{data}"><figcaption>{cap}</figcaption></figure>'
    )


def page(title: str, heading: str, body: str) -> str:
    """The whole document: ``title`` (text), ``heading`` and ``body`` (HTML)."""
    return (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{CSS}</style></head><body><h1>{heading}</h1>{body}</body></html>\n"
    )
