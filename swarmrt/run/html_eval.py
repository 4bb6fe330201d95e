"""Self-contained HTML reports of the evaluations' tables (``swarmrt eval faults --html F``), built from
the same blocks as the run report (:mod:`swarmrt.run.html_page`); written atomically.

The fault table (:func:`write_faults_html`, from the JSON document of
:func:`swarmrt.evaluation.faults.evaluate`): the all-pass verdict and the counts; one row per fault
(result, fault, criterion, measured numbers, the command that redoes it, note), green when it passed, red
when it failed, grey when it was skipped; the wall time of each group [s]; the protocol of the groups.
"""

from __future__ import annotations

import html
from pathlib import Path

from swarmrt.fileio import atomic_write_text
from swarmrt.run.html_page import badge, fmt, page, table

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
