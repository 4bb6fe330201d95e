"""``swarmrt run deploy/configs/mavlink-{px4,ardupilot}.yaml``: the sim serves 3 MAVLink autopilots, the agents
take off over MAVLink (MavlinkVehicle) and fly the demo's formation, plans over zenoh with 10 % loss and
50 ms delay. Every process is stopped in the fixture's finalizer (tests/integration/conftest.py style)."""

from __future__ import annotations

import json
import re
import time

import pytest

from swarmrt.config import load_config
from swarmrt.run.launch import Launcher, free_udp_range

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_run_over_mavlink(tmp_path, flavour):
    base = free_udp_range(3)
    cfg = load_config(
        f"deploy/configs/mavlink-{flavour}.yaml",
        ["duration_s=6.0", f"vehicle.remote_base={base}", "vehicle.bind_base=0"],
    )
    launcher = Launcher(cfg, tmp_path / "run")
    try:
        launcher.start()
        rc = launcher.wait()
    finally:
        launcher.stop(grace_s=3.0)
    assert not [c for c in launcher.children if c.proc.poll() is None], "orphan processes"
    assert rc == 0, (tmp_path / "run" / "logs" / "sim.log").read_text()[-3000:]
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["verdict"] == "ok" and m["formation_rmse_m"] <= 0.10 and m["min_separation_m"] >= m["d_min_m"]
    assert m["sim"]["rejected"] == 0  # no refused setpoint or mode request after start-up
    assert m["sim"]["failsafe_entries"] == 0 and len(m["sim"]["per_uav"]) == 3


def test_agent_killed_over_mavlink_px4_holds(tmp_path):
    """An agent SIGKILLed mid-run: its PX4 autopilot gets no setpoint for COM_OF_LOSS_T (1 s), enters the
    offboard-loss failsafe (COM_OBL_RC_ACT 0: Hold) and holds within 0.5 m of where that happened (measured
    0.37 m from 2 m/s on the circle); the others fly on."""
    base = free_udp_range(3)
    cfg = load_config(
        "deploy/configs/mavlink-px4.yaml",
        ["duration_s=10.0", f"vehicle.remote_base={base}", "vehicle.bind_base=0"],
    )
    out = tmp_path / "run"
    launcher = Launcher(cfg, out)
    try:
        launcher.start()
        end = time.monotonic() + 60.0
        while not ((out / "ticks.csv").exists() and (out / "ticks.csv").stat().st_size > 2000):
            assert time.monotonic() < end, "the run did not start"
            time.sleep(0.1)
        time.sleep(2.0)
        next(c for c in launcher.children if c.name == "agent2").proc.kill()
        rcs = {c.name: c.proc.wait(timeout=120) for c in launcher.children if c.name != "agent2"}
    finally:
        launcher.stop(grace_s=3.0)
    assert not [c for c in launcher.children if c.proc.poll() is None], "orphan processes"
    assert rcs["sim"] == 0 and rcs["agent0"] == 0 and rcs["agent1"] == 0
    sim_log = (out / "logs" / "sim.log").read_text()
    lost = re.search(r"uav2: offboard lost \(no setpoint for ([0-9.]+) s > COM_OF_LOSS_T\)", sim_log)
    assert lost and 1.0 <= float(lost[1]) < 1.1, sim_log[-3000:]
    assert "uav2: mode OFFBOARD -> AUTO.LOITER (offboard-loss failsafe)" in sim_log
    m = json.loads((out / "metrics.json").read_text())
    fs = m["sim"]["per_uav"]["2"]["failsafe"]
    assert fs["entries"] == 1 and fs["time_s"] > 3.0 and fs["worst_drift_m"] < 0.5
    assert m["sim"]["per_uav"]["0"]["failsafe"]["entries"] == 0 and m["min_separation_m"] >= cfg.nmpc.d_min
