"""``swarmrt eval faults``: the JSON contract (rows with fault/command/criterion/measured/pass, all_pass)."""

from __future__ import annotations

import json

from swarmrt.cli import main
from swarmrt.evaluation.faults import GROUPS, table
from swarmrt.evaluation.faults.rows import FaultRow, skipped_row


def test_the_swap_sweep_writes_the_table_contract(tmp_path, capsys):
    out = tmp_path / "faults.json"
    rc = main(["eval", "faults", "--only", "swap", "--quick", "--json", str(out)])
    doc = json.loads(out.read_text())
    assert set(doc) >= {"rows", "all_pass"} and isinstance(doc["all_pass"], bool)
    assert rc == (0 if doc["all_pass"] else 1)
    assert len(doc["rows"]) >= 3
    for row in doc["rows"]:
        assert set(row) >= {"fault", "command", "criterion", "measured", "pass"}
        assert row["command"].startswith("swarmrt eval faults --only swap")
        assert all(v is None or isinstance(v, (int, float)) for v in row["measured"].values())
        ok = row["measured"]["min_separation_m"] >= row["measured"]["d_min_m"]
        assert row["pass"] == (ok and row["measured"]["nan_states"] == 0)
    assert "all_pass" in capsys.readouterr().out


def test_a_skipped_row_never_counts_as_a_pass():
    rows = [FaultRow(fault="a", command="c", criterion="k", measured={"x": 1.0}, passed=True),
            skipped_row("b", "c", "k", "needs root")]  # fmt: skip
    assert "SKIP" in table(rows) and "needs root" in table(rows)
    assert rows[1].to_json()["pass"] is False


def test_every_group_of_the_issue_is_there():
    want = {"circle", "swap", "bursts", "agent-killed-realtime", "agent-killed-lockstep",
            "agent-killed-realtime-restart", "agent-killed-lockstep-restart", "sim-killed",
            "supervisor-killed", "launcher-killed", "fuzz", "absurd-command", "router-outage", "netdrop-40"}  # fmt: skip
    assert want <= set(GROUPS)


def test_autopilot_counts_are_read_from_the_sims_last_line():
    from swarmrt.evaluation.faults.mavlink_links import autopilot_counts

    log = (
        "12:00:00.000 t=1.00 INFO  sim.mavlink.server sim: something else\n"
        "12:00:09.000 t=8.00 INFO  sim.mavlink.server sim: done at tick 160: uav0 {'setpoints': 425, "
        "'failsafes': 0, 'mode_changes': 1}; uav1 {'setpoints': 377, 'failsafes': 1, 'mode_changes': 3}\n"
    )
    got = autopilot_counts(log)
    assert got == {0: {"setpoints": 425, "failsafes": 0, "mode_changes": 1},
                   1: {"setpoints": 377, "failsafes": 1, "mode_changes": 3}}  # fmt: skip
    assert autopilot_counts("no end line") == {}
