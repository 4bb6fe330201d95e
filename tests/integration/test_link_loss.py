"""Loss of the sim and of the router, over the real processes: agents stop commanding and say so at once;
through a 3 s router outage every UAV is held in place and the run resumes with the gap marked."""

from __future__ import annotations

import pytest

from swarmrt.evaluation.faults.kills import sim_killed_row
from swarmrt.evaluation.faults.outage import router_outage_row

pytestmark = pytest.mark.integration


def test_killed_sim_every_agent_reports_the_loss_within_1_s_and_stops_commanding(tmp_path):
    row = sim_killed_row(True, tmp_path)
    m = row.measured
    assert m["agents_reporting"] == 3, m
    assert m["worst_report_latency_s"] <= 1.0 and m["commands_after_report"] == 0, m
    for i in range(3):
        assert (
            "vehicle lost: its link signal is gone"
            in (tmp_path / "sim-killed" / "logs" / f"agent{i}.log").read_text()
        )
    assert row.passed


def test_router_outage_holds_every_uav_and_the_gap_is_marked(tmp_path):
    row = router_outage_row(True, tmp_path)
    m = row.measured
    assert m["uavs_in_failsafe"] == 3 and m["worst_drift_m"] <= 0.5, m
    assert m["gaps_marked"] >= 1 and m["longest_gap_s"] >= 2.5, m  # the 3 s outage, not a glitch
    assert m["ticks_recorded"] > 100, m  # recorded after the outage too (~80 ticks before it)
    assert row.passed, m
