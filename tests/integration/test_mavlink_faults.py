"""The field-safety rows over MAVLink (``swarmrt eval faults --only mavlink``), on the real processes, and the
agent's side of a silent autopilot while the swarm clock still ticks (``TickedVehicle`` gives no stale state)."""

from __future__ import annotations

import json
import queue
import re
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from agents.mavlink_run import STALE_S, TickedVehicle
from agents.mavlink_vehicle import MavlinkVehicle
from bus_schemas import Header, SimClock
from sim.mavlink.fleet import Fleet
from swarmrt.evaluation.faults import GROUPS
from swarmrt.evaluation.faults.mavlink import (
    agent_killed_ardupilot_row,
    agent_restarted_row,
    sim_frozen_row,
    sim_killed_row,
)
from swarmrt.run.launch import free_ports

pytestmark = pytest.mark.integration


def test_mavlink_group_is_registered():
    assert "mavlink" in GROUPS


def test_agent_restarted_over_mavlink_takes_over_in_the_air_and_rejoins(tmp_path):
    """The kill and the hold (the agent-killed row's, also in test_mavlink_run.py) and then the restart: the new
    agent must not fly its vehicle to the start position (across the formation), it takes over where it holds."""
    row = agent_restarted_row(True, tmp_path)
    m = row.measured
    assert row.passed, f"{row.note} {m}"
    assert m["took_over_in_air"] and m["restarts"] == 1 and m["launcher_rc"] == 0
    assert m["t_failsafe_s"] < m["t_offboard_again_s"] and m["drift_while_held_m"] <= 0.5, m
    assert m["rejoin_s"] <= 5.0 and m["min_separation_m"] >= m["d_min_m"], m
    out = tmp_path / "mavlink-agent-restarted"
    log = (out / "logs" / "agent2.log").read_text()
    assert "at the start position" not in log and "already flying" in log
    # the kill itself: no setpoint for COM_OF_LOSS_T (1 s) -> PX4's offboard-loss failsafe (Hold), once, on UAV 2
    sim_log = (out / "logs" / "sim.log").read_text()
    lost = re.search(r"uav2: offboard lost \(no setpoint for ([0-9.]+) s > COM_OF_LOSS_T\)", sim_log)
    assert lost and 1.0 <= float(lost[1]) < 1.1, sim_log[-3000:]
    assert "uav2: mode OFFBOARD -> AUTO.LOITER (offboard-loss failsafe)" in sim_log
    fs = json.loads((out / "metrics.json").read_text())["sim"]["per_uav"]
    assert fs["2"]["failsafe"]["entries"] == 1 and fs["2"]["failsafe"]["worst_drift_m"] < 0.5, fs["2"]
    assert fs["0"]["failsafe"]["entries"] == 0 and fs["1"]["failsafe"]["entries"] == 0


def test_agent_killed_over_ardupilot_times_out_once_and_holds(tmp_path):
    """GUIDED has no companion-loss failsafe: the agents wrote GUID_TIMEOUT = 0.5 s (the deploy config) before
    take-off, so UAV 2 flies its last velocity target 0.5 s, stops and returns to its last position target."""
    row = agent_killed_ardupilot_row(True, tmp_path)
    m = row.measured
    assert row.passed, row.to_json()
    assert m["guid_timeout_s"] == 0.5 and m["guided_timeouts_uav2"] == 1 and m["guided_timeouts_others"] == 0
    assert m["hold_m"] <= 0.5 and m["excursion_m"] < 1.6, m  # 3 s (ArduCopter's default) ran on 1.94-2.14 m
    log = (tmp_path / "mavlink-ardupilot-agent-killed" / "logs" / "sim.log").read_text()
    assert all(f"uav{i}: param GUID_TIMEOUT = 0.5" in log for i in range(3)), log[-2000:]


def test_sim_killed_over_mavlink_agents_report_and_stop(tmp_path):
    row = sim_killed_row(True, tmp_path)
    m = row.measured
    assert row.passed, row.to_json()
    assert m["agents_reporting"] == 3 and m["worst_report_latency_s"] <= 1.0
    assert m["setpoints_after_report"] == 0 and m["agents_heard_at_ports"] == 3


def test_sim_frozen_over_mavlink_agents_report_stop_and_come_back(tmp_path):
    row = sim_frozen_row(True, tmp_path)
    m = row.measured
    assert row.passed, row.to_json()
    assert m["agents_reporting"] == 3 and m["worst_report_latency_s"] <= 1.0
    assert m["setpoints_while_lost"] == 0 and m["agents_back"] == 3
    # frozen 2 s > COM_OF_LOSS_T: an autopilot fails safe when it resumes, unless it reads the setpoints queued in
    # its socket (sent in the freeze's first 0.5 s, before the agents declared it lost) before its loss check:
    # both orders seen (3 and 0); counted either way
    assert 0 <= m["autopilot_failsafes"] <= 3


class _ClockSub:
    """A stand-in for the bus's SimClock subscription, fed at 20 Hz by a thread."""

    def __init__(self) -> None:
        self.q: queue.Queue = queue.Queue()

    def drain(self):
        out = []
        while True:
            try:
                out.append(self.q.get_nowait())
            except queue.Empty:
                return out

    def recv(self, timeout: float):
        try:
            return self.q.get(timeout=timeout)
        except queue.Empty:
            return None

    def close(self) -> None:
        pass


def test_ticked_vehicle_gives_no_state_once_the_autopilot_is_silent():
    port = free_ports(1, udp=True)[0]
    fleet = Fleet(np.zeros((1, 3)), "px4", remotes=[("127.0.0.1", port)], sysids=[1])
    flag, ticking = SimpleNamespace(requested=False), threading.Event()
    th = threading.Thread(target=fleet.run, args=(flag,), daemon=True)
    th.start()
    sub = _ClockSub()

    def clock() -> None:
        k = 0
        while not ticking.wait(0.05):
            sub.q.put(
                ("clock", SimClock(header=Header(src="sim", seq=k, stamp=k * 0.05), k=k, t=k * 0.05), 0.0)
            )
            k += 1

    ct = threading.Thread(target=clock, daemon=True)
    ct.start()
    mv = MavlinkVehicle(f"udpin:127.0.0.1:{port}", 1)
    tv = TickedVehicle(mv, SimpleNamespace(subscribe=lambda *a, **k: sub), "s")
    try:
        end = time.monotonic() + 5.0
        while not mv.has_position:
            assert time.monotonic() < end, "no LOCAL_POSITION_NED"
            time.sleep(0.05)
        got = [tv.state(timeout_s=0.1) for _ in range(10)]
        assert sum(s is not None for s in got) >= 8  # a state per clock tick while the autopilot talks
        flag.requested = True  # the autopilot goes silent; the swarm clock ticks on
        th.join(5.0)
        t_silent = time.monotonic()
        last_state = t_silent
        while time.monotonic() < t_silent + 1.5:
            if tv.state(timeout_s=0.1) is not None:
                last_state = time.monotonic()
        assert last_state - t_silent <= STALE_S + 0.1  # no stale state paired with a tick after that
        assert mv.position_age() > 1.0
    finally:
        ticking.set()
        ct.join(2.0)
        tv.close()
        flag.requested = True
        th.join(5.0)
        fleet.close()
