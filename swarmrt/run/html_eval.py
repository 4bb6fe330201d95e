"""Self-contained HTML reports of the evaluations' tables (``swarmrt eval ... --html F``), built from
the same blocks as the run report (:mod:`swarmrt.run.html_page`); written atomically.

The paper evaluations' page (:func:`write_table_html`, from ``swarmrt.evaluation.common.save_outputs``): the
command line; one table per list of row dicts (one row per dict, columns = keys in first-seen order, numbers
with 4 significant digits, ``{"mean", "std", "n"}`` cells as ``mean ± std`` with n on hover, None/NaN as
``–``); the evaluation's PNG embedded as a base64 ``data:`` URI; the protocol text; the provenance.

The fault table (:func:`write_faults_html`, from the JSON document of
:func:`swarmrt.evaluation.faults.evaluate`): the all-pass verdict and the counts; one row per fault
(result, fault, criterion, measured numbers, the command that redoes it, note), green when it passed, red
when it failed, grey when it was skipped; the wall time of each group [s]; the protocol of the groups.
"""

from __future__ import annotations

import html
import numbers
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from swarmrt.fileio import atomic_write_text
from swarmrt.run.html_page import badge, fmt, img, page, table

PASS, FAIL = "#1b7f3b", "#b91c1c"


def _result(row: dict) -> str:
    return "skip" if row.get("skipped") else "pass" if row.get("pass") else "fail"


def _measured(m: dict) -> str:
    """The measured numbers, one ``name = value`` a line (``–``: could not be measured)."""
    return (
        "<br>".join(f'<span class="nw">{html.escape(k)} = {fmt(v, ".4g")}</span>' for k, v in m.items())
        or "–"
    )


def faults_page(doc: dict, title: str = "swarmrt eval faults") -> str:
    """The fault table's page (module docstring) of the document ``doc`` (``rows``, ``all_pass``, ...)."""
    rows = doc.get("rows", [])
    results = [_result(r) for r in rows]
    n = {k: results.count(k) for k in ("pass", "fail", "skip")}
    ok = bool(doc.get("all_pass"))
    verdict = badge("all pass" if ok else "not all pass", PASS if ok else FAIL)
    counts = f"{n['pass']} passed, {n['fail']} failed, {n['skip']} skipped of {len(rows)} rows"
    mode = " (--quick: short runs)" if doc.get("quick") else ""
    cells = [[res.upper() if res == "fail" else res, html.escape(r.get("fault", "?")),
              html.escape(r.get("criterion", "")), _measured(r.get("measured", {})),
              f"<code>{html.escape(r.get('command', ''))}</code>", html.escape(r.get("note", ""))]
             for r, res in zip(rows, results, strict=True)]  # fmt: skip
    body = f"<p>{verdict} {html.escape(counts + mode)}</p><h2>Faults</h2>"
    head = ["result", "fault", "criterion", "measured", "command", "note"]
    body += table(head, cells, left=6, classes=results) if cells else "<p>No rows.</p>"
    if walls := doc.get("wall_s"):
        body += "<h2>Wall time per group</h2>" + table(
            ["group", "wall time [s]"], [[html.escape(k), fmt(v, ".1f")] for k, v in walls.items()]
        )
    for name, text in (doc.get("protocol") or {}).items():
        body += f"<h2>Protocol: {html.escape(name)}</h2><pre>{html.escape(text)}</pre>"
    return page(title, html.escape(title), body)


def write_faults_html(path: Path, doc: dict) -> Path:
    """Write the fault table's page of ``doc`` to ``path`` (atomically) and return the path."""
    return atomic_write_text(Path(path), faults_page(doc))


Rows = Sequence[Mapping[str, Any]]


def _scalar(v: Any) -> str:
    """A scalar as cell HTML: integers as they are, reals with 4 significant digits, None/NaN ``–``."""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        return fmt(float(v), ".4g")
    return fmt(v)


def cell(v: Any) -> str:
    """One value of a row as cell HTML: ``mean ± std`` for a mean/std dict (n in the tooltip), ``k = v``
    lines for another dict, a short list joined (a long one as its length), else :func:`_scalar`."""
    if isinstance(v, Mapping):
        if "mean" in v and "std" in v:
            n = f' title="n = {_scalar(v["n"])}"' if "n" in v else ""
            return f'<span class="nw"{n}>{_scalar(v["mean"])} ± {_scalar(v["std"])}</span>'
        lines = (f'<span class="nw">{html.escape(str(k))} = {cell(x)}</span>' for k, x in v.items())
        return "<br>".join(lines) or "–"
    if isinstance(v, list | tuple):
        return ", ".join(map(_scalar, v)) if len(v) <= 8 else f"[{len(v)} values]"
    return _scalar(v)


def rows_table(rows: Rows) -> str:
    """The table of ``rows``: one ``<tr>`` per dict, columns = the keys in first-seen order; the leading
    columns that hold only text (labels such as method, scenario) left-aligned."""
    if not rows:
        return "<p>No rows.</p>"
    cols = list(dict.fromkeys(k for r in rows for k in r))
    text = [all(isinstance(r.get(c), str | None) for r in rows) for c in cols]
    left = text.index(False) if False in text else len(cols)
    return table(cols, [[cell(r.get(c)) for c in cols] for r in rows], left=left)


def table_page(
    title: str,
    command: str,
    tables: Rows | Mapping[str, Rows],
    png: Path | None = None,
    protocol: str | Mapping[str, str] | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> str:
    """The page (module docstring) of one evaluation: ``tables`` is one list of rows or ``{name: rows}``;
    ``png`` (embedded) is left out when None or missing; ``protocol`` one text or ``{name: text}``."""
    named = tables if isinstance(tables, Mapping) else {"Table": tables}
    body = f"<p>Command: <code>{html.escape(command)}</code></p>"
    for name, rows in named.items():
        body += f"<h2>{html.escape(name)}</h2>" + rows_table(rows)
    if png is not None and Path(png).is_file():
        body += "<h2>Figure</h2>" + img(Path(png), Path(png).name)
    texts = {"Protocol": protocol} if isinstance(protocol, str) else dict(protocol or {})
    for name, text in texts.items():
        body += f"<h2>{html.escape(name)}</h2><pre>{html.escape(text)}</pre>"
    if provenance:
        body += "<h2>Provenance</h2>" + table(
            ["what", "value"], [[html.escape(str(k)), cell(v)] for k, v in provenance.items()], left=2
        )
    return page(title, html.escape(title), body)


def write_table_html(
    path: Path,
    title: str,
    command: str,
    tables: Rows | Mapping[str, Rows],
    png: Path | None = None,
    protocol: str | Mapping[str, str] | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> Path:
    """Write :func:`table_page` to ``path`` (atomically) and return the path."""
    return atomic_write_text(Path(path), table_page(title, command, tables, png, protocol, provenance))
