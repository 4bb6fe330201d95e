"""A crashed agent is restarted under ``launch.restart: on-failure`` and rejoins the formation (real processes)."""

from __future__ import annotations

import pytest

from swarmrt.evaluation.faults.kills import REJOIN_M, REJOIN_S, agent_killed_row

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("clock", ["realtime", "lockstep"])
def test_killed_agent_is_restarted_and_rejoins_the_formation(tmp_path, clock):
    row = agent_killed_row(clock, True, True, tmp_path)
    m = row.measured
    assert m["restarts"] == 1 and m["launcher_rc"] == 0, m
    # timed from its first command back: the new process's start-up (boot_s) is the machine's, not the controller's
    assert m["boot_s"] is not None and m["boot_s"] >= 0.0, m
    assert m["rejoin_s"] is not None and m["rejoin_s"] <= REJOIN_S, f"formation error > {REJOIN_M} m: {m}"
    assert m["drift_m"] is not None and m["drift_m"] <= 0.5, m
    assert m["min_separation_m"] >= m["d_min_m"], m
    assert row.passed, m
    log = tmp_path / f"agent-killed-{clock}-restart" / "logs"
    assert (log / "agent2.log.1").is_file() and (log / "agent2.log").is_file()  # the crashed run's log kept
