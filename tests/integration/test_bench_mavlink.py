"""``swarmrt bench mavlink`` end to end, very short (1 s per phase): the simulated autopilot and the bus peers
are real processes; the JSON has every field with plausible values, and no peer process outlives the bench."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from swarmrt.cli import main

pytestmark = pytest.mark.integration


def _children() -> list[int]:
    """Live (non-zombie) child processes of this test process."""
    me, out = os.getpid(), []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == me and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def test_bench_mavlink_short_run_writes_plausible_json(tmp_path, capsys):
    before = set(_children())
    out = tmp_path / "mavlink.json"
    assert main(["bench", "mavlink", "--duration", "1", "--json", str(out)]) == 0
    assert "MAVLink / bus CPU per tick" in capsys.readouterr().out
    rep = json.loads(out.read_text())
    assert rep["benchmark"] == "mavlink" and rep["flavour"] == "px4"
    assert {"python", "cpus", "git"} <= rep["machine"].keys() and "CLOCK_MONOTONIC" in rep["protocol"]
    rows = {(r["backend"], r["rate_hz"]): r for r in rep["rows"]}
    assert set(rows) == {(b, r) for b in ("mavlink", "bus") for r in (20.0, 50.0)}
    for rate in (20.0, 50.0):
        m, b = rows["mavlink", rate], rows["bus", rate]
        assert m["ticks"] == b["ticks"] == int(rate)  # 1 s measured
        for f in ("setpoint_ms", "setpoint_decode_apply_ms", "telemetry_ms"):
            s = m[f]
            assert 0 < s["min"] <= s["median"] <= s["p90"] <= s["p99"] < 1000.0, (rate, f, s)
        assert m["setpoint_ms"]["n"] >= 0.9 * rate and m["setpoints_lost"] <= 0.1 * rate
        assert m["telemetry_ms"]["n"] >= 0.7 * rate and 0.7 * rate < m["telemetry_hz"] < 1.3 * rate
        for row in (m, b):
            for f in ("tick_thread_cpu_us", "process_cpu_per_tick_us"):
                assert 0 < row[f]["median"] <= row[f]["p99"] < 1e6, (row["backend"], rate, f)
        ratio = rep["cpu_ratio_mavlink_over_bus"][f"{rate:g}"]["process_cpu_per_tick_us_median"]
        assert ratio is not None and ratio > 0
        assert m["vehicle"]["rejections"] == 0 and b["sim_commands"] > 0
    assert set(_children()) <= before, "a bench peer process outlived the bench"
