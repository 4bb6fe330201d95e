"""The paper evaluations' ``--html F`` page (:func:`swarmrt.run.html_eval.write_table_html`, written by
:func:`swarmrt.evaluation.common.save_outputs`): cells, one row per dict, the embedded PNG, the protocol, the
command line; no browser here (``tests/integration/test_eval_html.py`` loads it in Chromium).
"""

from __future__ import annotations

import argparse
import base64
import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from swarmrt.evaluation.common import command_line, save_outputs
from swarmrt.run.html_eval import cell, table_page, write_table_html

ROWS = [
    {"method": "dnmpc", "scenario": "U", "err": {"mean": 0.12345, "std": 0.0061, "n": 3}, "ticks": 40},
    {"method": "dm", "scenario": "U", "err": {"mean": float("nan"), "std": 0.0, "n": 3}, "ticks": None},
    {"method": "gp", "err": {"mean": 1.5, "std": 0.25}, "ticks": np.int64(7), "extra": "<b>"},
]


def tiny_png(path: Path) -> Path:
    """A 40 x 30 px PNG (matplotlib, no swarmrt plot code)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(0.4, 0.3), dpi=100)
    fig.add_subplot().plot([0, 1], [1, 0])
    fig.savefig(path)
    plt.close(fig)
    return path


def test_cells_show_means_stds_numbers_and_dashes():
    assert (
        cell({"mean": 0.12345, "std": 0.0061, "n": 3})
        == '<span class="nw" title="n = 3">0.1235 ± 0.0061</span>'
    )
    assert cell(None) == cell(float("nan")) == cell(np.float64("inf")) == "–"
    assert (cell(np.int64(7)), cell(2), cell(np.float32(0.5)), cell(True)) == ("7", "2", "0.5", "yes")
    assert (
        cell("<b>") == "&lt;b&gt;"
        and cell([1, 2.5, None]) == "1, 2.5, –"
        and cell(list(range(20))) == "[20 values]"
    )
    assert cell({"a": 1, "b": None}) == '<span class="nw">a = 1</span><br><span class="nw">b = –</span>'


def test_page_has_one_row_per_dict_the_png_and_the_protocol(tmp_path):
    png = tiny_png(tmp_path / "fig.png")
    page = write_table_html(tmp_path / "t.html", "swarmrt eval demo", "swarmrt eval demo --seeds 3", ROWS, png,
                            "Protocol <with> markup", {"git": "abc1234", "date (UTC)": "2026-12-21"})  # fmt: skip
    text = page.read_text()
    first = text[text.index("<table>") : text.index("</table>")]
    assert first.count("<tr") == 1 + len(ROWS)
    heads = re.findall(r"<th[^>]*>(.*?)</th>", first)
    assert heads == ["method", "scenario", "err", "ticks", "extra"]  # keys in first-seen order
    assert ">0.1235 ± 0.0061<" in text and ">– ± 0<" in text and ">1.5 ± 0.25<" in text
    assert '<td class="l">gp</td><td class="l">–</td>' in text  # a key a row lacks
    data = re.search(r'src="data:image/png;base64,([^"]+)"', text).group(1)
    assert base64.b64decode(data) == png.read_bytes()
    assert (
        "<pre>Protocol &lt;with&gt; markup</pre>" in text
        and "<code>swarmrt eval demo --seeds 3</code>" in text
    )
    assert ">abc1234<" in text and "<script" not in text and not re.search(r'(src|href)="(https?:)?//', text)
    assert not list(tmp_path.glob(".*tmp*"))  # the atomic write left no temporary file


def test_named_tables_and_a_missing_png(tmp_path):
    text = table_page("swarmrt eval prediction", "c", {"swarmrt": ROWS[:1], "eth_ucy/avg": []},
                      tmp_path / "none.png", {"A": "one", "B": "two"})  # fmt: skip
    assert "<h2>swarmrt</h2><table>" in text and "<h2>eth_ucy/avg</h2><p>No rows.</p>" in text
    assert "<img" not in text and "<h2>A</h2><pre>one</pre>" in text and "Provenance" not in text


def test_command_line_from_argv_or_rebuilt(monkeypatch):
    args = argparse.Namespace(command="eval", eval="control", log_level="INFO", seeds=0, json=None, quick=True,
                              quiet=False, ckpt=["a=b c", "d=e"], _module="m")  # fmt: skip
    monkeypatch.setattr(sys, "argv", ["/x/swarmrt", "eval", "control", "--seeds", "2", "--png", "a b.png"])
    assert command_line(args, "control") == "swarmrt eval control --seeds 2 --png 'a b.png'"
    monkeypatch.setattr(sys, "argv", ["pytest", "-k", "x"])
    assert command_line(args, "control") == (
        "swarmrt eval control --seeds 0 --quick --ckpt 'a=b c' --ckpt d=e   # rebuilt from the parsed options"
    )


def test_save_outputs_writes_png_json_and_html(tmp_path, capsys):
    def plot(data, path):
        tiny_png(path)

    args = argparse.Namespace(png=None, json=None, html=tmp_path / "e.html")
    save_outputs(args, "demo", plot, None, {"rows": ROWS[:2], "protocol": "p", "trials": []})
    assert (tmp_path / "e.png").stat().st_size > 100  # the figure goes beside the page without --json
    text = (tmp_path / "e.html").read_text()
    assert "<title>swarmrt eval demo</title>" in text and "data:image/png;base64," in text
    assert "<h2>Provenance</h2>" in text and "date (UTC)" in text and "git" in text
    assert f"wrote {tmp_path / 'e.html'}" in capsys.readouterr().out
    args = argparse.Namespace(png=tmp_path / "p.png", json=tmp_path / "e.json", html=None)
    save_outputs(args, "demo", plot, None, {"rows": ROWS[:1]})  # no --html: no page
    assert json.loads((tmp_path / "e.json").read_text())["rows"][0]["method"] == "dnmpc"
    assert sorted(p.name for p in tmp_path.glob("*.html")) == ["e.html"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from swarmrt.dataset import generate as gen

    out = tmp_path_factory.mktemp("ds")
    gen.generate(out, seed=1, scenarios=["U1-Dense"], jobs=1, max_frames=200)
    return out


def test_prediction_and_tsne_write_their_pages(tiny, tmp_path):
    """The two evaluations with their own arguments: prediction (no figure, one table per dataset) and tsne."""
    from swarmrt.cli import main

    page = tmp_path / "p.html"
    assert main(["eval", "prediction", "--data", str(tiny), "--classical-only", "--html", str(page)]) == 0
    text = page.read_text()
    assert (
        "<h2>swarmrt</h2><table>" in text
        and "<h2>swarmrt/U1-Dense</h2><table>" in text
        and "<img" not in text
    )
    assert "--classical-only" in text and "# rebuilt from the parsed options" in text
    page = tmp_path / "t.html"
    argv = ["eval", "tsne", "--data", str(tiny), "--methods", "hold", "--points", "60", "--seeds", "1"]
    assert main([*argv, "--html", str(page)]) == 0
    text = page.read_text()
    assert (
        text.count("<tr") == (1 + 1) + (1 + 4) and '<td class="l">hold</td>' in text
    )  # provenance: 3 + date
    assert (
        base64.b64decode(re.search(r"base64,([^\"]+)", text).group(1))
        == page.with_suffix(".png").read_bytes()
    )
