"""The rest of the field-safety rows over MAVLink (``swarmrt eval faults --only mavlink-net mavlink-bus``), each
on the real processes against simulated PX4 autopilots: the launcher killed, a router outage, one drone's
zenoh traffic at 40 % real (nftables) drop, fuzzed bus payloads and absurd MAVLink setpoints. Every row runs
on free loopback ports (UDP autopilot ranges, zenoh), in its own tmp folder; a row stops what it started,
and each test checks that nothing of its run is left."""

from __future__ import annotations

import os
import subprocess

import pytest

from swarmrt.evaluation.faults import GROUPS
from swarmrt.evaluation.faults.mavlink_bus import BURST, absurd_row_mavlink, fuzz_row_mavlink
from swarmrt.evaluation.faults.mavlink_net import launcher_killed_row, netdrop_row, router_outage_row
from swarmrt.evaluation.faults.procs import run_pids
from swarmrt.run.netns import netns_unavailable

pytestmark = pytest.mark.integration
_WHY = netns_unavailable()


def _nothing_left(tmp_path) -> None:
    assert not run_pids(str(tmp_path)), run_pids(str(tmp_path))


def test_the_groups_are_registered():
    assert {"mavlink-net", "mavlink-bus"} <= set(GROUPS)


def test_launcher_killed_over_mavlink_leaves_nothing_and_the_vehicles_untouched(tmp_path):
    row = launcher_killed_row(True, tmp_path)
    m = row.measured
    assert row.passed, row.to_json()
    assert m["processes_left"] == 0 and m["autopilot_ports_bound"] == 0, m
    assert m["lag_s"] <= 2.0 and m["metrics_readable"] == 1, m
    assert m["autopilots_reporting"] == 3 and m["mode_changes_after_start"] == 0 and m["disarms"] == 0, m
    sim_log = (tmp_path / "mavlink-launcher-killed" / "logs" / "sim.log").read_text()
    assert (
        "stop requested (signal)" in sim_log and "autopilots closed: uav0" in sim_log
    )  # its parent-death SIGTERM
    _nothing_left(tmp_path)


def test_router_outage_over_mavlink_every_vehicle_is_held(tmp_path):
    """No swarm clock through the router: each agent, alive with its autopilot talking, holds its vehicle (the
    stall guard) within 0.5 m, before the autopilot's own offboard-loss failsafe would fly its last setpoint."""
    row = router_outage_row(True, tmp_path)
    m = row.measured
    assert row.passed, row.to_json()
    assert m["backend_mavlink"] == 1 and m["uavs_held"] == 3 and m["worst_drift_m"] <= 0.5, m
    assert m["gaps_marked"] >= 1 and m["longest_gap_s"] >= 2.5, m  # the 3 s outage, not a glitch
    assert m["agent_rejections"] == 0 and m["autopilot_rejected"] == 0, m
    for i in range(3):  # p1..p3: the agents' logs
        log = (tmp_path / "mavlink-router-outage" / f"p{i + 1}.log").read_text()
        assert "while the autopilot talks: braking from" in log and "stall hold ended" in log, log[-2000:]
    _nothing_left(tmp_path)


@pytest.mark.skipif(_WHY is not None, reason=f"network-namespace lab unavailable: {_WHY}")
def test_one_drone_at_40_percent_real_tcp_drop_over_mavlink(tmp_path, rerun_once, diagnose):
    """One rerun, never after a safety failure (``rerun_once``): zenoh 1.10's peer sessions can freeze for
    seconds while one peer's link is congested (zenoh issue #2581, docs/MAVLINK.md): a healthy agent or the
    supervisor then receives nothing, and the run fails on formation or ends incomplete. Measured: 2 of about 14
    runs of this row (CI's among them) before bus.block_close_us, 1 of about 20 after. A collision (the whole
    swarm's separation below d_min), a refused setpoint or an autopilot failsafe of the others fails at once."""

    def make(work):
        row = netdrop_row(True, work)
        assert not row.skipped, row.note
        return row

    row, run = rerun_once(make, lambda r: r.passed, tmp_path, "mavlink-netdrop-40")
    m = row.measured
    assert row.passed, diagnose(row, run)
    assert m["tcp_packets_dropped"] > 50 and m["others_autopilot_failsafes"] == 0, m
    # zenoh runs over TCP here: a dropped packet is retransmitted, so plans arrive late rather than lost (CI saw
    # plans_from_lossy_lost = 0 with the nft counter at > 50 drops); the counter is what shows the drop
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, check=True).stdout
    assert f"swrt-{os.getpid()}-" not in out, out  # the lab's namespaces are gone
    _nothing_left(tmp_path)


def test_fuzz_over_mavlink_every_reader_counts_exactly_and_the_flight_is_untouched(tmp_path):
    row = fuzz_row_mavlink(True, tmp_path, n=3000)
    m = row.measured
    assert row.passed, row.to_json()
    assert m["sent"] == 3000 and m["crashes"] == 0 and m["status_complete"] == 1, m
    assert "sim_invalid_sent" not in m  # the MAVLink sim reads none of the fuzzed keys
    for who in ("agent0", "agent1", "agent2", "supervisor"):
        assert m[f"{who}_invalid_sent"] > 0 and m[f"{who}_decode_errors"] is not None, m
    assert m["mavlink_decode_errors"] == 0 and m["autopilot_failsafes"] == 0, m
    _nothing_left(tmp_path)


def test_absurd_mavlink_setpoints_are_clamped_or_stopped_and_the_run_goes_on(tmp_path):
    row = absurd_row_mavlink(True, tmp_path)
    m = row.measured
    assert row.passed, row.to_json()
    assert m["bursts"] >= 3 and m["applied"] >= 1, m
    assert m["victim_setpoints_invalid"] == m["invalid_sent"] == BURST * m["nonfinite_bursts"] > 0, m
    assert m["undecodable_states"] == 0 and m["autopilot_failsafes"] == 0, m
    _nothing_left(tmp_path)
