"""``swarmrt report RUN_DIR --html`` of a real run (the processes over zenoh on loopback), loaded in headless
Chromium (Debian's ``chromium``; ``scripts/setup.sh`` installs it): no console message and no failed load,
every plot decoded by the browser, a screenshot kept in the test's tmp dir. The page check is itself checked
on a broken page (a missing image, a script error) that it must catch.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(
        shutil.which("chromium") is None,
        reason="no chromium on PATH (Debian: apt-get install -y chromium; scripts/setup.sh does it as root)",
    ),
]

# Injected first into a copy of the page: records console.error/warn, uncaught errors and failed loads
# (capture phase catches an <img> that does not load), then, after 'load', writes what it saw and each
# image's decoded size into <pre id="probe"> for --dump-dom.
PROBE = """<script>
window.__seen = [];
for (const k of ["error", "warn"]) { const f = console[k]; console[k] = (...a) => { __seen.push(k + ": " + a.join(" ")); f(...a); }; }
window.addEventListener("error", e => __seen.push("error: " + (e.message || ("failed to load " + (e.target.src || e.target.href || e.target.tagName)))), true);
window.addEventListener("load", () => { const p = document.createElement("pre"); p.id = "probe";
  p.textContent = JSON.stringify({errors: __seen, imgs: [...document.images].map(i => [i.complete, i.naturalWidth, i.naturalHeight])});
  document.body.appendChild(p); });
</script>"""


def _chromium(tmp: Path, page: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = ["chromium", "--headless", "--disable-gpu", "--no-sandbox", "--enable-logging=stderr", "--v=0",
           f"--user-data-dir={tmp / 'chromium-profile'}", "--virtual-time-budget=5000", *args, page.as_uri()]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def _console(stderr: str) -> list[str]:
    """Chromium's console lines (``INFO:CONSOLE``: every level, including uncaught errors) in ``stderr``."""
    return [ln for ln in stderr.splitlines() if ":CONSOLE" in ln]


def _probe(tmp: Path, page: Path) -> dict:
    """Load a copy of ``page`` with :data:`PROBE` and return what it saw (``errors``, ``imgs``)."""
    copy = tmp / f"probe-{page.name}"
    copy.write_text(page.read_text().replace("<head>", "<head>" + PROBE, 1))
    r = _chromium(tmp, copy, "--dump-dom")
    assert r.returncode == 0, r.stderr[-2000:]
    m = re.search(r'<pre id="probe">(.*?)</pre>', r.stdout, re.S)
    assert m, f"the probe did not run: {r.stdout[-500:]}"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


def test_the_probe_catches_a_broken_page(tmp_path):
    bad = tmp_path / "bad.html"
    bad.write_text('<!DOCTYPE html><html><head></head><body><img src="missing.png">'
                   "<script>console.error('boom'); nope();</script></body></html>")  # fmt: skip
    seen = _probe(tmp_path, bad)
    assert any("boom" in e for e in seen["errors"]) and any("nope" in e for e in seen["errors"])
    assert any("missing.png" in e for e in seen["errors"]) and seen["imgs"] == [[True, 0, 0]]
    assert _console(_chromium(tmp_path, bad, "--dump-dom").stderr)


def test_html_report_of_a_real_run_renders_in_chromium(launch, tmp_path):
    launcher, cfg, out = launch("clock=lockstep", "duration_s=4", "links.default.loss=0.2")
    assert launcher.wait() == 0
    r = subprocess.run([sys.executable, "-m", "swarmrt.cli", "report", str(out), "--html"],
                       capture_output=True, text=True, timeout=180)  # fmt: skip
    assert r.returncode == 0, r.stderr
    page = out / "report.html"
    assert f"swarmrt report: {page}" in r.stdout
    text = page.read_text()
    assert not re.search(r'(src|href)="(https?:)?//', text), (
        "the page must not load anything from the network"
    )
    m = json.loads((out / "metrics.json").read_text())
    assert f">{m['verdict']}</span>" in text and text.count("<tr>") >= 1 + 3 + 6  # summary, 3 UAVs, 6 links
    assert "mode - -&gt; fly" in text and "run done at tick" in text  # events from run.mcap's log

    shown = _chromium(tmp_path, page, "--dump-dom")
    assert shown.returncode == 0 and "<h2>Per UAV</h2>" in shown.stdout
    assert _console(shown.stderr) == []  # the page itself: not one console line
    seen = _probe(tmp_path, page)
    assert seen["errors"] == []
    assert len(seen["imgs"]) == 4  # 3-D, distances, tracking, link loss and latency
    assert all(ok and w > 300 and h > 200 for ok, w, h in seen["imgs"]), seen["imgs"]

    shot = tmp_path / "report.png"
    r = _chromium(tmp_path, page, f"--screenshot={shot}", "--window-size=1280,2600", "--hide-scrollbars")
    assert r.returncode == 0 and shot.stat().st_size > 20_000
    from matplotlib.image import imread

    img = imread(shot)
    assert img.shape[:2] == (2600, 1280) and float(np.std(img[..., :3])) > 0.05  # not a blank page
    print(f"\nscreenshot: {shot}")

    (out / "run.mcap").unlink()  # a run recorded with --no-mcap: the page says so, the other plots stay
    from swarmrt.run.html_report import write_html_report

    assert "No run.mcap" in write_html_report(out).read_text()
    assert len(_probe(tmp_path, page)["imgs"]) == 3
