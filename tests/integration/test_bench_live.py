"""``swarmrt bench live`` end to end, shortened (one pair of 3 s realtime runs): both conditions are measured,
the live run's client received messages, the rates are fractions, every process is gone afterwards.
No timing is asserted (the figures are the bench's output, not a test's)."""

from __future__ import annotations

import json

import pytest

from swarmrt.cli import main
from swarmrt.evaluation.faults.procs import run_pids

pytest.importorskip("websockets.asyncio.client", reason="needs the websockets package (dev extra)")
pytestmark = pytest.mark.integration


def test_bench_live_measures_both_conditions_with_a_client_that_receives(tmp_path, capsys):
    out, path = tmp_path / "runs", tmp_path / "live.json"
    rc = main(["bench", "live", "--pairs", "1", "--duration", "3", "--out", str(out), "--json", str(path)])
    assert rc == 0
    assert "live view cost:" in capsys.readouterr().out
    rep = json.loads(path.read_text())
    assert rep["order"] == ["with_live", "without_live"] and rep["pairs"] == 1
    assert {r["condition"] for r in rep["runs"]} == {"with_live", "without_live"}
    assert all("error" not in r and r["rc"] == 0 for r in rep["runs"]), rep["runs"]
    live = next(r for r in rep["runs"] if r["condition"] == "with_live")
    assert (
        live["client"]["messages"] > 0 and live["client"]["channels"] > 0 and live["client"]["error"] is None
    )
    assert rep["client_received_in_every_live_run"] is True
    for name in ("with_live", "without_live"):
        c = rep["conditions"][name]
        assert c["runs"] == 1 and c["failed_runs"] == 0 and c["ticks"] > 0
        assert 0.0 <= c["deadline_miss_rate"] <= 1.0
        assert set(c["per_uav_deadline_miss_rate"]) == {"0", "1", "2"}
        assert all(0.0 <= v <= 1.0 for v in c["per_uav_deadline_miss_rate"].values())
        assert c["tick_ms"]["median"] > 0 and c["tick_ms"]["p99_max"] >= c["tick_ms"]["median"]
    assert rep["conditions"]["with_live"]["client_msgs_per_s"] > 0
    assert rep["conditions"]["without_live"]["client_messages"] is None
    assert -1.0 <= rep["miss_rate_diff"] <= 1.0 and isinstance(rep["target"]["met"], bool)
    assert rep["machine"]["cpus"] and "ABBA" in rep["protocol"]
    assert not run_pids(str(out)), "processes of the bench's runs still alive"
