"""``swarmrt run deploy/configs/mavlink-{px4,ardupilot}.yaml``: the sim serves 3 MAVLink autopilots, the agents
take off over MAVLink (MavlinkVehicle) and fly the demo's formation, plans over zenoh with 10 % loss and
50 ms delay. Every process is stopped in the fixture's finalizer (tests/integration/conftest.py style)."""

from __future__ import annotations

import json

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
