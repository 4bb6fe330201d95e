"""``metrics.json``'s ``vehicle`` section of a MAVLink run, through the CLI: ``swarmrt run
deploy/configs/mavlink-px4.yaml --set duration_s=5``. The agents' counters (their ``MavlinkVehicle``s, in the
final ``AgentReport.vehicle_counts``) and the simulated autopilots' (the sim's ``SimUavReport.autopilot``) are
counted on the two ends of the UDP links, so they check each other. The ``swarmrt run`` process group is
killed in ``finally``, so nothing outlives a failing test."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from swarmrt.evaluation.faults.mavlink import free_udp_base
from swarmrt.mavlink_codec import write_key

pytestmark = pytest.mark.integration
DURATION_S, DT = 5.0, 0.05  # the run's length; the deploy config's nmpc.dt (20 Hz)


def _swarmrt_run(out: Path, *overrides: str, timeout_s: float = 240.0) -> int:
    """``swarmrt run`` of the PX4 deploy config into ``out``; its whole process group killed at the end."""
    exe = Path(sys.executable).with_name("swarmrt")
    cmd = [str(exe), "run", "deploy/configs/mavlink-px4.yaml", "--out", str(out), "--no-mcap"]
    for o in overrides:
        cmd += ["--set", o]
    with open(out.parent / "swarmrt-run.log", "wb") as log:
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            return p.wait(timeout=timeout_s)
        finally:
            try:
                os.killpg(p.pid, signal.SIGKILL)  # the launcher's children are in its group
            except ProcessLookupError:
                pass
            p.wait()


def test_metrics_vehicle_section_of_a_signed_px4_run(tmp_path):
    """One run checks both ends' counters and ``vehicle.signing_key_file`` (MAVLink 2 signing required, one key
    file per drone; an unsigned run flies in test_mavlink_run.py): two runs of this file cost 27 s of suite."""
    keys = tmp_path / "keys"
    keys.mkdir(mode=0o700)
    for i in range(3):
        write_key(keys / f"uav{i}.key")
    base, out = free_udp_base(3), tmp_path / "run"
    rc = _swarmrt_run(out, f"duration_s={DURATION_S}", f"vehicle.remote_base={base}", "vehicle.bind_base=0",
                      f"vehicle.signing_key_file={keys}/uav{{uav}}.key")  # fmt: skip
    assert rc == 0, (tmp_path / "swarmrt-run.log").read_text()[-3000:]
    m = json.loads((out / "metrics.json").read_text())
    assert m["verdict"] == "ok"
    v = m["vehicle"]
    assert v["backend"] == "mavlink" and v["flavour"] == "px4"
    assert list(v["per_uav"]) == ["uav0", "uav1", "uav2"]
    ticks = round(DURATION_S / DT)
    for uav, both in v["per_uav"].items():
        ag, ap = both["agent"], both["autopilot"]
        agent_ticks = m["per_uav"][uav[3:]]["ticks"]
        # one setpoint per control tick, at the swarm's 20 Hz
        assert agent_ticks - 2 <= ag["setpoints"] <= agent_ticks and ag["setpoints"] >= ticks - 3, (uav, ag)
        assert abs(ag["setpoint_hz"] - 1.0 / DT) < 1.0, (uav, ag)
        # the start-up keep-alive's setpoints came first; loopback UDP loses none: both ends count the same
        assert ag["setpoints_total"] > ag["setpoints"]
        assert ap["setpoints"] == ag["setpoints_total"], (uav, ag, ap)
        # Hold -> OFFBOARD once, seen by both ends; nothing refused, no failsafe, no link loss
        assert ag["mode_changes"] == 1 and ap["mode_changes"] == 1, (uav, ag, ap)
        assert ag["rejections"] == 0 and ap["setpoints_rejected"] == 0 and ap["modes_rejected"] == 0
        assert ag["failsafes"] == 0 and ap["failsafes"] == 0 and ap["failsafe_time_s"] == 0.0
        assert ag["link_losses"] == 0 and ag["send_errors"] == 0 and ag["setpoints_invalid"] == 0
        assert ap["arms"] == 1 and ap["disarms"] == 0
        # every stream request (4), AUTOPILOT_VERSION, OFFBOARD and arming were ACKed
        assert ag["acks"] >= 7, (uav, ag)
        assert ag["states"] >= ag["setpoints"]  # a fresh MAVLink state paired with every tick
        # signed: every setpoint the autopilot took was signed, nothing refused either way
        assert ap["signed_ok"] >= ap["setpoints"] == ag["setpoints_total"] > 0, (uav, ag, ap)
        assert ap["unsigned_rejected"] == ap["badsig_rejected"] == 0
        assert ag["unsigned_rejected"] == ag["badsig_rejected"] == ag["rejections"] == 0
        assert ag["stall_holds"] == 0 and ag["speed_limited"] == 0  # a clean run: no stall, nothing limited
