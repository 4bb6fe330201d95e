"""``swarmrt eval faults --html F`` of a real (quick, swap-only) fault table, loaded in headless Chromium:
no console line, one row per fault of the JSON, coloured by its result as the browser computes it (green
pass, red fail, grey skip), a screenshot kept in the test's tmp dir; and the same page of that table with
one row turned into a failure and a skipped row added shows them red and grey under "not all pass".

The paper evaluations' page (``swarmrt eval control|formation|horizon|noise|tsne|prediction --html F``):
synthetic rows and a PNG, and a real ``swarmrt eval control`` (one scenario, 1 seed, 3 s: about 10 s on 2
cores, no torch), each loaded in Chromium: no console line, no failed load, one ``<tr>`` per row, the
embedded figure decoded (naturalWidth > 0 as the browser computes it).
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
import sys

import pytest

from swarmrt.evaluation.faults.rows import skipped_row
from swarmrt.run.html_eval import write_faults_html, write_table_html

from .test_report_html import _chromium, _console, _probe

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(shutil.which("chromium") is None, reason="no chromium on PATH (scripts/setup.sh)"),
]
GREEN, RED, GREY = "rgb(220, 252, 231)", "rgb(254, 226, 226)", "rgb(243, 244, 246)"
ROWS = """<script>
window.addEventListener("load", () => { const p = document.createElement("pre"); p.id = "rows";
  p.textContent = JSON.stringify([...document.querySelectorAll("tr[class]")].map(r =>
    [r.className, getComputedStyle(r).backgroundColor, r.cells[0].textContent, r.cells[1].textContent]));
  document.body.appendChild(p); });
</script>"""


def _rows(tmp, page) -> list[list[str]]:
    """``[class, computed background, result cell, fault cell]`` of every classed row, as Chromium shows it."""
    copy = tmp / f"rows-{page.name}"
    copy.write_text(page.read_text().replace("<head>", "<head>" + ROWS, 1))
    r = _chromium(tmp, copy, "--dump-dom")
    assert r.returncode == 0, r.stderr[-2000:]
    m = re.search(r'<pre id="rows">(.*?)</pre>', r.stdout, re.S)
    assert m, r.stdout[-500:]
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


def test_fault_table_html_renders_coloured_rows_in_chromium(tmp_path):
    js, page = tmp_path / "faults.json", tmp_path / "faults.html"
    r = subprocess.run([sys.executable, "-m", "swarmrt.cli", "eval", "faults", "--only", "swap", "--quick",
                        "--json", str(js), "--html", str(page)], capture_output=True, text=True, timeout=300)  # fmt: skip
    doc = json.loads(js.read_text())
    assert r.returncode == (0 if doc["all_pass"] else 1), r.stderr[-2000:]
    assert f"wrote {page}" in r.stdout
    text = page.read_text()
    assert not re.search(r'(src|href)="(https?:)?//', text) and "<script" not in text
    for row in doc["rows"]:  # the criterion, the measured numbers and the command of every row
        assert html.escape(row["criterion"]) in text and html.escape(row["command"]) in text
        assert all(f"{k} = " in text for k in row["measured"])

    shown = _chromium(tmp_path, page, "--dump-dom")
    assert shown.returncode == 0 and "<h2>Faults</h2>" in shown.stdout
    assert _console(shown.stderr) == []
    seen = _rows(tmp_path, page)
    assert [f for *_, f in seen] == [row["fault"] for row in doc["rows"]]
    for (cls, bg, res, _), row in zip(seen, doc["rows"], strict=True):
        assert (cls, bg, res) == (("pass", GREEN, "pass") if row["pass"] else ("fail", RED, "FAIL"))
    shot = tmp_path / "faults.png"
    r = _chromium(tmp_path, page, f"--screenshot={shot}", "--window-size=1280,1200", "--hide-scrollbars")
    assert r.returncode == 0 and shot.stat().st_size > 10_000
    print(f"\nscreenshot: {shot}")

    bad = dict(doc, all_pass=False)  # the same table with its first row failed and a skipped row added
    bad["rows"] = [dict(doc["rows"][0], **{"pass": False, "note": "harness: forced failure"}), *doc["rows"][1:],
                   skipped_row("netdrop-40", "swarmrt eval faults --only netdrop-40", "k", "needs root").to_json()]  # fmt: skip
    worse = write_faults_html(tmp_path / "bad.html", bad)
    assert "not all pass" in worse.read_text() and "1 skipped" in worse.read_text()
    seen = _rows(tmp_path, worse)
    assert seen[0][:3] == ["fail", RED, "FAIL"] and seen[-1][:3] == ["skip", GREY, "skip"]
    assert all(
        s[:2] == ["pass", GREEN] for s, row in zip(seen[1:-1], doc["rows"][1:], strict=True) if row["pass"]
    )


def _shown_rows(tmp, page) -> list[int]:
    """The number of ``<tr>`` of each table of ``page`` as Chromium parsed it (header row included)."""
    shown = _chromium(tmp, page, "--dump-dom")
    assert shown.returncode == 0, shown.stderr[-2000:]
    assert _console(shown.stderr) == []  # the page itself: not one console line
    return [t.count("<tr") for t in re.findall(r"<table>(.*?)</table>", shown.stdout, re.S)]


def test_eval_table_page_of_synthetic_rows_renders_in_chromium(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    png = tmp_path / "fig.png"
    fig = plt.figure(figsize=(3, 2), dpi=100)
    fig.add_subplot().plot([0, 1, 2], [1, 0, 1])
    fig.savefig(png)
    plt.close(fig)
    rows = [{"method": m, "err": {"mean": 0.1 * i, "std": 0.01, "n": 2}, "ticks": i, "note": None}
            for i, m in enumerate(("dnmpc", "hold", "gp", "dm"))] + [{"method": "x", "err": float("nan")}]  # fmt: skip
    page = write_table_html(tmp_path / "t.html", "swarmrt eval demo", "swarmrt eval demo --seeds 2", rows, png,
                            "protocol text", {"git": "abc1234"})  # fmt: skip
    assert _shown_rows(tmp_path, page) == [1 + len(rows), 1 + 1]  # the rows, then the provenance
    seen = _probe(tmp_path, page)
    assert seen["errors"] == [] and seen["imgs"] == [[True, 300, 200]]


def test_eval_control_html_of_a_real_run_renders_in_chromium(tmp_path):
    js, page = tmp_path / "control.json", tmp_path / "control.html"
    argv = ["eval", "control", "--methods", "dnmpc,hold", "--scenarios", "U", "--seeds", "1", "--duration", "3",
            "--jobs", "1", "--json", str(js), "--html", str(page)]  # fmt: skip
    r = subprocess.run(
        [sys.executable, "-m", "swarmrt.cli", *argv], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"wrote {page}" in r.stdout and js.with_suffix(".png").is_file()
    doc, text = json.loads(js.read_text()), page.read_text()
    assert "<title>swarmrt eval control</title>" in text
    assert f"<code>{html.escape(' '.join(['swarmrt', *argv]))}</code>" in text  # the exact command line
    assert html.escape(doc["protocol"]) in text and "<h2>Provenance</h2>" in text
    assert not re.search(r'(src|href)="(https?:)?//', text) and "<script" not in text
    assert _shown_rows(tmp_path, page)[0] == 1 + len(doc["rows"]) == 3
    seen = _probe(tmp_path, page)
    assert seen["errors"] == [] and len(seen["imgs"]) == 1
    assert all(ok and w > 300 and h > 200 for ok, w, h in seen["imgs"]), seen["imgs"]
